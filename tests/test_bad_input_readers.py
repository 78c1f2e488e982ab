"""Every reader of a recording, a results file or a folder checks it before it reads it.

A recording is checked member by member from its zip directory and each ``.npy`` header
before anything is inflated, then against its own header; every path is named for what it
is (a FIFO, a device, a symlink loop) and never opened when it is not a file. Each case
runs the real ``twin`` command and checks the one error line and the exit code.
"""

from __future__ import annotations

import io
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npy

from cli.main import main
from tests.test_bad_input_cli import RESULTS, assert_one_error_line, twin_cli
from twin.errors import RecordingError
from twin.recording import MAX_INFLATED_BYTES, MAX_ROWS, read_episode

REPO = Path(__file__).resolve().parents[1]



@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real three-step recording of ``twin run``."""
    folder = tmp_path_factory.mktemp("rec")
    assert main(["run", "--steps", "3", "--record", str(folder)]) == 0
    return folder / "episode_0000.npz"


def contents(recording: Path) -> dict[str, np.ndarray]:
    with np.load(recording) as data:
        return {k: data[k] for k in data.files}


def tampered(recording: Path, out: Path, meta: dict | None = None, drop: tuple[str, ...] = (), **arrays) -> Path:
    """``recording`` with its meta updated, ``drop`` series removed and ``arrays`` replaced."""
    series = {k: v for k, v in contents(recording).items() if k not in drop}
    header = {**json.loads(str(series["meta"])), **(meta or {})}
    series.update(arrays, meta=np.array(json.dumps(header)))
    np.savez_compressed(out, **series)
    return out


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def with_member(recording: Path, out: Path, name: str, shape: tuple[int, ...], inflated_rows: int = 0) -> Path:
    """``recording`` whose member ``name`` has an ``.npy`` header claiming ``shape`` of float64,
    followed by ``inflated_rows`` rows of deflated zeros (a zip bomb: tiny on disk)."""
    header = io.BytesIO()
    npy.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    row = bytes(8 * int(np.prod(shape[1:], dtype=np.int64)))
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for key, value in contents(recording).items():
            if key != name:
                archive.writestr(f"{key}.npy", npy_bytes(value))
        with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            chunk = row * 65536
            for start in range(0, inflated_rows, 65536):
                member.write(chunk[: len(row) * min(65536, inflated_rows - start)])
    return out


@pytest.mark.slow
def test_a_zip_bomb_recording_is_refused_from_its_directory_without_inflating(recording, tmp_path, capsys):
    rows = MAX_INFLATED_BYTES // 16 + 1_000_000  # just past the bound as (rows, 2) float64
    bomb = with_member(recording, tmp_path / "episode_0000.npz", "ball_position", (rows, 2), rows)
    assert bomb.stat().st_size < MAX_INFLATED_BYTES // 100
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = twin_cli(["replay", str(bomb)], capsys)
    assert_one_error_line(code, err, "replay", f"{str(bomb)!r} inflates to", "at most 2048.0 MiB is read")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < MAX_INFLATED_BYTES // 1024 // 4  # nothing near the inflated size was held


@pytest.mark.parametrize("command", ["replay", "evl-plot"])
def test_a_header_claiming_a_trillion_rows_is_refused_before_any_allocation(command, recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    bad = with_member(recording, tmp_path / "rec" / "episode_0000.npz", "ball_position", (10**12, 2))
    argv = ["replay", str(bad)] if command == "replay" else ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png")]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, command, "claims shape (1000000000000, 2)", f"at most {MAX_ROWS} rows")
    assert not (tmp_path / "f.png").exists()


def test_a_member_whose_header_disagrees_with_its_size_is_named(recording, tmp_path):
    bad = with_member(recording, tmp_path / "episode_0000.npz", "t", (4,), inflated_rows=40)
    with pytest.raises(RecordingError, match=r"member 't.npy' declares 448 bytes but its header's shape \(4,\)"):
        read_episode(bad)


def test_a_text_file_named_npz_is_not_a_zip_and_no_pickle_is_suggested(tmp_path, capsys):
    path = tmp_path / "episode_0000.npz"
    path.write_text("hello")
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", "is not a readable .npz file (File is not a zip file)")
    assert "pickle" not in err


def test_an_array_of_objects_is_refused_without_unpickling(recording, tmp_path, capsys):
    series = contents(recording)
    series["ball_position"] = np.array([object()] * len(series["t"]), dtype=object)
    path = tmp_path / "episode_0000.npz"
    np.savez(path, **series)
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", "has series that are not numbers: ball_position (object)")
    assert "pickle" not in err


# A tampered recording, as each reader must refuse it: (meta, drop, arrays) -> phrase.
TAMPERED = {
    "ball_position of one column": (
        lambda s: dict(ball_position=s["ball_position"][:, :1]), "has ball_position of shape (5, 1); its 2 columns need (N, 2)",
    ),
    "no ball_position": (lambda s: "drop ball_position", "has no series ball_position"),
    "board bogus": (lambda s: {"meta": {"board": "bogus"}}, "has board 'bogus' in its meta; valid boards: walled, open"),
    "all-NaN ball": (
        lambda s: dict(ball_position=np.full_like(s["ball_position"], np.nan)),
        "has ball_position nan in row 0 (5 of 5 rows like it); every value of ball_position is finite",
    ),
    "1e308 positions": (
        lambda s: dict(qpos=np.full_like(s["qpos"], 1e308)), "has qpos 1e+308 in row 0 (5 of 5 rows like it)",
    ),
    "short qpos": (lambda s: dict(qpos=s["qpos"][:, :5]), "has qpos of shape (5, 5); its 20 columns need (N, 20)"),
    "reversed t": (lambda s: dict(t=s["t"][::-1].copy()), "has t running backwards at row 1 (4 times)"),
}


def make_tampered(case: str, recording: Path, out: Path) -> Path:
    change = TAMPERED[case][0](contents(recording))
    if change == "drop ball_position":
        return tampered(recording, out, drop=("ball_position",))
    if "meta" in change:
        return tampered(recording, out, change["meta"])
    return tampered(recording, out, **change)


@pytest.mark.parametrize("case", TAMPERED)
def test_replay_refuses_a_tampered_recording_before_printing_its_header(case, recording, tmp_path, capsys):
    path = make_tampered(case, recording, tmp_path / "episode_0000.npz")
    code, out, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", str(path), TAMPERED[case][1])
    assert out == ""  # no summary of a recording that is not what it says


@pytest.mark.parametrize("case", ["ball_position of one column", "all-NaN ball", "board bogus"])
def test_replay_in_meshcat_refuses_before_serving_a_page(case, recording, tmp_path, capsys):
    path = make_tampered(case, recording, tmp_path / "episode_0000.npz")
    code, out, err = twin_cli(["replay", str(path), "--meshcat"], capsys)
    assert_one_error_line(code, err, "replay", TAMPERED[case][1])
    assert "meshcat: open" not in out


@pytest.mark.parametrize("case", ["no ball_position", "all-NaN ball", "reversed t"])
def test_evl_plot_refuses_the_same_tampered_recordings(case, recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    make_tampered(case, recording, tmp_path / "rec" / "episode_0000.npz")
    code, _, err = twin_cli(["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png")], capsys)
    assert_one_error_line(code, err, "evl-plot", TAMPERED[case][1])
    assert not (tmp_path / "f.png").exists()


@pytest.mark.slow
def test_the_readers_accept_the_recording_they_refuse_when_tampered(recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "episode_0000.npz").write_bytes(recording.read_bytes())
    assert twin_cli(["replay", str(recording)], capsys)[0] == 0
    argv = ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24"]
    assert twin_cli(argv, capsys)[0] == 0 and (tmp_path / "f.png").is_file()


def test_a_reward_map_that_claims_a_huge_grid_is_refused_before_inflating(tmp_path, capsys):
    path = tmp_path / "map.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        header = io.BytesIO()
        npy.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**6)})
        archive.writestr("values.npy", header.getvalue())
        for name in ("x_range", "y_range"):
            archive.writestr(f"{name}.npy", npy_bytes(np.array([-0.1, 0.1])))
    code, _, err = twin_cli(["run", "--steps", "1", "--reward-map", str(path)], capsys)
    assert_one_error_line(code, err, "run", "member 'values.npy' claims shape (1000000, 1000000)")


# --- compare: results files bounded, checked and named -----------------------------------


def results_with(path: Path, change) -> Path:
    data = json.loads(RESULTS.read_text())
    change(data)
    path.write_text(json.dumps(data))
    return path


COMPARE_CASES = {
    "100000 nested [": (
        lambda tmp: (tmp / "deep.json", (tmp / "deep.json").write_text("[" * 100_000))[0],
        "nests 100000 levels of [ and {; at most 64 are read",
    ),
    "no format and not an older results.json": (
        lambda tmp: results_with(tmp / "r.json", lambda d: (d.pop("format", None), d.pop("table"))),
        "names no format and lacks table; a results.json names format 'twin-experiment-results'",
    ),
    "a session of subject -5": (
        lambda tmp: results_with(tmp / "r.json", lambda d: d["sessions"][0]["config"].update(subject=-5)),
        "a session has subject -5 in its config; board and method are names, seed and subject integers >= 0",
    ),
    "a symlink loop": (
        lambda tmp: ((tmp / "loop").symlink_to(tmp / "loop"), tmp / "loop")[1], "Results file '{path}' is a symlink loop",
    ),
    "/dev/zero": (lambda tmp: Path("/dev/zero"), "Results file '/dev/zero' is a character device"),
}


@pytest.mark.parametrize("case", COMPARE_CASES)
@pytest.mark.timeout(60)
def test_compare_refuses_a_results_file_in_one_line_naming_why(case, tmp_path, capsys):
    make, phrase = COMPARE_CASES[case]
    path = make(tmp_path)
    code, out, err = twin_cli(["compare", str(path)], capsys)
    assert_one_error_line(code, err, "compare", phrase.replace("{path}", str(path)))
    assert out == ""


def test_an_older_results_file_without_format_is_still_compared(tmp_path, capsys):
    older = results_with(tmp_path / "older.json", lambda d: (d.pop("format", None), d.pop("version", None)))
    code, out, _ = twin_cli(["compare", str(older)], capsys)
    assert code == 0 and "| open | U |" in out


@pytest.mark.slow
def test_compare_given_one_file_twice_says_so_not_to_pool_seeds(tmp_path, capsys):
    link = tmp_path / "same.json"
    link.symlink_to(RESULTS)
    code, _, err = twin_cli(["compare", str(RESULTS), str(RESULTS)], capsys)
    assert_one_error_line(code, err, "compare", f"{RESULTS} is given twice; give each results.json once")
    code, _, err = twin_cli(["compare", str(RESULTS), str(link)], capsys)
    assert_one_error_line(code, err, "compare", f"{link} is the same file as {RESULTS}")
    assert "pool runs" not in err


# --- Paths that exist but are no file or folder to read ------------------------------------


def special_path(kind: str, tmp_path: Path) -> Path:
    """A path of ``kind``: a symlink loop, a FIFO, /dev/zero or a dangling symlink."""
    if kind == "/dev/zero":
        return Path("/dev/zero")
    path = tmp_path / kind.replace(" ", "_")
    if kind == "a FIFO":
        os.mkfifo(path)
    elif kind == "a symlink loop":
        path.symlink_to(path)
    else:
        path.symlink_to(tmp_path / "nowhere")
    return path


KIND_PHRASES = {
    "a symlink loop": "is a symlink loop",
    "a FIFO": "is a named pipe (FIFO)",
    "/dev/zero": "is a character device (as /dev/null or /dev/zero)",
    "a dangling symlink": "is a symlink to a missing file",
}


@pytest.mark.parametrize("kind", KIND_PHRASES)
@pytest.mark.timeout(60)
def test_evl_plot_names_what_its_folder_is_instead_of_missing(kind, tmp_path, capsys):
    path = special_path(kind, tmp_path)
    code, _, err = twin_cli(["evl-plot", str(path), "--out", str(tmp_path / "f.png")], capsys)
    assert_one_error_line(code, err, "evl-plot", f"Recording folder '{path}' {KIND_PHRASES[kind]}")
    assert "does not exist" not in err


@pytest.mark.parametrize("kind", ["a symlink loop", "a FIFO", "/dev/zero"])
@pytest.mark.timeout(60)
@pytest.mark.slow
def test_calibrate_camera_names_what_its_source_is_and_never_opens_a_fifo(kind, tmp_path, capsys):
    path = special_path(kind, tmp_path)
    code, _, err = twin_cli(["calibrate-camera", "--source", str(path), "--out", str(tmp_path / "c.json")], capsys)
    assert_one_error_line(code, err, "calibrate-camera", f"Video file '{path}' {KIND_PHRASES[kind]}")
    assert "no such file" not in err


@pytest.mark.timeout(60)
def test_policies_naming_a_fifo_says_it_is_one_not_that_it_found_none(tmp_path, capsys):
    path = special_path("a FIFO", tmp_path)
    code, _, err = twin_cli(["train", "--policies", str(path), "--out", str(tmp_path / "s"), "--steps", "5"], capsys)
    assert_one_error_line(code, err, "train", f"Policies folder '{path}' is a named pipe (FIFO), not a folder")
    assert not (tmp_path / "s").exists()


def test_an_unreadable_recording_folder_is_named_unreadable_not_empty(recording, request):
    """Run as another user (root may read any folder): a forked child drops to ``nobody``."""
    from twin.recording import episode_paths

    # pytest's own folders are the owner's only: the child must reach the folder to be refused it.
    folder = Path(tempfile.mkdtemp(prefix="locked-", dir="/tmp"))
    request.addfinalizer(lambda: shutil.rmtree(folder, ignore_errors=True))
    (folder / "episode_0000.npz").write_bytes(recording.read_bytes())
    folder.chmod(0o000)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report the error and leave without running pytest's teardown
        try:
            os.setuid(65534) if os.getuid() == 0 else None
            try:
                episode_paths(folder)
                message = "listed"
            except Exception as exc:
                message = f"{type(exc).__name__}: {exc}"
            os.write(write, message.encode())
        finally:
            os._exit(0)
    os.close(write)
    os.waitpid(pid, 0)
    with os.fdopen(read) as fh:
        message = fh.read()
    folder.chmod(0o755)
    assert f"Recording folder '{folder}' cannot be listed: Permission denied" in message
    assert "holds no episode" not in message


# --- OpenGL: needed only by what renders ---------------------------------------------------


def twin_subprocess(argv: list[str], tmp_path: Path, **environ: str) -> subprocess.CompletedProcess:
    """``twin ARGV`` in a fresh process (MuJoCo reads the OpenGL variables once, at import)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    env.update(environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "cli.main", *argv], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=240)


BAD_GL = {
    "MUJOCO_GL=bogus": ({"MUJOCO_GL": "bogus"}, "MUJOCO_GL='bogus' is not a rendering backend"),
    "MUJOCO_GL=glx": ({"MUJOCO_GL": "glx"}, "MUJOCO_GL='glx' is not a rendering backend"),
    "glfw without a display": ({"MUJOCO_GL": "glfw"}, "MUJOCO_GL='glfw' needs a display and DISPLAY is not set"),
    "PYOPENGL_PLATFORM=bogus": ({"PYOPENGL_PLATFORM": "bogus"}, "PYOPENGL_PLATFORM='bogus' does not go with MUJOCO_GL='egl'"),
}
WORKING_VALUES = "set MUJOCO_GL to egl (headless, the default), osmesa (software) or glfw (with a display)"


@pytest.mark.parametrize("case", ["MUJOCO_GL=bogus", "PYOPENGL_PLATFORM=bogus"])
@pytest.mark.slow
def test_a_run_that_renders_nothing_runs_whatever_the_opengl_variables_say(case, tmp_path):
    done = twin_subprocess(["run", "--steps", "5"], tmp_path, **BAD_GL[case][0])
    assert done.returncode == 0, done.stderr
    assert "episode 0: 5 steps" in done.stdout


@pytest.mark.parametrize("case", BAD_GL)
@pytest.mark.slow
def test_calibrating_on_the_simulated_camera_says_which_opengl_values_work(case, tmp_path):
    environ, phrase = BAD_GL[case]
    done = twin_subprocess(["calibrate-camera", "--source", "sim", "--out", str(tmp_path / "c.json")], tmp_path, **environ)
    assert_one_error_line(done.returncode, done.stderr, "calibrate-camera", phrase, WORKING_VALUES)
    assert not (tmp_path / "c.json").exists()


@pytest.mark.slow
def test_the_can_run_with_the_simulated_camera_says_so_before_the_arm_is_enabled(tmp_path):
    argv = ["run", "--backend", "can", "--can-interface", "virtual", "--can-channel", "h32-gl", "--emulate-arm",
            "--camera", "sim", "--steps", "5"]
    done = twin_subprocess(argv, tmp_path, MUJOCO_GL="bogus")
    assert_one_error_line(done.returncode, done.stderr, "run", "MUJOCO_GL='bogus' is not a rendering backend",
                          WORKING_VALUES, "the arm was not enabled")


# --- A calibration that does not fit the camera --------------------------------------------


def calibration_file(path: Path, width: int, height: int, **change) -> Path:
    from twin.camera.calibration import CameraCalibration

    data = CameraCalibration.from_fovy(45.0, width, height).to_json()
    data.update(change)
    path.write_text(json.dumps(data))
    return path


def emulated_can_run(channel: str, camera: str, calibration: Path, steps: int = 5) -> list[str]:
    return ["run", "--backend", "can", "--can-interface", "virtual", "--can-channel", channel, "--emulate-arm",
            "--camera", camera, "--calibration", str(calibration), "--steps", str(steps)]


@pytest.mark.slow
def test_a_calibration_of_another_resolution_is_refused_on_the_first_frame(tmp_path, capsys):
    calibration = calibration_file(tmp_path / "cal.json", 1280, 960)
    code, out, err = twin_cli(emulated_can_run("h32-cal-size", "sim", calibration), capsys)
    assert_one_error_line(code, err, "run", "the calibration is for 1280x960 px frames but the camera 'sim' gives 640x480 px",
                          "the arm was not enabled")
    assert "episode 0" not in out


def test_distortion_coefficients_no_lens_has_are_refused(tmp_path, capsys):
    calibration = calibration_file(tmp_path / "cal.json", 640, 480, dist_coeffs=[1e300, 0.0, 0.0, 0.0, 0.0])
    code, _, err = twin_cli(emulated_can_run("h32-cal-dist", "sim", calibration), capsys)
    assert_one_error_line(code, err, "run", "dist_coeffs must each be at most 1000 in size")


@pytest.mark.slow
def test_a_run_whose_camera_never_sees_the_ball_warns_in_one_line(tmp_path, capsys):
    import cv2

    video = tmp_path / "black.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    for _ in range(30):
        writer.write(np.zeros((480, 640, 3), np.uint8))
    writer.release()
    calibration = calibration_file(tmp_path / "cal.json", 640, 480)
    code, out, err = twin_cli(emulated_can_run("h32-black", str(video), calibration, steps=10), capsys)
    assert code == 0, err
    assert "ball measured in 0 % of steps" in out
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert warnings == [
        "twin run: warning: episode 0: the ball was measured in 0 % of steps (under 50 %); are the board's "
        "markers in the camera's view, lit, and is the calibration this camera's?"
    ]


# --- Messages that now say what is wrong ---------------------------------------------------


def test_a_missing_can_interface_is_named_at_once_not_blamed_on_the_world_stream(tmp_path, capsys):
    argv = ["run", "--backend", "can", "--can-interface", "socketcan", "--can-channel", "h32nosuch0",
            "--camera", "sim", "--steps", "5"]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "run", "cannot open the CAN bus", "interface='socketcan' channel='h32nosuch0'")
    assert "world" not in err and "udp_multicast" not in err


def test_an_unknown_can_interface_lists_python_cans_interfaces_not_wiring(capsys):
    argv = ["run", "--backend", "can", "--can-interface", "nosuchiface", "--can-channel", "x", "--camera", "sim"]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "run", "Unknown CAN interface 'nosuchiface'. Valid CAN interfaces:", "socketcan",
                          "udp_multicast", "virtual")
    assert "wiring" not in err


def test_an_option_a_command_does_not_know_gets_that_commands_usage(capsys):
    code, _, err = twin_cli(["emulate-arm", "--can-interface", "virtual", "--can-channel", "x", "--nosuch"], capsys)
    assert code == 2 and err.startswith("usage: twin emulate-arm")
    assert err.splitlines()[-1] == "twin emulate-arm: error: unrecognized arguments: --nosuch"


def test_emulate_arm_takes_the_bitrate_as_run_spells_it(capsys):
    code, _, err = twin_cli(["emulate-arm", "--can-interface", "virtual", "--can-channel", "x", "--can-bitrate", "5"], capsys)
    assert_one_error_line(code, err, "emulate-arm", "argument --can-bitrate/--bitrate: expected an integer in")


def test_participant_help_is_plain_text(capsys):
    with pytest.raises(SystemExit):
        main(["participant", "--help"])
    description = capsys.readouterr().out.split("\n\n")[1]
    assert description.startswith("One person of a study with people meets every method")
    assert "``" not in description
