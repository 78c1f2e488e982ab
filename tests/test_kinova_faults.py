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
from test_kinova_arm import StubClock, raised, stub, stub_path, wait_for, wait_stopped  # noqa: F401 (fixtures)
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
# A gap between points [s] after which the FIFO (at most a few points) ran dry: the base stands.
GAP = 0.05


def assert_only_a_ramp_after(points: np.ndarray, times: np.ndarray, fault: int, delay: int = 0) -> None:
    """The points [deg/s] sent at ``times`` [s]: all finite, each within the acceleration
    limit of the one before (of rest after a gap in which the FIFO ran dry and the base
    stopped), and from at most ``delay`` points after ``fault`` on, every joint's speed only
    falls, to zero, within one ramp."""
    assert fault >= 0, "the fault never started"
    assert np.isfinite(points).all()
    before = np.vstack([np.zeros(6), points[:-1]])
    gaps = np.diff(np.r_[-np.inf, times]) > GAP
    before[gaps] = 0.0
    steps = np.abs(points - before)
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


def started(tmp_path: Path, stub_path: Path, board_video, fault: str, *extra: str) -> tuple[subprocess.Popen, Path]:
    from robots.mico.kinova import units

    video, calibration, grip = board_video
    points = tmp_path / "points.txt"
    env = dict(os.environ, KINOVASTUB_FAULT=fault, KINOVASTUB_POINTS=str(points), MUJOCO_GL="egl",
               PYTHONPATH=os.pathsep.join([str(Path(__file__).parents[1]), str(Path(__file__).parent)]))
    # The stand-in starts at the twin's grip pose, as the run's own test does.
    env["KINOVASTUB_ANGLES"] = " ".join(f"{a:.6f}" for a in units.angles_to_kinova(grip))
    process = subprocess.Popen(
        run_command(stub_path, video, calibration, *extra), env=env, stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    process.stdin.write("\n" * 8)
    process.stdin.flush()
    return process, points


def logged(points: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """The points the stand-in logged [deg/s], their times [s] and how many came before the
    fault (-1: none)."""
    rows, fault = [], -1
    for line in points.read_text().splitlines():
        if line.startswith("fault"):
            fault = len(rows)
        else:
            rows.append([float(x) for x in line.split()])
    table = np.array(rows).reshape(-1, 7)
    return table[:, 1:], table[:, 0], fault


@pytest.mark.timeout(180)
@pytest.mark.parametrize("kind, message", [("nan", "joint_4 read nan"), ("huge", "joint_4 read 1e+30 deg")])
def test_a_run_whose_reading_goes_wrong_ends_in_one_line_and_exit_2(tmp_path, stub_path, board_video, kind, message):
    process, points = started(tmp_path, stub_path, board_video, f"{kind}:3:60", "--episodes", "1", "--steps", "200")
    out, err = process.communicate(timeout=170)
    assert process.returncode == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and any(message in line for line in lines), err
    assert lines[-1].startswith("twin run: error:") and message in lines[-1]
    values, times, fault = logged(points)
    assert_only_a_ramp_after(values, times, fault, 0)


@pytest.mark.timeout(180)
def test_a_run_killed_with_sigkill_exits_137_and_no_point_follows(tmp_path, stub_path, board_video):
    process, points = started(tmp_path, stub_path, board_video, "", "--episodes", "1", "--steps", "2000")
    try:
        wait_for(lambda: points.exists() and len(points.read_text().splitlines()) > 50, "the stream", timeout=150)
    finally:
        process.send_signal(signal.SIGKILL)
        process.communicate(timeout=30)
    assert process.returncode == -signal.SIGKILL  # a shell reports it as 137
    count = len(points.read_text().splitlines())
    time.sleep(0.2)
    assert len(points.read_text().splitlines()) == count
    values, _, fault = logged(points)
    assert fault == -1 and np.isfinite(values).all() and len(values) > 50
