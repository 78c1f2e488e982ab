"""Nothing lost on a full disk, a second writer or a broken file; every input file bounded.

Each case runs the real ``twin`` command (``cli.main.main``, or a subprocess where a second
process is the point) and checks the one error line, the exit code, and that nothing
finished is lost or half written.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cli.main import main
from tests.test_bad_input_cli import RESULTS, assert_one_error_line, leftovers, twin_cli
from tests.ports import free_udp_channel
from twin.errors import FolderInUseError
from twin.outputs import LOCK_NAME, lock_folder

REPO = Path(__file__).resolve().parents[1]


# --- A second writer of one folder ---------------------------------------------------------


@pytest.fixture
def held_folder(tmp_path):
    """A folder whose lock another live process holds: (folder, that process's pid)."""
    folder = tmp_path / "held"
    code = textwrap.dedent(
        f"""
        import sys, time
        from twin.outputs import lock_folder
        lock = lock_folder({str(folder)!r})
        print("held", flush=True)
        sys.stdin.read()  # until the test closes the pipe
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield folder, proc.pid
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)


@pytest.mark.parametrize(
    "argv, what",
    [
        (["train", "--iterations", "1", "--steps", "5", "--out"], "Session folder"),
        (["experiment", "--quick", "--subjects", "1", "--iterations", "1", "--out"], "Experiment folder"),
        # A person's commands: refused before their input opens (the UDP port stays free).
        (["train", "--human", "udp:127.0.0.1:0", "--out"], "Session folder"),
        (["participant", "--id", "P01", "--input", "udp:127.0.0.1:0", "--out"], "Study folder"),
    ],
    ids=["train", "experiment", "train-live", "participant"],
)
@pytest.mark.slow
def test_a_second_writer_of_a_folder_is_refused_naming_the_owner(held_folder, argv, what, capsys):
    folder, pid = held_folder
    code, _, err = twin_cli([*argv, str(folder)], capsys)
    assert_one_error_line(code, err, argv[0], f"{what} '{folder}' is in use by process {pid}")
    assert [p.name for p in folder.iterdir()] == [LOCK_NAME]  # the owner's; nothing of the second


def test_the_lock_of_a_dead_owner_is_taken_over_and_names_the_new_one(tmp_path):
    (tmp_path / LOCK_NAME).write_text("4194999\n")  # a pid past Linux's pid_max: never alive
    with lock_folder(tmp_path) as lock:
        assert lock.path.read_text() == f"{os.getpid()}\n"
        # flock locks belong to an open file: a second open in this process is refused too.
        with pytest.raises(FolderInUseError, match=f"in use by process {os.getpid()}"):
            lock_folder(tmp_path)
    assert not (tmp_path / LOCK_NAME).exists()  # a clean end leaves no lock file
    with lock_folder(tmp_path):  # released: free again
        pass


@pytest.mark.slow
def test_an_experiment_that_cannot_start_leaves_no_folder_and_no_lock(tmp_path, capsys):
    out = tmp_path / "new"
    code, _, err = twin_cli(["experiment", "--quick", "--ray", "nowhere", "--out", str(out)], capsys)
    assert_one_error_line(code, err, "experiment", "Cannot reach Ray at 'nowhere'")
    assert not out.exists()


# --- A full disk -----------------------------------------------------------------------------


def twin_with_file_limit(limit: int, argv: list[str]) -> subprocess.CompletedProcess:
    """``twin ARGV`` in a process that may write no file past ``limit`` [bytes]
    (``RLIMIT_FSIZE``): every write beyond fails as on a full disk (Python ignores SIGXFSZ)."""

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-m", "cli.main", *argv], preexec_fn=limited, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=240,
    )


@pytest.mark.slow
def test_a_full_disk_ends_twin_run_before_the_episode_with_one_line(tmp_path):
    result = twin_with_file_limit(100_000, ["run", "--record", str(tmp_path)])
    assert_one_error_line(result.returncode, result.stderr, "run", f"Recording folder '{tmp_path}' has no room for the next episode", "File too large")
    assert list(tmp_path.iterdir()) == []  # no half file, no reservation left


@pytest.mark.slow
def test_a_full_disk_ends_twin_teleop_before_the_person_starts(tmp_path):
    result = twin_with_file_limit(20_000, ["teleop", "--input", "udp:127.0.0.1:0", "--record", str(tmp_path), "--seconds", "5"])
    assert_one_error_line(result.returncode, result.stderr, "teleop", "has no room for the next episode", "nothing was recorded")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.timeout(200)
@pytest.mark.slow
def test_a_full_disk_ends_the_hardware_run_before_its_episode_with_one_line(tmp_path):
    # Room for the camera's 0.9 MB frame file, not for an episode of 100 000 steps (48 MB).
    result = twin_with_file_limit(2_000_000, [
        "run", "--backend", "can", "--can-interface", "udp_multicast", "--can-channel", free_udp_channel(),
        "--emulate-arm", "--camera", "sim", "--board", "walled", "--steps", "100000", "--record", str(tmp_path),
    ])
    assert_one_error_line(result.returncode, result.stderr, "run", "has no room for the next episode", "nothing was recorded")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_a_full_disk_in_twin_train_leaves_every_file_whole_or_absent(tmp_path):
    # The first reward map (about 64 kB) fits, the second (about 82 kB) does not.
    result = twin_with_file_limit(72_000, ["train", "--iterations", "1", "--steps", "5", "--out", str(tmp_path)])
    assert_one_error_line(result.returncode, result.stderr, "train", "map_0001.npz' could not be written: File too large")
    assert (tmp_path / "reward_maps" / "map_0000.npz").is_file()
    assert not (tmp_path / "reward_maps" / "map_0001.npz").exists()
    for path in tmp_path.rglob("*.npz"):
        with np.load(path) as data:
            assert all(data[k].size >= 0 for k in data.files)  # every member inflates
    assert leftovers(tmp_path) == []


# --- compare: a results.json of the wrong shape, two equal methods, variants not compared ----


def set_first(key: str, value):
    def change(data: dict) -> None:
        section, name = key.split(".")
        data["sessions"][0][section][name] = value

    return change


def results_file(tmp_path: Path, change) -> Path:
    data = json.loads(RESULTS.read_text())
    change(data)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    return path


COMPARE_CASES = {
    "U of a string": (set_first("validation.U", "abc"), "has validation U 'abc'; each metric is a number"),
    "board of a list": (set_first("config.board", ["open"]), "a session has board ['open'] in its config"),
    "seed of a string": (set_first("config.seed", "0"), "a session has seed '0' in its config"),
    "another format": (lambda d: d.update(format="notes"), "has format 'notes'; expected 'twin-experiment-results'"),
    "a newer version": (lambda d: d.update(version=99), "has version 99; this twin reads results.json version 1..1"),
}


@pytest.mark.parametrize("case", COMPARE_CASES)
@pytest.mark.slow
def test_compare_refuses_a_results_file_of_the_wrong_shape_naming_the_value(case, tmp_path, capsys):
    change, phrase = COMPARE_CASES[case]
    code, _, err = twin_cli(["compare", str(results_file(tmp_path, change))], capsys)
    assert_one_error_line(code, err, "compare", phrase)


def test_compare_of_one_method_with_itself_is_refused(capsys):
    code, _, err = twin_cli(["compare", str(RESULTS), "--methods", "evl", "evl"], capsys)
    assert_one_error_line(code, err, "compare", "Compare two different methods; got 'evl' twice")


def test_compare_notes_a_metric_null_for_every_subject_and_the_methods_it_did_not_compare(tmp_path, capsys):
    def change(data: dict) -> None:
        for s in data["sessions"]:
            if s["config"]["method"] in ("evl", "bayes") and s["config"]["board"] == "open":
                s["validation"]["U"] = None
        rehearsed = json.loads(json.dumps(data["sessions"][0]))  # an open/bayes session
        rehearsed["config"]["rehearsal_steps"] = 1000
        data["sessions"].append(rehearsed)

    code, out, _ = twin_cli(["compare", str(results_file(tmp_path, change))], capsys)
    assert code == 0
    # Only the pairs a fall decided are judged (the fall rule); the null ones are counted out.
    assert "| open | U | - | - | - ± - |" in out and "| walled | U |" in out
    fell_decided = int(out.split("| open | U | - | - | - ± - | ")[1].split("/")[1].split(" ")[0])
    assert f"Left out, subjects with a NaN or infinite value: open U {15 - fell_decided}." in out
    assert "Not compared: bayes[rehearsal_steps=1000] (1 session), fixed (30 sessions); name two" in out


def test_compare_of_one_subject_says_n_a_for_the_standard_error(tmp_path, capsys):
    def change(data: dict) -> None:
        data["sessions"] = [s for s in data["sessions"] if s["config"]["subject"] == 0]

    code, out, _ = twin_cli(["compare", str(results_file(tmp_path, change))], capsys)
    assert code == 0 and "± n/a | " in out and "nan" not in out
    assert "n/a: one subject, no standard error." in out


def test_an_experiment_writes_its_results_format_and_version():
    from learning.study.experiment import RESULTS_FORMAT, RESULTS_VERSION

    assert (RESULTS_FORMAT, RESULTS_VERSION) == ("twin-experiment-results", 1)


# --- Input files: regular, bounded, and whole ------------------------------------------------


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real three-step recording of ``twin run``."""
    folder = tmp_path_factory.mktemp("rec")
    assert main(["run", "--steps", "3", "--record", str(folder)]) == 0
    return folder / "episode_0000.npz"


def rewritten(recording: Path, out: Path, meta: dict | None = None, **arrays) -> Path:
    """``recording`` with its meta updated by ``meta`` and series replaced by ``arrays``."""
    with np.load(recording) as data:
        contents = {k: data[k] for k in data.files}
    header = {**json.loads(str(contents["meta"])), **(meta or {})}
    contents.update(arrays, meta=np.array(json.dumps(header)))
    np.savez_compressed(out, **contents)
    return out


def flipped(recording: Path, out: Path) -> Path:
    """``recording`` with one byte flipped inside its largest compressed member."""
    import zipfile

    data = bytearray(recording.read_bytes())
    with zipfile.ZipFile(recording) as archive:
        member = max(archive.infolist(), key=lambda i: i.compress_size)
    start = member.header_offset + 30 + len(member.filename) + len(member.extra)  # the local header's end
    data[start + member.compress_size // 2] ^= 0xFF
    out.write_bytes(bytes(data))
    return out


REPLAY_CASES = {
    "a flipped byte in a member": (flipped, "is not a readable .npz file"),
    "meta version 99": (lambda r, o: rewritten(r, o, {"version": 99}), "has meta version 99 (written by a newer twin); this twin reads version 1..2"),
    "control_timestep abc": (lambda r, o: rewritten(r, o, {"control_timestep": "abc"}), "has control_timestep 'abc' in its meta; expected a number of seconds > 0"),
    "control_timestep null": (lambda r, o: rewritten(r, o, {"control_timestep": None}), "has control_timestep None"),
    "steps_run x": (lambda r, o: rewritten(r, o, {"steps_run": "x"}), "has steps_run 'x' in its meta; expected an integer in 0.."),
    "meta steps of another count": (lambda r, o: rewritten(r, o, {"steps": 800}), "has meta steps 800 but "),
    "ball_position of strings": (lambda r, o: rewritten(r, o, ball_position=np.array([["a", "b", "c"]] * 4)), "has series that are not numbers: ball_position (<U1)"),
    "zero rows": (
        lambda r, o: rewritten(r, o, {"steps": 0, "steps_run": 0}, **{k: np.zeros((0,)) for k in ("t", "qpos", "ball_position")}),
        "series of unequal length",
    ),
    "a symlink loop": (lambda r, o: (o.symlink_to(o), o)[1], "is a symlink loop; give an episode_NNNN.npz file"),
    "/dev/null": (lambda r, o: Path("/dev/null"), "is a character device (as /dev/null or /dev/zero), not a regular file"),
    "a 3 GiB file": (lambda r, o: (os.truncate(o.open("wb").name, 3 << 30), o)[1], "is 3072.0 MiB; at most 2048.0 MiB is read"),
}


@pytest.mark.parametrize("case", REPLAY_CASES)
def test_replay_of_a_broken_or_odd_recording_says_what_is_wrong(case, recording, tmp_path, capsys):
    make, phrase = REPLAY_CASES[case]
    path = make(recording, tmp_path / "episode_0000.npz")
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", phrase)


def test_replay_of_a_recording_of_no_rows_says_so(recording, tmp_path, capsys):
    with np.load(recording) as data:
        empty = {k: data[k][:0] for k in data.files if k != "meta"}
    path = rewritten(recording, tmp_path / "episode_0000.npz", {"steps": 0, "steps_run": 0}, **empty)
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", "holds no rows (it ended before its first step); nothing to replay")


@pytest.mark.parametrize("content", ['{"iterations": [{"U": 1', "[1, 2]"], ids=["cut off", "a list"])
def test_a_session_episode_under_a_broken_session_json_is_refused_naming_it(content, recording, tmp_path):
    from cli.commands.replay import session_overlays
    from twin.errors import RecordingError
    from twin.recording import read_episode

    (tmp_path / "recordings").mkdir()
    (tmp_path / "reward_maps").mkdir()
    path = tmp_path / "recordings" / "episode_0000.npz"
    path.write_bytes(recording.read_bytes())
    (tmp_path / "reward_maps" / "map_0000.npz").write_bytes(b"")
    (tmp_path / "session.json").write_text(content)
    with pytest.raises(RecordingError, match=r"Session file '.*session.json' (is not valid JSON|holds a list, not a session)"):
        session_overlays(read_episode(path))


def fifo(tmp_path: Path) -> str:
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return str(path)


CAN_RUN = ["run", "--backend", "can", "--can-interface", "virtual", "--can-channel", "h28", "--camera", "63"]
INPUT_FILE_CASES = {
    "--calibration /dev/zero": ([*CAN_RUN, "--calibration", "/dev/zero"], "'/dev/zero' is a character device"),
    "--calibration FIFO": ([*CAN_RUN, "--calibration", "{fifo}"], "is a named pipe (FIFO), not a regular file"),
    "--reward-map FIFO": (["run", "--steps", "1", "--reward-map", "{fifo}"], "Reward map '{fifo}' is a named pipe (FIFO)"),
    "--robot FIFO.zip": (["run", "--steps", "1", "--robot", "{fifo}.zip"], "is a named pipe (FIFO)"),
    "--record empty": (["run", "--steps", "1", "--record", ""], "Recording folder: the path is empty"),
    "--record loop": (["run", "--steps", "1", "--record", "{loop}"], "is a symlink loop; give a folder path"),
    "compare FIFO": (["compare", "{fifo}"], "Results file '{fifo}' is a named pipe (FIFO)"),
}


@pytest.mark.parametrize("case", INPUT_FILE_CASES)
@pytest.mark.timeout(60)
def test_an_input_that_is_no_regular_file_is_named_and_never_read(case, tmp_path, capsys):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    names = {"fifo": fifo(tmp_path), "loop": str(loop)}
    if case == "--robot FIFO.zip":
        os.mkfifo(names["fifo"] + ".zip")
    argv, phrase = INPUT_FILE_CASES[case]
    code, _, err = twin_cli([a.format(**names) for a in argv], capsys)
    assert_one_error_line(code, err, argv[0], phrase.format(**names))


def test_an_all_nan_reward_map_is_refused(tmp_path, capsys):
    path = tmp_path / "map.npz"
    np.savez(path, values=np.full((4, 4), np.nan), x_range=np.array([-0.1, 0.1]), y_range=np.array([-0.1, 0.1]))
    code, _, err = twin_cli(["run", "--steps", "1", "--reward-map", str(path)], capsys)
    assert_one_error_line(code, err, "run", "holds no finite value (all NaN or infinite)")


@pytest.mark.slow
def test_a_policy_of_nan_weights_is_refused_naming_the_weights(tmp_path, capsys):
    import torch
    from stable_baselines3 import PPO

    from assets import ASSETS_DIR

    model = PPO.load(ASSETS_DIR / "policies" / "fixed_open.zip", device="cpu")
    with torch.no_grad():
        next(model.policy.parameters()).fill_(float("nan"))
    model.save(tmp_path / "nan.zip")
    code, _, err = twin_cli(["run", "--steps", "1", "--robot", str(tmp_path / "nan.zip")], capsys)
    assert_one_error_line(code, err, "run", "holds NaN or infinite weights (", "it cannot act")


def test_a_stale_temp_of_an_impossible_pid_is_removed_and_recording_goes_on(tmp_path, capsys):
    stale = tmp_path / ".episode_0001.99999999999999999999.ab.npz.tmp"
    stale.write_bytes(b"half")
    assert twin_cli(["run", "--steps", "2", "--record", str(tmp_path)], capsys)[0] == 0
    assert not stale.exists() and [p.name for p in tmp_path.iterdir()] == ["episode_0000.npz"]


# --- CLI arguments: ASCII decimal, bounded ---------------------------------------------------

EMULATE = ["emulate-arm", "--can-interface", "virtual", "--can-channel", "h28"]
ARGUMENT_CASES = {
    "--steps Arabic-Indic ten": (["run", "--steps", "١٠"], "expected an integer in 1..200000, got '١٠'"),
    "--steps fullwidth one": (["run", "--steps", "１"], "got '１'"),
    "--steps 1_0": (["run", "--steps", "1_0"], "got '1_0'"),
    "--steps 10^20": (["run", "--steps", "99999999999999999999"], "expected an integer in 1..200000, got 99999999999999999999"),
    "--views 3": (["calibrate-camera", "--source", "sim", "--out", "{tmp}/c.json", "--views", "3"], "argument --views: expected an integer in 4..500, got 3"),
    "--views 1000000": (["calibrate-camera", "--source", "sim", "--out", "{tmp}/c.json", "--views", "1000000"], "expected an integer in 4..500"),
    "--squares 100x100": (["calibrate-camera", "--source", "sim", "--out", "{tmp}/c.json", "--squares", "100x100"], "needs 5000 markers; its dictionary has"),
    "--fault delay=1e308": ([*EMULATE, "--fault", "delay=1e308"], "delay must be a number in 0..60 [s], got 1e+308"),
    "--bitrate 10^20": ([*EMULATE, "--bitrate", "99999999999999999999"], "expected an integer in 5000..1000000"),
    "--fault drop twice": ([*EMULATE, "--fault", "drop=0.1", "--fault", "drop=0.2"], "Fault 'drop' is given twice ('drop=0.1' and 'drop=0.2'); give each fault once"),
    "--duration 1_0": ([*EMULATE, "--duration", "1_0"], "expected a finite number > 0, got '1_0'"),
}


@pytest.mark.parametrize("case", ARGUMENT_CASES)
def test_an_argument_out_of_its_range_or_not_ascii_decimal_is_one_line(case, tmp_path, capsys):
    argv, phrase = ARGUMENT_CASES[case]
    code, _, err = twin_cli([a.format(tmp=tmp_path) for a in argv], capsys)
    assert_one_error_line(code, err, argv[0], phrase)
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("command", ["train", "experiment", "compare", "evl-plot"])
def test_a_command_help_is_plain_text(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    help_text = capsys.readouterr().out
    assert "``" not in help_text.split("options:")[0]


# --- evl-plot: the grid's real lower bound, the bad episode named ----------------------------


@pytest.mark.slow
def test_evl_plot_of_a_grid_too_coarse_for_the_board_gives_the_smallest_that_works(recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "episode_0000.npz").write_bytes(recording.read_bytes())
    argv = ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "8"]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "evl-plot", "--grid 8 is too coarse for this board", "give --grid 16..512")
    assert twin_cli([*argv[:-1], "16"], capsys)[0] == 0 and (tmp_path / "f.png").is_file()


@pytest.mark.slow
def test_evl_plot_names_the_one_bad_episode_of_a_folder(recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "episode_0000.npz").write_bytes(recording.read_bytes())
    with np.load(recording) as data:
        ball = data["ball_position"].copy()
    ball[1] = np.nan
    bad = rewritten(recording, tmp_path / "rec" / "episode_0001.npz", ball_position=ball)
    code, _, err = twin_cli(["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24"], capsys)
    assert_one_error_line(code, err, "evl-plot", f"Recording '{bad}' has ball_position nan in row 1")
    assert not (tmp_path / "f.png").exists()


@pytest.mark.slow
def test_an_experiment_naming_the_default_policies_folder_resumes_a_run_made_without_it(tmp_path, capsys):
    from assets import ASSETS_DIR
    from learning.study.experiment import ExperimentConfig
    from learning.study.folder import claim_folder

    claim_folder(tmp_path, "experiment.json", ExperimentConfig.quick())
    argv = ["experiment", "--quick", "--policies", str(ASSETS_DIR / "policies"), "--ray", "nowhere", "--out", str(tmp_path)]
    code, _, err = twin_cli(argv, capsys)
    # The folder is accepted as the same configuration; the study stops at the engine.
    assert_one_error_line(code, err, "experiment", "Cannot reach Ray at 'nowhere'")


@pytest.mark.slow
def test_a_bus_left_open_by_a_failed_command_warns_above_the_error_line():
    code = textwrap.dedent(
        """
        import sys, can
        import cli.commands.replay
        from cli.main import main
        from twin.errors import RecordingError

        def fails(args):
            bus = can.Bus(interface="virtual", channel="h28-left-open")  # never shut down
            raise RecordingError("Recording 'x.npz' is broken.")

        cli.commands.replay.main = fails
        sys.exit(main(["replay", "x.npz"]))
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True, text=True, timeout=60,
    )
    assert "not properly shut down" in result.stderr
    assert_one_error_line(result.returncode, result.stderr, "replay", "Recording 'x.npz' is broken.")


def test_an_os_error_of_a_command_is_one_line_naming_the_file(monkeypatch, capsys):
    import cli.commands.replay

    def fails(args) -> int:
        raise PermissionError(13, "Permission denied", "noperm/episode_0000.npz")

    monkeypatch.setattr(cli.commands.replay, "main", fails)
    code, _, err = twin_cli(["replay", "x.npz"], capsys)
    assert_one_error_line(code, err, "replay", "Permission denied: 'noperm/episode_0000.npz'.")


@pytest.mark.timeout(30)
def test_a_study_folder_whose_files_are_fifos_is_never_blocked_on(tmp_path):
    from learning.errors import InvalidParameterError, StudyFolderError
    from learning.agent.ppo import check_ppo_file
    from learning.study.folder import check_folder, finished_session

    os.mkfifo(tmp_path / "session.json")
    assert finished_session(tmp_path, {"board": "open"}) is None  # not finished: run again
    os.mkfifo(tmp_path / "experiment.json")
    with pytest.raises(StudyFolderError, match="is a named pipe"):
        check_folder(tmp_path, "experiment.json", {})
    os.mkfifo(tmp_path / "fixed_open.zip")
    with pytest.raises(InvalidParameterError, match="Policy '.*fixed_open.zip' is a named pipe"):
        check_ppo_file(tmp_path / "fixed_open.zip")


def test_the_figures_of_a_study_name_a_reward_map_with_a_flipped_byte(tmp_path):
    from matplotlib.figure import Figure

    from learning.study.figures import _board_box
    from learning.evl.grid import StateGrid
    from learning.study.session import save_reward_map
    from twin.viewer import ViewerError

    grid = StateGrid.from_extent([[-0.2, 0.2], [-0.1, 0.1]], (32, 32))
    good = save_reward_map(tmp_path / "good.npz", grid, np.random.default_rng(0).random((32, 32)), "evl", 0)
    (tmp_path / "reward_maps").mkdir()
    flipped(good, tmp_path / "reward_maps" / "map_0000.npz")
    with pytest.raises(ViewerError, match=r"map_0000.npz' cannot be read as an .npz"):
        _board_box(Figure().add_subplot(), tmp_path)


@pytest.mark.timeout(60)
def test_stopping_the_pool_after_an_interrupt_broke_its_pipe_still_ends_the_workers(monkeypatch):
    import concurrent.futures
    import errno
    import multiprocessing
    import time

    from learning.study.processes import _ended, _stop

    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    try:
        pool.submit(time.sleep, 60)
        while not pool._processes:  # the worker is started by the submit
            time.sleep(0.05)
        processes = list(pool._processes.values())

        def broken(*args, **kwargs):
            raise OSError(errno.EBADF, "Bad file descriptor")

        monkeypatch.setattr(pool, "shutdown", broken)
        _stop(pool)  # does not raise: the caller's interrupt is the one that counts
        assert all(_ended(p, timeout=0) for p in processes)
    finally:
        type(pool).shutdown(pool, wait=False, cancel_futures=True)


@pytest.mark.slow
def test_a_full_disk_under_evl_plot_names_the_figure_and_leaves_no_file(recording, tmp_path):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "episode_0000.npz").write_bytes(recording.read_bytes())
    out = tmp_path / "figs"
    result = twin_with_file_limit(5_000, ["evl-plot", str(tmp_path / "rec"), "--out", str(out / "f.png"), "--grid", "24"])
    assert_one_error_line(result.returncode, result.stderr, "evl-plot", f"Figure '{out / 'f.png'}' could not be written: File too large")
    assert list(out.iterdir()) == []


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_a_full_disk_under_twin_experiment_is_one_line_and_the_same_command_with_room_finishes_it(tmp_path):
    out = tmp_path / "study"
    argv = ["experiment", "--quick", "--boards", "walled", "--methods", "evl", "--subjects", "1",
            "--iterations", "1", "--workers", "1", "--out", str(out)]
    # The first reward map (about 64 kB) fits; the episode's recording does not.
    result = twin_with_file_limit(72_000, argv)
    assert_one_error_line(result.returncode, result.stderr, "experiment", "episode_0000.npz' could not be written: File too large")
    session = out / "sessions" / "walled" / "evl" / "subject_00"
    assert (session / "reward_maps" / "map_0000.npz").is_file() and not (session / "session.json").exists()
    assert leftovers(out) == [] and not (out / LOCK_NAME).exists()
    # With room, the same command resumes the folder: the cut-off session is set aside, kept.
    assert subprocess.run([sys.executable, "-m", "cli.main", *argv], cwd=REPO, capture_output=True,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=240).returncode == 0
    assert json.loads((session / "session.json").read_text())["validation"]["steps"] == 400
    assert (out / "results.json").is_file()
    [aside] = session.parent.glob("subject_00.unfinished-*")
    assert (aside / "reward_maps" / "map_0000.npz").is_file()


@pytest.mark.parametrize(
    "make, phrase",
    [(flipped, "is not a readable .npz file"),
     (lambda r, o: rewritten(r, o, ball_position=np.array([["a", "b", "c"]] * 4)), "has series that are not numbers: ball_position")],
    ids=["a flipped byte", "ball_position of strings"],
)
def test_evl_plot_of_a_broken_recording_names_it_and_draws_nothing(make, phrase, recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    bad = make(recording, tmp_path / "rec" / "episode_0000.npz")
    code, _, err = twin_cli(["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24"], capsys)
    assert_one_error_line(code, err, "evl-plot", f"{bad}", phrase)
    assert not (tmp_path / "f.png").exists()
