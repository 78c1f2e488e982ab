"""No recording is lost, and every bad input ends with one line and exit 2.

Each case runs the real ``twin`` command (``cli.main.main``, or a subprocess where a real
process is needed) and checks the one error line, the exit code, and that nothing half
written or temporary is left behind.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twin.scene
from assets import ASSETS_DIR
from cli import bench
from cli.main import main
from control.teleop.inputs import open_input
from twin.errors import OutputPathError, RecordingError
from twin.recording import (
    EpisodeRecorder,
    episode_paths,
    open_recording_folder,
    read_episode,
    remove_stale_temps,
)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results" / "experiment_2026-12-16" / "results.json"


def twin_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """Runs ``twin ARGV`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse refuses an argument with exit 2
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_error_line(code: int, err: str, command: str, *phrases: str) -> None:
    """Exit 2, no traceback, exactly one error line (the last), naming each of ``phrases``."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower()]
    assert errors == [lines[-1]], err
    assert lines[-1].startswith(f"twin {command}: error: "), err
    for phrase in phrases:
        assert phrase in lines[-1], lines[-1]


def leftovers(folder: Path) -> list[str]:
    """Temporary or probe files anywhere under ``folder``."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith(".tmp") or ".write-probe." in p.name)


# --- Data loss: recordings are never overwritten -------------------------------------------


def test_a_second_twin_run_into_a_used_folder_keeps_the_first(tmp_path, capsys):
    argv = ["run", "--steps", "5", "--episodes", "2", "--record", str(tmp_path)]
    assert twin_cli(argv, capsys)[0] == 0
    first = {p.name: p.read_bytes() for p in episode_paths(tmp_path)}
    code, out, _ = twin_cli([*argv[:-1], str(tmp_path), "--seed", "1"], capsys)
    assert code == 0 and "episode_0002.npz" in out and "episode_0003.npz" in out
    paths = episode_paths(tmp_path)
    assert [p.name for p in paths] == [f"episode_{k:04d}.npz" for k in range(4)]
    assert all((tmp_path / name).read_bytes() == data for name, data in first.items())
    runs = [read_episode(p).meta["run"] for p in paths]
    assert runs[0] == runs[1] != runs[2] == runs[3]
    assert leftovers(tmp_path) == []


def test_a_second_teleop_session_into_a_used_folder_keeps_the_first(tmp_path, capsys):
    argv = ["teleop", "--input", "udp:127.0.0.1:0", "--seconds", "0.2", "--record", str(tmp_path)]
    assert twin_cli(argv, capsys)[0] == 0
    first = (tmp_path / "episode_0000.npz").read_bytes()
    code, out, _ = twin_cli(argv, capsys)
    assert code == 0 and "episode_0001.npz" in out
    assert (tmp_path / "episode_0000.npz").read_bytes() == first
    assert [p.name for p in episode_paths(tmp_path)] == ["episode_0000.npz", "episode_0001.npz"]
    assert read_episode(tmp_path / "episode_0001.npz").meta["teleop"] is True


@pytest.mark.slow
def test_evl_plot_refuses_a_folder_of_two_runs_unless_told_which(tmp_path, capsys):
    for seed in ("0", "1"):
        assert twin_cli(["run", "--steps", "20", "--seed", seed, "--record", str(tmp_path / "rec")], capsys)[0] == 0
    code, _, err = twin_cli(["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24"], capsys)
    assert_one_error_line(code, err, "evl-plot", "holds 2 runs", "episode_0001.npz", "--run RUN")
    assert not (tmp_path / "f.png").exists()
    run = read_episode(tmp_path / "rec" / "episode_0001.npz").meta["run"]
    argv = ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24", "--run", run]
    code, out, _ = twin_cli(argv, capsys)
    assert code == 0 and "1 episodes" in out and (tmp_path / "f.png").stat().st_size > 0
    code, _, err = twin_cli([*argv[:-1], "nosuch"], capsys)
    assert_one_error_line(code, err, "evl-plot", "has no run 'nosuch'", run)


def test_two_writers_in_one_folder_take_distinct_numbers(tmp_path):
    a, b = open_recording_folder(tmp_path), open_recording_folder(tmp_path)
    recorder = EpisodeRecorder()
    recorder.append(t=0.0)
    # Both saw an empty folder; the second must not replace the first's episode_0000.
    paths = [a.save(recorder), b.save(recorder)]
    assert [p.name for p in paths] == ["episode_0000.npz", "episode_0001.npz"]
    assert read_episode(paths[0]).meta["run"] == a.run != read_episode(paths[1]).meta["run"]


BAD_FOLDERS = {
    "unwritable": (lambda tmp: "/proc/nope", "cannot be created"),
    "an existing file": (lambda tmp: str(tmp / "file"), "is a file, not a folder"),
    "under a file": (lambda tmp: str(tmp / "file" / "sub"), "cannot be created: Not a directory"),
}
RECORDING_COMMANDS = {
    "run": ["run", "--steps", "400"],
    "teleop": ["teleop", "--input", "udp:127.0.0.1:0", "--seconds", "20"],
    "hardware run": [
        "run", "--backend", "can", "--can-interface", "virtual", "--can-channel", "h16-bad-record",
        "--emulate-arm", "--camera", "sim",
    ],
}


@pytest.mark.parametrize("folder", BAD_FOLDERS)
@pytest.mark.parametrize("command", RECORDING_COMMANDS)
@pytest.mark.slow
def test_a_bad_record_folder_is_one_line_before_the_first_step(command, folder, tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    make, reason = BAD_FOLDERS[folder]
    argv = [*RECORDING_COMMANDS[command], "--record", make(tmp_path)]
    code, out, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, argv[0], "Recording folder", reason)
    assert "steps" not in out  # no episode ran
    assert (tmp_path / "file").read_text() == "not a folder" and leftovers(tmp_path) == []


def test_opening_a_folder_removes_stale_temp_files_of_dead_writers_only(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = [
        tmp_path / f".episode_0003.{dead.stdout.strip()}.0a1b2c3d.npz.tmp",  # a SIGKILLed writer
        tmp_path / ".episode_0001.k3j_x9zq.npz.tmp",  # an older version's mkstemp name
    ]
    live = tmp_path / f".episode_0004.{os.getpid()}.0a1b2c3d.npz.tmp"
    other = tmp_path / ".notes.npz.tmp"
    for path in (*stale, live, other):
        path.write_bytes(b"half")
    folder = open_recording_folder(tmp_path)
    assert sorted(folder.removed) == sorted(stale)
    assert live.exists() and other.exists() and not any(p.exists() for p in stale)
    assert remove_stale_temps(tmp_path) == []


def test_recordings_are_created_with_the_umask(tmp_path, capsys):
    previous = os.umask(0o027)
    try:
        assert twin_cli(["run", "--steps", "3", "--record", str(tmp_path)], capsys)[0] == 0
    finally:
        os.umask(previous)
    assert (tmp_path / "episode_0000.npz").stat().st_mode & 0o777 == 0o640


@pytest.mark.slow
def test_twin_run_after_ctrl_c_prints_the_finished_episodes_then_interrupted(tmp_path):
    argv = [sys.executable, "-m", "cli.main", "run", "--episodes", "1000", "--steps", "30", "--record", str(tmp_path)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        first = proc.stdout.readline()  # printed as episode 0 ends
        assert first.startswith("episode 0: 30 steps"), proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    finished = [first, *out.splitlines()]
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "twin run: interrupted"
    assert all(line.startswith(f"episode {k}: 30 steps") for k, line in enumerate(finished))
    # The finished episodes, and the one interrupted, are recorded whole; no temp file stays.
    assert len(episode_paths(tmp_path)) >= len(finished) and leftovers(tmp_path) == []


# --- Tracebacks that are now one line -------------------------------------------------------


def write_garbage_policies(folder: Path) -> Path:
    folder.mkdir()
    (folder / "fixed_open.zip").write_text("not a zip")
    return folder


def write_results(path: Path, change) -> Path:
    data = json.loads(RESULTS.read_text())
    change(data["sessions"])
    path.write_text(json.dumps(data))
    return path


ONE_LINE_CASES = {
    "teleop --seconds 1e308": (["teleop", "--seconds", "1e308"], "expected seconds in (0, 86400], got 1e+308"),
    "emulate-arm --seed -1": (
        ["emulate-arm", "--can-interface", "virtual", "--can-channel", "x", "--seed", "-1"],
        "expected an integer in 0..4294967295, got -1",
    ),
    "calibrate-camera --width 100000": (
        ["calibrate-camera", "--source", "sim", "--out", "{tmp}/cal.json", "--width", "100000"],
        "argument --width: expected an integer in 1..4096, got 100000",
    ),
    "calibrate-camera --out unwritable": (
        ["calibrate-camera", "--source", "sim", "--out", "/proc/nope/cal.json"],
        "its folder '/proc/nope' cannot be created",
    ),
    "calibrate-camera --out a folder": (
        ["calibrate-camera", "--source", "sim", "--out", "{tmp}"],
        "is a folder; give a file path",
    ),
    "evl-plot --grid 100000": (
        ["evl-plot", "{tmp}", "--out", "{tmp}/f.png", "--grid", "100000"],
        "expected an integer in 2..512, got 100000",
    ),
    "evl-plot --out unwritable": (
        ["evl-plot", "{tmp}", "--out", "/proc/nope/f.png"],
        "its folder '/proc/nope' cannot be created",
    ),
    "evl-plot --out with a suffix matplotlib cannot write": (
        ["evl-plot", "{tmp}", "--out", "{tmp}/f.xyz"],
        "valid suffixes: .avif, .eps",
    ),
    "train --policies with a garbage fixed_open.zip": (
        ["train", "--board", "open", "--out", "{tmp}/session", "--policies", "{garbage}"],
        "fixed_open.zip' is not a stable-baselines3 save (not a zip archive",
    ),
    "experiment --policies with a garbage fixed_open.zip": (
        ["experiment", "--boards", "open", "--out", "{tmp}/experiment", "--policies", "{garbage}"],
        "fixed_open.zip' is not a stable-baselines3 save (not a zip archive",
    ),
    "train --out unwritable": (
        ["train", "--out", "/proc/nope", "--iterations", "1", "--steps", "5"],
        "Session folder '/proc/nope' cannot be created",
    ),
    "experiment --out an existing file": (
        ["experiment", "--out", "{no_validation}", "--quick"],
        "Experiment folder '{no_validation}' is a file, not a folder",
    ),
    "compare on a session without validation": (
        ["compare", "{no_validation}"],
        "has no validation; was it interrupted?",
    ),
}


@pytest.mark.parametrize("case", ONE_LINE_CASES)
@pytest.mark.slow
def test_what_was_a_traceback_is_one_line(case, tmp_path, capsys):
    argv, phrase = ONE_LINE_CASES[case]
    names = {
        "tmp": str(tmp_path),
        "garbage": str(write_garbage_policies(tmp_path / "policies")),
        "no_validation": str(write_results(tmp_path / "results.json", lambda s: s[0].pop("validation"))),
    }
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = twin_cli([a.format(**names) for a in argv], capsys)
    assert_one_error_line(code, err, argv[0], phrase.format(**names))
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no half file, no folder made
    assert leftovers(tmp_path) == []


@pytest.mark.slow
def test_the_hardware_run_without_its_camera_is_one_line_before_the_arm_is_enabled(tmp_path, capsys):
    from twin.camera.calibration import CameraCalibration

    calibration = CameraCalibration.from_fovy(45.0, 640, 480).save(tmp_path / "camera.json")
    argv = [
        "run", "--backend", "can", "--can-interface", "virtual", "--can-channel", "h16-no-camera",
        "--camera", "63", "--calibration", str(calibration), "--record", str(tmp_path / "rec"),
    ]
    code, _, err = twin_cli(argv, capsys)
    # No gateway answers on this bus: an arm enabled first would fail with "nothing heard".
    assert_one_error_line(code, err, "run", "Cannot open camera device 63")
    assert list((tmp_path / "rec").iterdir()) == []


# --- Scene files that parse but are wrong ---------------------------------------------------

SCENE_EDITS = {
    "a missing board body": (('name="board" pos', 'name="plank" pos'), "has no body 'board'"),
    "a missing pivot site": (('<site name="human_grip"', '<site name="grip_h"'), "has no site 'human_grip'; a board file needs the sites robot_grip, human_grip, ball_start"),
    "a missing numeric": (('name="ball_extent"', 'name="extent"'), "has no <numeric name='ball_extent'>"),
    "a numeric of the wrong length": (('data="-0.22 0.25 -0.22 0.25"', 'data="-0.22 0.25 -0.22"'), "holds [-0.22, 0.25, -0.22]; valid: four finite numbers"),
    "a negative size": (('size="0.25 0.25 0.005"', 'size="-0.25 0.25 0.005"'), "size 0 must be positive in geom; Element name 'plate'"),
    "a missing texture": (("aruco_4x4_50_4.png", "nosuch.png"), "Error opening file '../textures/nosuch.png'"),
    "a board without its free joint": (('<freejoint name="board"/>', ""), "body 'board' has no free joint 'board'"),
}


@pytest.mark.parametrize("case", SCENE_EDITS)
def test_a_scene_file_that_parses_but_is_wrong_is_one_line_naming_the_file(case, tmp_path, monkeypatch, capsys):
    (old, new), phrase = SCENE_EDITS[case]
    shutil.copytree(ASSETS_DIR / "mjcf", tmp_path / "mjcf")
    shutil.copytree(ASSETS_DIR / "textures", tmp_path / "textures")
    scene = tmp_path / "mjcf" / "open.xml"
    assert old in scene.read_text()
    scene.write_text(scene.read_text().replace(old, new))
    monkeypatch.setattr(twin.scene, "MJCF_DIR", tmp_path / "mjcf")
    twin.scene._compiled.cache_clear()
    try:
        code, _, err = twin_cli(["run", "--board", "open", "--steps", "1"], capsys)
    finally:
        twin.scene._compiled.cache_clear()
    assert_one_error_line(code, err, "run", str(scene), phrase)


# --- Accepted silently before; now validated with the valid range ---------------------------

EMULATOR_CASES = {
    "--duration 0": (["--duration", "0"], "argument --duration: expected a finite number > 0, got 0.0"),
    "--duration -1": (["--duration", "-1"], "expected a finite number > 0, got -1.0"),
    "--duration nan": (["--duration", "nan"], "expected a finite number > 0, got nan"),
    "--fault-after nan": (["--fault-after", "nan"], "argument --fault-after: expected a finite number >= 0, got nan"),
    "--fault delay=inf": (["--fault", "delay=inf"], "delay must be a number in 0..60 [s], got inf"),
    "--bitrate 0": (["--bitrate", "0"], "argument --can-bitrate/--bitrate: expected an integer in 5000..1000000, got 0"),
    "--fault bus-gone=maybe": (["--fault", "bus-gone=maybe"], "bus-gone takes no value or one of 1, true, yes, 0, false, no"),
    "--fault actuator=2:70000": (["--fault", "actuator=2:70000"], "fault_code must be a nonzero combination of the error bits"),
}


@pytest.mark.parametrize("case", EMULATOR_CASES)
def test_a_bad_emulator_option_is_one_line_with_the_valid_range(case, capsys):
    args, phrase = EMULATOR_CASES[case]
    code, _, err = twin_cli(["emulate-arm", "--can-interface", "virtual", "--can-channel", "h16", *args], capsys)
    assert_one_error_line(code, err, "emulate-arm", phrase)


def test_an_experiment_naming_a_board_or_method_twice_is_refused(tmp_path, capsys):
    argv = ["experiment", "--boards", "open", "open", "--methods", "evl", "evl", "--out", str(tmp_path / "x")]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "experiment", "boards must each be named once; 'open' given more than once")
    assert not (tmp_path / "x").exists()


def test_compare_leaves_out_nan_metrics_and_says_how_many(tmp_path, capsys):
    def spoil(sessions):
        for s in sessions[:3]:  # three open/bayes subjects
            s["validation"]["U"] = float("nan")

    results = write_results(tmp_path / "results.json", spoil)
    code, out, _ = twin_cli(["compare", str(results), "--methods", "bayes", "fixed"], capsys)
    assert code == 0
    # Subject 1's fixed validation fell, so the fall decides that pair without its U (the
    # fall rule); subjects 0 and 2 are left out: 13 of 15 pairs judged, falls beside them.
    row = out.split("| open | U |")[1].splitlines()[0]
    assert "| 7/13 |" in row and "| 1 / 3 / 0 |" in row
    assert "Left out, subjects with a NaN or infinite value: open U 2." in out
    assert "nan" not in out.replace("NaN", "")


def test_replay_of_a_ragged_recording_names_the_series_and_lengths(tmp_path, capsys):
    meta = json.dumps({"format": "mico-board-twin/episode", "version": 1, "board": "open"})
    np.savez(tmp_path / "episode_0000.npz", meta=np.array(meta), t=np.arange(3.0), qpos=np.zeros((40, 3)))
    code, _, err = twin_cli(["replay", str(tmp_path / "episode_0000.npz")], capsys)
    assert_one_error_line(code, err, "replay", "series of unequal length: t 3 rows, the others 40")


# --- Misleading messages --------------------------------------------------------------------

MISLEADING_CASES = {
    "a missing --robot FILE.zip": (["run", "--robot", "{tmp}/nosuch.zip"], "nosuch.zip' does not exist"),
    "a folder as --robot": (["run", "--robot", "{tmp}"], "is a folder; give the .zip file"),
    "a folder as the replay file": (["replay", "{tmp}"], "is a folder; give an episode_NNNN.npz file"),
    "a folder as --calibration": (
        ["run", "--backend", "can", "--can-interface", "virtual", "--can-channel", "h16", "--camera", "63", "--calibration", "{tmp}"],
        "is a folder, not a regular file; give the JSON file",
    ),
    "a folder as compare's results file": (["compare", "{tmp}"], "is a folder; give the results.json"),
    "a file as evl-plot's recording folder": (["evl-plot", "{tmp}/file", "--out", "{tmp}/f.png"], "is a file; give the folder"),
    "twin bench --only nosuch": (["bench", "--only", "nosuch"], f"Valid bench parts: {', '.join(sorted(bench.parts()))}."),
}


@pytest.mark.parametrize("case", MISLEADING_CASES)
def test_a_misleading_message_now_says_what_is_wrong(case, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    argv, phrase = MISLEADING_CASES[case]
    code, _, err = twin_cli([a.format(tmp=tmp_path) for a in argv], capsys)
    assert_one_error_line(code, err, argv[0], phrase)
    assert "Unknown robot policy" not in err and "bench:bench_" not in err


# --- Safety on the network ------------------------------------------------------------------


@pytest.mark.parametrize("text, host", [("udp:0", "127.0.0.1"), ("udp:0.0.0.0:0", "0.0.0.0")])
def test_udp_teleop_listens_on_this_machine_unless_opened_explicitly(text, host):
    human = open_input(text)
    try:
        assert human.address[0] == host
    finally:
        human.close()


def test_the_help_says_where_the_udp_input_and_the_meshcat_page_listen(capsys):
    with pytest.raises(SystemExit):
        main(["teleop", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "udp:PORT listens on 127.0.0.1 only" in text
    assert "is served on 127.0.0.1 only" in text and "0.0.0.0 for every interface" in text
    assert "command port stays on 127.0.0.1" in text


@pytest.mark.parametrize("command", ["run", "teleop", "train", "experiment", "participant", "replay"])
def test_every_command_with_a_meshcat_page_keeps_it_on_this_machine_unless_told(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--meshcat-host ADDR" in text and "(default: 127.0.0.1, this machine only)" in text


def test_output_path_errors_are_twin_errors_that_name_the_path():
    from twin.outputs import check_output_file

    with pytest.raises(OutputPathError, match="'/proc/nope/x.png': its folder '/proc/nope' cannot be created"):
        check_output_file("/proc/nope/x.png")
    assert issubclass(OutputPathError, ValueError) and not issubclass(RecordingError, OutputPathError)
