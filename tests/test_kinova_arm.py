"""KinovaMico through a C stand-in of Kinova's USB command layer (tests/kinova_stub), built
with the system's compiler and loaded with ctypes exactly as Kinova's library would be."""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

import kinova_stub
from robots.mico import HOME, JOINT_LOWER, JOINT_UPPER, MICO_XML, VELOCITY_LIMIT
from robots.mico.limits import HOME_DEG
from robots.mico.errors import (
    ArmStopped,
    FeedbackTimeout,
    InvalidTargetError,
    MicoError,
    NoSafeTarget,
    NotConnectedError,
    UntrustedReading,
)
from robots.mico.kinova import KinovaArmConfig, KinovaMico, KinovaSdk, units
from robots.mico.kinova import types as t
from robots.mico.kinova.arm import BACKLOG_LIMIT, STREAM_PERIOD
from robots.mico.kinova.errors import (
    KinovaCallFailed,
    KinovaDeviceNotFound,
    KinovaSdkMissing,
    TrajectoryBacklog,
)
from test_mico_model import dh_forward_kinematics, rotation_angle

pytestmark = pytest.mark.timeout(30)


@pytest.fixture
def stub(stub_path):
    s = kinova_stub.Stub(stub_path)
    s.reset()
    yield s
    s.reset()


class StubClock:
    """The stub's manual clock, moved by the backend's waits: time runs only as the loop
    waits, so the stream's schedule is exact and the test never waits for wall time."""

    def __init__(self, stub: kinova_stub.Stub) -> None:
        self.stub = stub
        stub.set_time(1000.0)

    def now(self) -> float:
        return self.stub.time()

    def sleep(self, seconds: float) -> None:
        self.stub.set_time(self.stub.time() + max(0.0, seconds))
        time.sleep(0.0002)  # let the other thread run


@pytest.fixture
def clock(stub) -> StubClock:
    return StubClock(stub)


@pytest.fixture
def connected(stub, clock):
    arm = KinovaMico(KinovaArmConfig(stub.path, control_dt=0.05), clock=clock)
    arm.connect()
    yield arm
    arm.disconnect()


def wait_for(condition, what: str, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"waited {timeout} s for {what}")
        time.sleep(0.001)


def wait_stopped(arm: KinovaMico) -> None:
    """Waits until the stream has ramped down and erased the trajectories."""
    wait_for(lambda: arm._stops_done == arm._stop_requests, "the stop")


def run_for(stub: kinova_stub.Stub, seconds: float) -> None:
    """Lets the stream run for ``seconds`` of stub time."""
    start = stub.time()
    wait_for(lambda: stub.time() - start >= seconds, f"{seconds} s of stub time")


def raised(arm: KinovaMico) -> MicoError:
    with pytest.raises(MicoError) as info:
        arm.read_state()
    return info.value


# The layout.


@pytest.mark.parametrize("name", sorted(t.SIZES))
@pytest.mark.slow
def test_each_structure_has_the_headers_size_in_python_and_in_the_c_stand_in(stub, name):
    assert ctypes.sizeof(t.STRUCTS[name]) == t.SIZES[name] == stub.sizeof(name)


def test_every_return_code_is_named_from_the_headers_and_an_unknown_one_says_so():
    assert t.error_name(1015) == "ERROR_NO_DEVICE_FOUND (1015)"
    assert t.error_name(2101) == "ERROR_API_NOT_INITIALIZED (2101)"
    assert "do not list" in t.error_name(4242)


# Loading the library.


def test_a_missing_library_is_one_line_saying_where_to_get_it_and_the_udev_rule(tmp_path):
    with pytest.raises(KinovaSdkMissing) as info:
        KinovaMico(KinovaArmConfig(tmp_path / "USBCommandLayerUbuntu.so"))
    message = str(info.value)
    assert "\n" not in message
    assert "kinova_driver/lib/x86_64-linux-gnu" in message and "Kinova's site" in message
    assert 'ATTR{idVendor}=="22cd"' in message


def test_a_library_that_is_not_kinovas_names_the_functions_it_lacks():
    libm = ctypes.util.find_library("m")
    path = next(p for p in (Path("/lib/x86_64-linux-gnu") / libm, Path("/usr/lib64") / libm, Path("/lib64") / libm) if p.exists())
    with pytest.raises(KinovaSdkMissing, match="lacks GetAPIVersion, InitAPI, CloseAPI"):
        KinovaSdk(path)


def test_a_bare_library_name_is_not_searched_on_the_loaders_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(KinovaSdkMissing, match="'libm.so.6' does not exist"):
        KinovaSdk("libm.so.6")


def test_the_api_version_is_read_before_init(stub):
    assert KinovaSdk(stub.path).api_version() == (5, 2, 0)
    assert not stub.state["initialized"]


# Connecting.


def test_connect_takes_control_the_way_kinova_ros_does_and_reads_the_home_pose(stub, connected):
    calls = stub.calls()
    assert calls[:9] == [
        "InitAPI", "RefresDevicesList", "GetDevices", "SetActiveDevice",
        "StartControlAPI", "StopControlAPI", "StartControlAPI",  # the kick-start
        "SetAngularControl", "EraseAllTrajectories",
    ]
    assert stub.state == {"initialized": True, "active": True, "control": True, "angular": True}
    state = connected.read_state()
    np.testing.assert_allclose(state.position, HOME, atol=1e-6)
    np.testing.assert_allclose(state.velocity, 0.0)
    assert np.all(np.isfinite(state.torque)) and abs(state.torque[1]) > 0.1  # gravity on the shoulder
    assert np.all(state.current > 0)
    assert connected.device.SerialNumber == b"PJ00000001030706"


def test_connect_picks_the_arm_by_its_serial_number(stub, clock):
    stub.devices(("PJ-A", 1), ("PJ-B", 5))
    with KinovaMico(KinovaArmConfig(stub.path, serial="PJ-B"), clock=clock):
        assert stub.active_serial() == "PJ-B"


@pytest.mark.parametrize(
    "devices, serial, message",
    [
        ((("PJ-A", 1), ("PJ-B", 1)), None, "2 Kinova arms on USB: PJ-A (MICO_6DOF_SERVICE), PJ-B (MICO_6DOF_SERVICE); choose one with --kinova-serial"),
        ((("PJ-A", 1),), "PJ-C", "no Kinova arm with serial 'PJ-C' on USB; arms found: PJ-A"),
        ((), None, "GetDevices lists no Kinova arm"),
        ((("PJ-J", 3),), None, "not a 6-DOF MICO"),
    ],
    ids=["two-arms", "unknown-serial", "none", "a-jaco"],
)
def test_a_wrong_arm_is_one_line_and_the_sdk_is_closed_again(stub, clock, devices, serial, message):
    stub.devices(*devices)
    arm = KinovaMico(KinovaArmConfig(stub.path, serial=serial), clock=clock)
    with pytest.raises(KinovaDeviceNotFound, match=message.replace("(", r"\(").replace(")", r"\)")) as info:
        arm.connect()
    assert "\n" not in str(info.value)
    assert stub.calls()[-1] == "CloseAPI" and not stub.state["initialized"]
    assert not arm.is_connected


def test_no_arm_plugged_in_is_init_apis_no_device_found_with_the_udev_rule(stub, clock):
    stub.fail("InitAPI", 1015)
    with pytest.raises(KinovaDeviceNotFound, match=r"ERROR_NO_DEVICE_FOUND \(1015\).*udev rule"):
        KinovaMico(KinovaArmConfig(stub.path), clock=clock).connect()


def test_no_comm_layer_beside_the_command_layer_says_to_put_it_on_the_loaders_path(stub, clock):
    stub.fail("InitAPI", 2002)
    with pytest.raises(KinovaSdkMissing, match=r"ERROR_LOAD_COMM_DLL \(2002\).*LD_LIBRARY_PATH"):
        KinovaMico(KinovaArmConfig(stub.path), clock=clock).connect()


@pytest.mark.parametrize(
    "function",
    ["RefresDevicesList", "GetDevices", "SetActiveDevice", "StartControlAPI", "SetAngularControl",
     "EraseAllTrajectories", "GetAngularPosition", "GetAngularVelocity", "GetAngularForce",
     "GetAngularCurrent", "GetGlobalTrajectoryInfo"],
)
def test_each_failing_call_of_connect_is_named_with_its_code_and_the_sdk_is_closed(stub, clock, function):
    stub.fail(function, 2100, times=1)
    arm = KinovaMico(KinovaArmConfig(stub.path), clock=clock)
    with pytest.raises(KinovaCallFailed) as info:
        arm.connect()
    assert str(info.value).startswith(f"Kinova's {function} returned ERROR_INVALID_PARAM (2100)")
    assert info.value.function == function and not arm.is_connected
    assert stub.calls()[-1] == "CloseAPI" and not stub.state["initialized"]
    assert stub.points <= 1  # at most the zero-velocity point of the stop: no stream


def test_calls_before_connect_and_after_disconnect_say_connect_first(stub, clock):
    arm = KinovaMico(KinovaArmConfig(stub.path), clock=clock)
    with pytest.raises(NotConnectedError, match="connect"):
        arm.read_state()
    arm.connect()
    arm.disconnect()
    arm.disconnect()  # idempotent
    with pytest.raises(NotConnectedError):
        arm.send_targets(HOME)


# The stream.


def test_the_stream_sends_one_velocity_point_per_10_ms_of_the_clock(stub, connected):
    start_points, start = stub.points, stub.time()
    run_for(stub, 1.0)
    rate = (stub.points - start_points) / (stub.time() - start)
    assert 99.0 <= rate <= 101.0
    intervals = np.diff(stub.point_times()[-50:])
    np.testing.assert_allclose(intervals, STREAM_PERIOD, atol=1.5e-3)


def test_the_stream_drives_the_joints_to_the_targets_the_ik_gives(stub, connected):
    q = connected.read_state().position
    target = q + np.deg2rad([1.5, -1.5, 1.5, -2.0, 2.0, -2.0])  # within one 50 ms step
    sent = connected.send_targets(target)
    np.testing.assert_allclose(sent, target)
    run_for(stub, 0.3)
    np.testing.assert_allclose(np.deg2rad(stub.angles()), target, atol=np.deg2rad(0.05))
    np.testing.assert_allclose(connected.read_state().position, target, atol=np.deg2rad(0.05))


def test_a_far_target_is_clipped_to_one_speed_step_and_the_stream_to_the_speed_limits(stub, connected):
    q = connected.read_state().position
    sent = connected.send_targets(q + 1.0)
    np.testing.assert_allclose(sent, q + VELOCITY_LIMIT * 0.05)
    run_for(stub, 0.05)
    point = stub.last_point()
    assert np.all(np.abs(point[:6]) <= np.rad2deg(VELOCITY_LIMIT) + 1e-3) and point[6] == 0.0


def test_the_velocity_reading_is_doubled_into_the_joints_speed(stub, clock):
    # Targets half a second apart: the stream runs joint 1 at its speed limit from 0.18 s
    # (the acceleration limit) to about 0.42 s. Read mid-way, at 0.3 s: the reading
    # can be a few stream points old when its thread runs late, and at 0.2 s that was
    # still the ramp up (0.593 rad/s, 0.17 s into it).
    with KinovaMico(KinovaArmConfig(stub.path, control_dt=0.5), clock=clock) as arm:
        arm.send_targets(arm.read_state().position + np.r_[1.0, np.zeros(5)])
        run_for(stub, 0.3)
        velocity = arm.read_state().velocity
    assert velocity[0] == pytest.approx(VELOCITY_LIMIT[0], rel=1e-3)  # the stub reports half
    np.testing.assert_allclose(velocity[1:], 0.0, atol=1e-6)


def test_a_target_outside_a_joint_range_is_clipped_into_it_and_the_joint_stays_in(stub, clock):
    stub.set_angles([275.0, 50.5, 57.4, 240.8, 82.8, 75.8])
    with KinovaMico(KinovaArmConfig(stub.path, control_dt=0.05), clock=clock) as arm:
        for _ in range(10):
            sent = arm.send_targets(arm.read_state().position - np.r_[0.0, 1.0, 0, 0, 0, 0])
            assert sent[1] >= JOINT_LOWER[1]
            run_for(stub, 0.05)
        assert stub.angles()[1] >= 50.0 - 1e-9
        assert np.rad2deg(arm.read_state().position[1]) == pytest.approx(50.0, abs=0.05)


def test_invalid_targets_raise_and_change_nothing(stub, connected):
    q = connected.read_state().position
    connected.send_targets(q)
    for bad in (np.r_[np.nan, q[1:]], q[:5], "home"):
        with pytest.raises(InvalidTargetError):
            connected.send_targets(bad)
    run_for(stub, 0.1)
    np.testing.assert_allclose(connected.read_state().position, q, atol=1e-6)


def test_a_joint_measured_just_outside_its_range_has_no_safe_target_and_stops_the_arm(stub, clock):
    stub.set_angles([275.0, 49.0, 57.4, 240.8, 82.8, 75.8])  # within the readings' 2 deg margin
    with KinovaMico(KinovaArmConfig(stub.path, control_dt=0.01), clock=clock) as arm:
        with pytest.raises(NoSafeTarget, match=r"joint_2 measured at \[49.0\] deg"):
            arm.send_targets(arm.read_state().position)
        wait_stopped(arm)
        with pytest.raises(NoSafeTarget):
            arm.read_state()


def test_a_joint_read_far_outside_its_range_is_an_untrusted_reading_and_nothing_is_streamed(stub, clock):
    stub.set_angles([275.0, 20.0, 57.4, 240.8, 82.8, 75.8])
    arm = KinovaMico(KinovaArmConfig(stub.path, control_dt=0.05), clock=clock)
    with pytest.raises(UntrustedReading, match=r"Kinova's GetAngularPosition: joint_2 read 20.00 deg: outside its range 50 to 310 deg"):
        arm.connect()
    assert not arm.is_connected and stub.calls()[-2:] == ["StopControlAPI", "CloseAPI"]
    np.testing.assert_allclose(stub.last_point(), 0.0)  # at most the stop's zero point


# Stop and disconnect.


def test_stop_erases_the_trajectories_and_sends_zero_velocity_then_nothing(stub, connected):
    connected.send_targets(connected.read_state().position + 0.02)
    run_for(stub, 0.05)
    connected.stop()
    wait_stopped(connected)
    calls = stub.calls()
    after = calls[len(calls) - 1 - calls[::-1].index("EraseAllTrajectories"):]
    assert after[1] == "SendBasicTrajectory"
    np.testing.assert_allclose(stub.last_point(), 0.0)
    points = stub.points
    run_for(stub, 0.1)
    assert stub.points == points
    assert stub.fifo_count == 0
    connected.read_state()  # the readings go on
    with pytest.raises(ArmStopped, match="disconnect"):
        connected.send_targets(connected.read_state().position)


def test_disconnect_stops_then_releases_control_and_closes_the_api(stub, clock):
    arm = KinovaMico(KinovaArmConfig(stub.path), clock=clock)
    arm.connect()
    run_for(stub, 0.05)
    arm.disconnect()
    calls = stub.calls()
    assert calls[-2:] == ["StopControlAPI", "CloseAPI"]
    assert "EraseAllTrajectories" in calls[9:]
    assert stub.state == {"initialized": False, "active": False, "control": False, "angular": False}
    assert arm.shutdown_errors == []


# Failures while streaming.


@pytest.mark.parametrize(
    "function",
    ["GetAngularPosition", "GetAngularVelocity", "GetAngularForce", "GetAngularCurrent",
     "GetGlobalTrajectoryInfo", "SendBasicTrajectory"],
)
def test_a_call_failing_while_streaming_stops_the_arm_and_is_raised_until_disconnect(stub, connected, function):
    run_for(stub, 0.05)
    stub.fail(function, 2100, times=1)
    wait_for(lambda: connected._error is not None, "the failure")
    for _ in range(2):
        error = raised(connected)
        assert isinstance(error, KinovaCallFailed) and error.function == function
        assert str(error) == (
            f"Kinova's {function} returned ERROR_INVALID_PARAM (2100): the arm's SDK refused "
            "the call; the arm was stopped."
        )
    wait_stopped(connected)
    np.testing.assert_allclose(stub.last_point(), 0.0)
    with pytest.raises(KinovaCallFailed):
        connected.send_targets(HOME)


def test_the_usb_gone_ends_the_stream_and_disconnect_keeps_the_shutdowns_failures(stub, connected):
    run_for(stub, 0.05)
    stub.fail("*", kinova_stub.ERROR_LIBUSB_NO_DEVICE)
    wait_for(lambda: connected._error is not None, "the failure")
    error = raised(connected)
    assert isinstance(error, KinovaCallFailed) and error.link_lost
    assert "ERROR_LIBUSB_NO_DEVICE (1011): the USB link to the arm is gone" in str(error)
    points = stub.points
    time.sleep(0.1)
    assert stub.points == points and not connected._thread.is_alive()
    connected.disconnect()
    assert [e.split(" returned")[0] for e in connected.shutdown_errors] == ["Kinova's StopControlAPI", "Kinova's CloseAPI"]


def test_feedback_older_than_the_limit_stops_the_arm(stub):
    arm = KinovaMico(KinovaArmConfig(stub.path, feedback_timeout=0.1))  # the wall clock: the stall is real
    with arm:
        arm.read_state()
        stub.stall(0.4)  # every call now takes 0.4 s: the USB hangs
        with pytest.raises(FeedbackTimeout, match=r"no joint reading from Kinova's SDK for \d+ ms \([^;]+; feedback timeout 100 ms\)|Kinova's \w+ has not returned for \d+ ms \(at most 100 ms\)"):
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                arm.read_state()
                time.sleep(0.01)
        stub.stall(0.0)
        with pytest.raises(FeedbackTimeout):
            arm.send_targets(HOME)
        wait_stopped(arm)
        points = stub.points
        time.sleep(0.1)
        assert stub.points == points


def test_a_base_taking_points_slower_than_100_hz_is_a_backlog_that_stops_the_arm(stub, connected):
    stub.consume_hz(50.0)
    wait_for(lambda: connected._error is not None, "the backlog")
    error = raised(connected)
    assert isinstance(error, TrajectoryBacklog)
    assert f"(at most {BACKLOG_LIMIT}): points arrive faster than its 100 Hz" in str(error)
    wait_stopped(connected)
    assert stub.fifo_count <= 1  # erased: at most the stop's zero point is left
    np.testing.assert_allclose(stub.last_point(), 0.0)


def test_points_fed_faster_than_100_hz_fill_the_fifo_and_the_code_is_named(stub):
    sdk = KinovaSdk(stub.path)
    sdk.call("InitAPI")
    sdk.call("SetActiveDevice", sdk.devices()[0])
    sdk.call("StartControlAPI")
    with pytest.raises(KinovaCallFailed, match=r"SendBasicTrajectory returned ERROR_OPERATION_INCOMPLETED \(1016\)"):
        for _ in range(100):  # far faster than 100 Hz
            sdk.send_velocity([1.0] * 6)
    assert stub.refused == 1 and stub.fifo_count == 32
    sdk.call("CloseAPI")


# Units and the joint convention.


def test_kinova_degrees_convert_to_radians_and_back():
    deg = np.array([275.29, 167.58, 57.41, -240.83, 442.84, 75.82])
    np.testing.assert_allclose(units.angles_to_kinova(units.angles_from_kinova(deg)), deg)
    np.testing.assert_allclose(units.angles_from_kinova(HOME_DEG), HOME)
    np.testing.assert_allclose(units.velocities_from_kinova([18.0, -5.0, 0, 0, 0, 350.0]), np.deg2rad([36.0, -10.0, 0, 0, 0, 340.0]))
    np.testing.assert_allclose(units.velocities_to_kinova(VELOCITY_LIMIT), [35.98, 35.98, 35.98, 48.01, 48.01, 48.01], atol=0.01)


def test_kinovas_joint_angles_put_the_twins_arm_where_kinovas_dh_table_puts_it(stub, clock):
    """The angles the SDK reports, converted, give the model's end effector the pose that
    Kinova's DH table gives for the same API angles: robots/mico's joint convention."""
    model = mujoco.MjModel.from_xml_path(str(MICO_XML))
    data = mujoco.MjData(model)
    site = model.site("attachment_site").id
    rng = np.random.default_rng(3)
    for _ in range(5):
        deg = np.where(np.isfinite(JOINT_LOWER), rng.uniform(60, 300, 6), rng.uniform(-350, 350, 6))
        stub.set_angles(deg)
        with KinovaMico(KinovaArmConfig(stub.path), clock=clock) as arm:
            data.qpos[:] = arm.read_state().position
        mujoco.mj_kinematics(model, data)
        dh = dh_forward_kinematics(np.deg2rad(deg))
        assert np.linalg.norm(data.site_xpos[site] - dh[:3, 3]) < 0.5e-3
        assert rotation_angle(dh[:3, :3].T @ data.site_xmat[site].reshape(3, 3)) < 1e-3
    # The joint ranges are Kinova's, in the same angles.
    np.testing.assert_allclose(np.rad2deg(JOINT_LOWER[1:3]), [50.0, 35.0])
    np.testing.assert_allclose(np.rad2deg(JOINT_UPPER[1:3]), [310.0, 325.0])


# The rate on the wall clock depends on what else the machine runs, so it is measured, not
# asserted: scripts/kinova_stub_timing.py (docs/hardware.md). The clock-driven rate is above.
