"""The fault matrix of KinovaMico against the project's stand-in of Kinova's command layer
(tests/kinova_stub): each fault is one line, and the stand-in's log of points shows nothing
beyond a bounded-deceleration ramp to rest once the fault was detectable."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import kinova_stub
from robots.mico.errors import FeedbackTimeout, TrackingError, UntrustedReading
from robots.mico.kinova import KinovaArmConfig, KinovaMico, KinovaSdk
from robots.mico.kinova.errors import KinovaCallHung, KinovaDeviceNotFound, KinovaSdkMissing
from robots.mico.kinova.sdk import check_library
from robots.mico.limits import ACCELERATION_LIMIT
from test_kinova_arm import StubClock, raised, stub, wait_for, wait_stopped  # noqa: F401 (fixtures)
from test_kinova_run import board_video  # noqa: F401 (a fixture: the board's video and calibration)

pytestmark = pytest.mark.timeout(60)

# The most a point may differ from the one before [deg/s]: 200 deg/s^2 for 10 ms, and the
# float32 of the point's layout.
STEP_DEG_S = float(np.rad2deg(ACCELERATION_LIMIT.max())) * 0.01 + 1e-3
# Points of the longest ramp (48 deg/s at 2 deg/s per point), the erase's zero point, one spare.
RAMP_POINTS = 24 + 2
# The streamed velocity's direction per joint, away from joint 2 and 3's range ends at home.
DRIVE = np.array([1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
JOINT_4 = 3
# A gap between points [s] after which the FIFO may have run dry (the stream takes the base
# for standing once the gap exceeds the points the FIFO held, plus two cycles).
GAP = 0.015


def assert_only_a_ramp_after(points: np.ndarray, times: np.ndarray, fault: int, delay: int = 0) -> None:
    """The points [deg/s] sent at ``times`` [s]: all finite, each within the acceleration
    limit of the one before (or of rest after a gap, in which the FIFO may have run dry and
    the base stopped), and from at most ``delay`` points after ``fault`` on, every joint's speed only
    falls, to zero, within one ramp."""
    assert fault >= 0, "the fault never started"
    assert np.isfinite(points).all()
    before = np.vstack([np.zeros(6), points[:-1]])
    steps = np.abs(points - before)
    # After a gap the base may have run its FIFO dry and stand: a point may start from rest.
    gaps = np.diff(np.r_[-np.inf, times]) > GAP
    steps[gaps] = np.minimum(steps[gaps], np.abs(points[gaps]))
    assert steps.max() <= STEP_DEG_S, f"a velocity step of {steps.max():.2f} deg/s between two points"
    after = np.abs(points[fault:])
    grows = np.flatnonzero((after[1:] > after[:-1] + 1e-4).any(axis=1))
    ramp_start = int(grows[-1]) + 1 if grows.size else 0
    assert ramp_start <= delay, f"the speed still grew {ramp_start} points after the fault"
    assert len(after) <= delay + RAMP_POINTS, f"{len(after)} points after the fault"
    np.testing.assert_array_equal(points[-1], 0.0)


def driven_into(stub: kinova_stub.Stub, kind: str, after: int = 40):
    """Connects on the stand-in's manual clock, streams every joint at its speed limit (targets
    half a second apart), and injects ``kind`` on joint 4 from the ``after``-th angle reading."""
    stub.fault(kind, JOINT_4, after)
    arm = KinovaMico(KinovaArmConfig(stub.path, control_dt=0.5), clock=StubClock(stub))
    arm.connect()
    arm.send_targets(arm.read_state().position + DRIVE)
    return arm


@pytest.mark.parametrize(
    "kind, error, message, delay",
    [
        ("nan", UntrustedReading, r"^Kinova's GetAngularPosition: joint_4 read nan: a joint reading must be a finite angle; the arm was stopped\.$", 0),
        ("inf", UntrustedReading, r"^Kinova's GetAngularPosition: joint_4 read inf: a joint reading must be a finite angle", 0),
        ("huge", UntrustedReading, r"^Kinova's GetAngularPosition: joint_4 read 1e\+30 deg: a continuous joint's reading must be within \+-3600 deg", 0),
        ("jump", UntrustedReading, r"^Kinova's GetAngularPosition: joint_4 read [\d.]+ deg, (29|30).\d\d deg from its reading 10 ms before: at most 2.48 deg is possible at 48 deg/s", 0),
        ("frozen", TrackingError, r"^joint_4's reading is [\d.]+ deg off the commanded motion for \d+ ms \(at most 5.0 deg for 200 ms\)", 40),
        ("block", FeedbackTimeout, r"^no joint reading from Kinova's SDK for 2000 ms \(GetAngularPosition took that long", 0),
    ],
)
def test_a_reading_fault_is_one_line_and_the_stream_only_ramps_to_rest_after_it(stub, kind, error, message, delay):
    arm = driven_into(stub, kind)
    try:
        wait_for(lambda: arm._error is not None, f"the {kind} fault to be caught")
        caught = raised(arm)
        assert isinstance(caught, error), caught
        assert "\n" not in str(caught)
        assert re.search(message, str(caught)), str(caught)
        wait_stopped(arm)
        calls = stub.calls()
        after_ramp = calls[len(calls) - 1 - calls[::-1].index("EraseAllTrajectories"):]
        assert after_ramp[1:3] == ["SendBasicTrajectory", "StopControlAPI"]  # the zero point, control released
    finally:
        arm.disconnect()
    points = stub.point_values()
    assert len(points) > 30  # the joints were moving when the fault came
    assert_only_a_ramp_after(points, stub.point_times(), stub.fault_point, delay)
    if kind != "block":  # joint 4 was at its 48 deg/s when the reading went wrong
        assert abs(points[stub.fault_point - 1, JOINT_4]) == pytest.approx(48.0, abs=0.1)


def test_the_velocity_points_of_a_full_speed_move_never_step_beyond_the_acceleration_limit(stub):
    arm = KinovaMico(KinovaArmConfig(stub.path, control_dt=0.5), clock=StubClock(stub))
    with arm:
        q = arm.read_state().position
        for sign in (1.0, -1.0, 1.0):  # full speed one way, then reversed
            arm.send_targets(q + sign * DRIVE)
            start = stub.time()
            wait_for(lambda: stub.time() - start >= 0.5, "half a second of the stand-in's time")
            q = arm.read_state().position
    points = stub.point_values()
    steps = np.abs(np.diff(np.vstack([np.zeros(6), points]), axis=0))
    assert steps.max() <= STEP_DEG_S
    assert np.abs(points).max() == pytest.approx(48.0, abs=0.1)  # and the speed limit was reached


@pytest.mark.slow
def test_a_call_blocked_in_the_library_is_caught_while_it_is_still_inside_and_shutdown_waits_for_it(stub):
    """On the wall clock: the stand-in's blocked call really blocks 2 s."""
    stub.fault("block", JOINT_4, 20)
    arm = KinovaMico(KinovaArmConfig(stub.path))
    arm.connect()
    try:
        wait_for(lambda: arm._error is not None, "the watchdog")
        inside = arm.sdk.in_call
        caught = raised(arm)
        assert isinstance(caught, KinovaCallHung) and caught.function == "GetAngularPosition"
        assert inside is not None and inside[0] == "GetAngularPosition"  # caught before it returned
        assert "\n" not in str(caught) and "(at most 100 ms)" in str(caught)
    finally:
        arm.disconnect()
    assert stub.most_inside == 1  # no shutdown call ran while the blocked one was inside
    assert stub.calls()[-2:] == ["StopControlAPI", "CloseAPI"] and not any(stub.state.values())
    assert_only_a_ramp_after(stub.point_values(), stub.point_times(), stub.fault_point, 0)


def test_init_api_failing_is_retried_on_no_device_then_closed_and_nothing_is_sent(stub):
    stub.fail("InitAPI", 1015)
    with pytest.raises(KinovaDeviceNotFound, match=r"ERROR_NO_DEVICE_FOUND \(1015\) 3 times"):
        KinovaMico(KinovaArmConfig(stub.path), clock=StubClock(stub)).connect()
    assert stub.calls() == ["InitAPI"] * 3 + ["CloseAPI"]
    assert stub.points == 0


def test_init_api_is_retried_until_the_arm_enumerates(stub):
    stub.fail("InitAPI", 1015, times=2)
    with KinovaMico(KinovaArmConfig(stub.path), clock=StubClock(stub)) as arm:
        assert arm.is_connected and arm.firmware == "6.2.5"
    assert stub.calls()[:3] == ["InitAPI"] * 3


def test_a_wrong_serial_sends_nothing_to_the_sdks_default_device(stub):
    stub.devices(("PJ-A", 1))
    with pytest.raises(KinovaDeviceNotFound, match="no Kinova arm with serial 'PJ-C' on USB; arms found: PJ-A"):
        KinovaMico(KinovaArmConfig(stub.path, serial="PJ-C"), clock=StubClock(stub)).connect()
    assert stub.calls() == ["InitAPI", "RefresDevicesList", "GetDevices", "CloseAPI"]
    assert stub.points == 0


def test_a_library_missing_a_function_is_refused_naming_it(tmp_path_factory):
    if kinova_stub.compiler() is None:
        pytest.skip("no C compiler (cc) on PATH")
    partial = kinova_stub.build(tmp_path_factory.mktemp("partial"), "STUB_WITHOUT_GETANGULARCURRENT")
    with pytest.raises(KinovaSdkMissing, match=r"is not Kinova's USB command layer: it lacks GetAngularCurrent;"):
        KinovaSdk(partial)


# The --kinova-lib path, checked before anything loads it.


def refused_paths(tmp_path: Path, stub_path: Path) -> dict[str, tuple[str, str]]:
    fifo = tmp_path / "fifo.so"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.so"
    folder.mkdir()
    truncated = tmp_path / "truncated.so"
    truncated.write_bytes(stub_path.read_bytes()[:12])
    loop = tmp_path / "loop.so"
    loop.symlink_to(tmp_path / "loop2.so")
    (tmp_path / "loop2.so").symlink_to(loop)
    text = tmp_path / "notlib.so"
    text.write_text("not a library\n")
    cut = tmp_path / "cut.so"
    cut.write_bytes(stub_path.read_bytes()[:4096])  # an ELF header, the rest missing
    return {
        "fifo": (str(fifo), "is a FIFO, not a library file"),
        "folder": (str(folder), "is a folder, not a library file"),
        "truncated": (str(truncated), "is not a shared library (no ELF header)"),
        "cut": (str(cut), "is a shared library cut short (4096 bytes of at least"),
        "empty": ("", "--kinova-lib is empty"),
        "loop": (str(loop), "cannot be reached (Too many levels of symbolic links)"),
        "notlib": (str(text), "is not a shared library (no ELF header)"),
        "missing": (str(tmp_path / "nope.so"), "does not exist"),
    }


@pytest.mark.parametrize("case", ["fifo", "folder", "truncated", "cut", "empty", "loop", "notlib", "missing"])
def test_a_kinova_lib_that_is_not_a_library_file_is_one_line_saying_what_it_is(tmp_path, stub_path, case):
    path, message = refused_paths(tmp_path, stub_path)[case]
    with pytest.raises(KinovaSdkMissing) as info:
        KinovaSdk(path)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_checked_library_is_named_by_its_absolute_path(stub_path, monkeypatch):
    monkeypatch.chdir(stub_path.parent)
    assert check_library(stub_path.name) == stub_path.absolute()


# The run: one line and exit 2, or 137 for SIGKILL.


def run_command(stub_path: Path, video: Path, calibration: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-c", "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))",
        "run", "--backend", "kinova", "--kinova-lib", str(stub_path), "--camera", str(video),
        "--calibration", str(calibration), "--board", "open", "--robot", "level", *extra,
    ]


def started(tmp_path: Path, stub_path: Path, board_video, fault: str, *extra: str) -> tuple[subprocess.Popen, kinova_stub.StubFiles]:
    """``twin run`` on the stand-in in a process of its own, the stand-in starting at the
    twin's grip pose (as the run's own test does) with ``fault``."""
    from robots.mico.kinova import units

    video, calibration, grip = board_video
    files = kinova_stub.StubFiles(tmp_path)
    env = dict(os.environ, MUJOCO_GL="egl", **files.env(units.angles_to_kinova(grip), fault),
               PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1]), str(Path(__file__).parent)]))
    process = subprocess.Popen(
        run_command(stub_path, video, calibration, *extra), env=env, stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    process.stdin.write("\n" * 8)
    process.stdin.flush()
    return process, files


@pytest.mark.timeout(180)
@pytest.mark.parametrize(
    "kind, message, delay",
    [("nan", "joint_4 read nan", 0), ("inf", "joint_4 read inf", 0), ("huge", "joint_4 read 1e+30 deg", 0),
     ("jump", "deg from its reading", 0), ("block", "not returned", 0),
     # A frozen reading is detectable only once the joint has been driven past the bound:
     # within a second of the random policy's commands.
     ("frozen", "joint_4's reading is", 100)],
)
@pytest.mark.slow
def test_a_run_whose_reading_goes_wrong_ends_in_one_line_and_exit_2(tmp_path, stub_path, board_video, kind, message, delay):
    process, files = started(tmp_path, stub_path, board_video, f"{kind}:3:60", "--episodes", "1", "--steps", "200",
                             "--robot", "random")
    out, err = process.communicate(timeout=170)
    assert process.returncode == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert lines[-1].startswith("twin run: error:") and message in lines[-1], err
    values, times, fault = files.points()
    assert_only_a_ramp_after(values, times, fault, delay)
    assert files.calls()[-2:] == ["StopControlAPI", "CloseAPI"]


@pytest.mark.timeout(180)
@pytest.mark.parametrize(
    "extra, env, message, calls",
    [
        (["--kinova-serial", "PJ-C"], {}, "no Kinova arm with serial 'PJ-C' on USB; arms found: PJ00000001030706",
         ["InitAPI", "RefresDevicesList", "GetDevices", "CloseAPI"]),
        ([], {"KINOVASTUB_FAIL": "InitAPI:1015"}, "ERROR_NO_DEVICE_FOUND (1015) 3 times", ["InitAPI"] * 3 + ["CloseAPI"]),
        ([], {"KINOVASTUB_FAIL": "InitAPI:2002"}, "ERROR_LOAD_COMM_DLL (2002)", ["InitAPI", "CloseAPI"]),
    ],
    ids=["wrong-serial", "no-device", "no-comm-layer"],
)
@pytest.mark.slow
def test_a_run_that_cannot_reach_its_arm_ends_in_one_line_and_exit_2_having_sent_nothing(
    tmp_path, stub_path, board_video, monkeypatch, extra, env, message, calls
):
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    process, files = started(tmp_path, stub_path, board_video, "", "--episodes", "1", "--steps", "20", *extra)
    out, err = process.communicate(timeout=170)
    assert process.returncode == 2 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith("twin run: error:") and message in err
    assert files.calls() == calls
    assert not files.points_path.exists() or files.points_path.read_text() == ""


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_a_run_on_a_library_missing_a_function_ends_in_one_line_and_exit_2(tmp_path, board_video, tmp_path_factory):
    if kinova_stub.compiler() is None:
        pytest.skip("no C compiler (cc) on PATH")
    partial = kinova_stub.build(tmp_path_factory.mktemp("partial"), "STUB_WITHOUT_GETANGULARCURRENT")
    process, files = started(tmp_path, partial, board_video, "", "--episodes", "1", "--steps", "20")
    out, err = process.communicate(timeout=170)
    assert process.returncode == 2 and "Traceback" not in err, err
    assert "twin run: error:" in err and "it lacks GetAngularCurrent" in err.strip().splitlines()[-1]
    assert files.calls() == []


# KinovaProcess: the stream in a process of its own.


@pytest.mark.slow
def test_the_stream_process_answers_as_kinovamico_does_and_stop_is_a_signal(stub_path, tmp_path, monkeypatch):
    from robots.mico.errors import ArmStopped
    from robots.mico.kinova.process import KinovaProcess

    files = kinova_stub.StubFiles(tmp_path)
    for name, value in files.env().items():
        monkeypatch.setenv(name, value)
    with KinovaProcess(KinovaArmConfig(stub_path, control_dt=0.05)) as arm:
        assert arm.pid is not None and arm.firmware == "6.2.5"
        q = arm.read_state().position
        sent = arm.send_targets(q + 0.01)
        np.testing.assert_allclose(sent, q + 0.01)
        arm.stop()  # SIGUSR1: the stream's process ramps to rest
        with pytest.raises(ArmStopped):
            for _ in range(50):
                arm.send_targets(q)
                time.sleep(0.01)
        assert arm.points_sent > 0
    assert files.calls()[-2:] == ["StopControlAPI", "CloseAPI"]
    values, times, _ = files.points()
    np.testing.assert_array_equal(values[-1], 0.0)


@pytest.mark.slow
def test_an_untrusted_reading_in_the_stream_process_is_raised_here_as_itself(stub_path, tmp_path, monkeypatch):
    from robots.mico.kinova.process import KinovaProcess

    files = kinova_stub.StubFiles(tmp_path)
    for name, value in files.env(fault="nan:3:20").items():
        monkeypatch.setenv(name, value)
    with KinovaProcess(KinovaArmConfig(stub_path)) as arm:
        with pytest.raises(UntrustedReading, match="joint_4 read nan") as info:
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                arm.read_state()
                time.sleep(0.01)
        assert info.value.joint == "joint_4"


@pytest.mark.slow
def test_a_stream_process_that_dies_is_an_io_process_lost_naming_it(stub_path, tmp_path, monkeypatch):
    from robots.mico.errors import IOProcessLost
    from robots.mico.kinova.process import KinovaProcess

    for name, value in kinova_stub.StubFiles(tmp_path).env().items():
        monkeypatch.setenv(name, value)
    arm = KinovaProcess(KinovaArmConfig(stub_path))
    arm.connect()
    os.kill(arm.pid, signal.SIGKILL)
    with pytest.raises(IOProcessLost, match=r"the Kinova stream's process \(pid \d+\) died \(killed by SIGKILL\)"):
        for _ in range(100):
            arm.read_state()
            time.sleep(0.01)
    arm.disconnect()
    assert not arm.is_connected


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_a_run_killed_with_sigkill_exits_137_and_its_stream_ramps_the_arm_to_rest(tmp_path, stub_path, board_video):
    process, files = started(tmp_path, stub_path, board_video, "", "--episodes", "1", "--steps", "2000")
    try:
        wait_for(lambda: len(files.points()[0]) > 100, "the stream", timeout=150)
    finally:
        process.send_signal(signal.SIGKILL)
        process.communicate(timeout=30)
    killed_at = len(files.points()[0])
    assert process.returncode == -signal.SIGKILL  # a shell reports it as 137
    # The stream's process sees its parent gone, ramps the arm to rest and hands control back.
    wait_for(lambda: files.calls()[-1:] == ["CloseAPI"], "the stream's process to hand control back", timeout=10)
    values, times, _ = files.points()
    assert_only_a_ramp_after(values, times, killed_at, delay=15)
    assert files.calls()[-2:] == ["StopControlAPI", "CloseAPI"]


@pytest.mark.slow
def test_a_library_that_never_returns_does_not_hang_the_shutdown_and_says_what_was_skipped(stub):
    """On the wall clock: every call of the stand-in now takes 8 s, longer than the shutdown
    waits for the library's mutex."""
    arm = KinovaMico(KinovaArmConfig(stub.path))
    arm.connect()
    stub.stall(8.0)
    wait_for(lambda: arm._error is not None, "the watchdog")
    assert isinstance(raised(arm), KinovaCallHung)
    arm.disconnect()
    assert not arm.is_connected
    [skipped] = arm.shutdown_errors
    assert "was not called: the SDK is still inside" in skipped and "The shutdown was skipped" in skipped
    assert stub.most_inside == 1  # nothing entered the library beside the hung call
    stub.stall(0.0)


@pytest.mark.parametrize("case", ["fifo", "folder", "truncated", "empty", "loop", "notlib"])
@pytest.mark.slow
def test_twin_run_refuses_a_kinova_lib_that_is_not_a_library_in_one_line(tmp_path, stub_path, board_video, capsys, case):
    from cli.main import main

    path, message = refused_paths(tmp_path, stub_path)[case]
    video, calibration, _ = board_video
    code = main(["run", "--backend", "kinova", "--kinova-lib", path, "--camera", str(video),
                 "--calibration", str(calibration), "--steps", "5"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("twin run: error:") and message in err
