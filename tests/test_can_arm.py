"""CanMico against the emulator on python-can's virtual bus, with a spy on every frame."""

from __future__ import annotations

import collections
import dataclasses
import os
import re
import signal
import threading
import time
import uuid
from typing import Iterator

import can
import numpy as np
import pytest

from robots.mico import JOINT_LOWER, JOINT_UPPER, VELOCITY_LIMIT
from robots.mico import protocol as p
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig, EmulatorConfig
from robots.mico.emulator import ArmEmulator
from robots.mico.errors import (
    ActuatorFault,
    ArmStopped,
    CanConnectionError,
    EmulatorStopped,
    FeedbackTimeout,
    GatewayLost,
    InvalidTargetError,
    MicoError,
    NoSafeTarget,
    NotConnectedError,
    LinkTooSlow,
    ProtocolError,
    ReadingSaturated,
    TrackingError,
    UntrustedReading,
)
from robots.mico.can_checks import JointReadingGuard, LatencyWatch, braking_target, ramp_targets
from robots.mico.config import FaultPlan
from robots.mico.limits import ACCELERATION_LIMIT

pytestmark = [pytest.mark.timeout(15), pytest.mark.realtime]

DT = 0.01


class Spy:
    """Records every frame on the channel, in the order the bus delivered them."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.decoded: list[p.Frame | None] = []  # each message's frame, decoded once
        self.heard_at: list[float] = []  # monotonic time each message was heard [s]
        self.notifier = can.Notifier(self.bus, [self._hear], timeout=0.01)

    def _hear(self, message: can.Message) -> None:
        # Decoded here, once: decoding the whole record on every poll held the GIL long
        # enough to starve the in-process emulator's feedback thread past the link's timeout.
        self.decoded.append(_decode_or_none(message))
        self.heard_at.append(time.monotonic())

    def heard(self, until: float | None = None, after: float | None = None) -> list[p.Frame | None]:
        """The frames heard (None for a corrupted one), optionally only those heard after
        ``after`` or up to ``until`` [s] (monotonic)."""
        count = min(len(self.heard_at), len(self.decoded))
        pairs = zip(self.heard_at[:count], self.decoded[:count])
        return [f for t, f in pairs if (until is None or t <= until) and (after is None or t > after)]

    def commands_after(self, t: float) -> list[p.PositionCommand]:
        """The position commands heard after ``t`` [s] (monotonic)."""
        return [f for f in self.heard(after=t) if isinstance(f, p.PositionCommand)]

    def wait_for_stop(self, seconds: float = 0.6) -> bool:
        """Whether StopServo is heard within ``seconds`` (the end of a stop's ramp)."""
        end = time.monotonic() + seconds
        while not self.frames(p.StopServo) and time.monotonic() < end:
            time.sleep(0.005)
        return bool(self.frames(p.StopServo))

    def frames(self, frame_type: type[p.Frame]) -> list[p.Frame]:
        return [f for f in self.heard() if isinstance(f, frame_type)]

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


def _decode_or_none(message: can.Message) -> p.Frame | None:
    """Decodes a frame; a corrupted one (the corruption fault) gives None."""
    try:
        return p.decode(message)
    except ProtocolError:
        return None


@pytest.fixture
def channel() -> str:
    return f"test-{uuid.uuid4()}"


@pytest.fixture
def emulator(channel: str) -> Iterator[ArmEmulator]:
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(seed=0)) as emulator:
        yield emulator


@pytest.fixture
def spy(channel: str, emulator: ArmEmulator) -> Iterator[Spy]:
    spy = Spy(channel)
    yield spy
    spy.close()


def _connected(config: CanArmConfig) -> Iterator[CanMico]:
    arm = CanMico(config)
    arm.connect()
    yield arm
    arm.disconnect()


@pytest.fixture
def arm(channel: str, emulator: ArmEmulator, spy: Spy) -> Iterator[CanMico]:
    yield from _connected(CanArmConfig("virtual", channel, control_dt=DT))


@pytest.fixture
def patient_arm(channel: str, emulator: ArmEmulator, spy: Spy) -> Iterator[CanMico]:
    """The arm with a 0.5 s feedback deadline, for the checks of what a reading says: with
    the 50 ms default a stall of this process (the emulator's thread in it too) on a busy
    machine stops the arm as GatewayLost before the reading under test is heard."""
    yield from _connected(CanArmConfig("virtual", channel, control_dt=DT, feedback_timeout=0.5))


def _drive(arm: CanMico, q_goal: np.ndarray, seconds: float) -> list[np.ndarray]:
    """Sends ``q_goal`` every control step for ``seconds``; returns what was sent."""
    sent, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        sent.append(arm.send_targets(q_goal))
        time.sleep(DT)
    return sent


def _drive_until_error(arm: CanMico, seconds: float = 1.0) -> MicoError:
    q = arm.read_state().position
    end = time.monotonic() + seconds
    with pytest.raises(MicoError) as info:
        while time.monotonic() < end:
            arm.send_targets(q + 0.3)
            time.sleep(DT)
    return info.value


def _assert_safe(spy: Spy, until: float | None = None) -> int:
    """Every position command on the bus (heard before ``until`` [s], monotonic: a stop's
    ramp after it is judged by :func:`_assert_a_ramp`) is inside the ranges and one speed
    step from a position the arm reported just before it. Returns how many were checked."""
    recent = [collections.deque(maxlen=10) for _ in range(6)]
    checked = 0
    for frame in spy.heard(until=until):
        if isinstance(frame, p.JointStateReply):
            recent[frame.joint - 1].append(np.deg2rad(frame.position_deg))
        elif isinstance(frame, p.PositionCommand):
            i, q = frame.joint - 1, np.deg2rad(frame.position_deg)
            assert JOINT_LOWER[i] <= q <= JOINT_UPPER[i]
            step = VELOCITY_LIMIT[i] * DT + 1e-9
            assert any(abs(q - reported) <= step for reported in recent[i]), (frame, recent[i])
            checked += 1
    return checked


def _assert_a_ramp(commands: list[p.PositionCommand]) -> None:
    """The commands heard, one row per cycle of six, are a stop's ramp and nothing beyond."""
    rows = [np.deg2rad([c.position_deg for c in commands if c.joint == joint]) for joint in range(1, 7)]
    n = min(len(r) for r in rows)
    assert_only_a_ramp(np.array([r[:n] for r in rows]).T.reshape(n, 6), DT)


def test_connect_starts_the_servos_and_reads_the_first_state(
    arm: CanMico, emulator: ArmEmulator
) -> None:
    state = arm.read_state()
    assert emulator.servo_on
    np.testing.assert_allclose(state.position, emulator.arm.read_state().position, atol=0.01)
    assert time.monotonic() - state.timestamp < arm.feedback_timeout


@pytest.mark.slow
def test_the_arm_follows_the_targets_sent(arm: CanMico, emulator: ArmEmulator) -> None:
    start = arm.read_state().position
    goal = start + np.array([0.05, -0.05, 0.05, 0.1, -0.1, 0.1])
    # 0.1 rad at 200 deg/s^2 from rest to rest takes 0.34 s of commands; a loaded machine's
    # loop sends them more slowly than every 10 ms.
    _drive(arm, goal, 1.0)
    np.testing.assert_allclose(arm.read_state().position, goal, atol=0.01)


def test_what_send_targets_returns_is_what_went_on_the_wire(arm: CanMico, spy: Spy) -> None:
    sent = arm.send_targets(arm.read_state().position + 1.0)
    time.sleep(0.01)
    commands = spy.frames(p.PositionCommand)[-6:]
    np.testing.assert_array_equal(sent, np.deg2rad([c.position_deg for c in commands]))


@pytest.mark.slow
def test_nothing_unsafe_is_ever_sent(arm: CanMico, spy: Spy) -> None:
    rng = np.random.default_rng(0)
    end = time.monotonic() + 0.6
    while time.monotonic() < end:  # wild targets: far outside the ranges and the speed limits
        arm.send_targets(rng.uniform(-20.0, 20.0, size=6))
        time.sleep(DT)
    time.sleep(0.01)
    assert _assert_safe(spy) >= 6 * 30


@pytest.mark.parametrize(
    "bad", [np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0]), np.zeros(7), None]
)
def test_invalid_targets_raise_before_anything_is_sent(
    arm: CanMico, spy: Spy, bad: object
) -> None:
    before = len(spy.frames(p.PositionCommand))
    with pytest.raises(InvalidTargetError):
        arm.send_targets(bad)  # type: ignore[arg-type]
    time.sleep(0.01)
    assert len(spy.frames(p.PositionCommand)) == before


@pytest.mark.parametrize(
    "fault, error",
    [
        ({"drop_rate": 1.0}, FeedbackTimeout),
        ({"delay": 0.2}, FeedbackTimeout),
        ({"corrupt_rate": 1.0}, ProtocolError),
        ({"actuator_fault": 3}, ActuatorFault),
        ({"bus_gone": True}, GatewayLost),
    ],
    ids=["drop", "delay", "corrupt", "actuator", "bus-gone"],
)
def test_every_fault_raises_its_error_and_stops_the_arm(
    arm: CanMico, emulator: ArmEmulator, spy: Spy, fault: dict, error: type[MicoError]
) -> None:
    _drive(arm, arm.read_state().position, 0.05)
    emulator.inject(**fault)
    raised = _drive_until_error(arm)
    assert type(raised) is error, raised
    with pytest.raises(error):  # it stays raised
        arm.read_state()
    assert spy.wait_for_stop(), "no stop frame was sent"
    assert _within(1.0, lambda: not emulator.servo_on)
    stopped = arm._link.stopped_at
    assert _assert_safe(spy, until=stopped) > 0
    _assert_a_ramp(spy.commands_after(stopped + 0.002))


def _reading(field: str, joint: int, value: float):
    """A change of the emulated arm's readings: ``field`` of ``joint`` reads ``value``."""

    def change(state):
        values = getattr(state, field).copy()
        values[joint - 1] = value
        return dataclasses.replace(state, **{field: values})

    return change


@pytest.mark.parametrize(
    "change, error",
    [
        (_reading("velocity", 4, np.deg2rad(1000.0)), None),
        (_reading("velocity", 1, -np.inf), None),
        (_reading("torque", 2, 3691.27), None),
        (_reading("position", 6, np.deg2rad(9000.0)), ReadingSaturated),
        (_reading("position", 1, -np.inf), ReadingSaturated),
        (_reading("position", 2, np.deg2rad(400.0)), UntrustedReading),  # in the wire, out of the range
    ],
    ids=["velocity", "velocity-inf", "torque", "position", "position-inf", "position-out-of-range"],
)
def test_readings_beyond_every_range_are_counted_or_stop_the_arm_and_nothing_unsafe_is_sent(
    patient_arm: CanMico, emulator: ArmEmulator, spy: Spy, change, error: type[MicoError] | None
) -> None:
    arm = patient_arm
    _drive(arm, arm.read_state().position, 0.05)
    read = emulator.arm.read_state
    emulator.arm.read_state = lambda: change(read())  # type: ignore[method-assign]
    if error is None:
        _drive(arm, arm.read_state().position + 0.2, 0.3)
        assert arm.saturated_readings.sum() >= 20
    else:
        assert type(_drive_until_error(arm)) is error
        assert spy.wait_for_stop(), "no stop frame was sent"
        assert _within(1.0, lambda: not emulator.servo_on)
    assert emulator.is_running and emulator.error is None
    assert _assert_safe(spy) > 0


def test_a_pc_busy_elsewhere_for_a_moment_is_not_taken_for_a_silent_arm(arm: CanMico) -> None:
    recv, paused = arm._link._bus.recv, []

    def slow_recv(timeout=None):
        if not paused:  # the reader thread does not run for 80 ms; the frames wait on the bus
            paused.append(True)
            time.sleep(0.08)
        return recv(timeout=timeout)

    arm._link._bus.recv = slow_recv  # type: ignore[method-assign]
    _drive(arm, arm.read_state().position, 0.3)
    assert paused and arm.read_state().timestamp > time.monotonic() - arm.feedback_timeout
    assert arm.feedback_gaps().max() > 0.07, "the gap is seen and kept"


def test_a_reader_that_loses_the_interpreter_after_finding_the_bus_empty_judges_no_missing_frames(
    arm: CanMico,
) -> None:
    recv, paused = arm._link._bus.recv, []

    def recv_then_pause(timeout=None):
        message = recv(timeout=timeout)
        if message is None and timeout == 0.0 and not paused:  # found empty, then off the cores
            paused.append(True)
            time.sleep(0.08)
        return message

    arm._link._bus.recv = recv_then_pause  # type: ignore[method-assign]
    _drive(arm, arm.read_state().position, 0.3)
    assert paused


def test_feedback_gaps_are_the_state_period(arm: CanMico) -> None:
    _drive(arm, arm.read_state().position, 0.3)
    gaps = arm.feedback_gaps()
    assert gaps.size >= 6 * 20 and 0.007 < np.median(gaps) < 0.013


def test_a_lost_gateway_is_a_connection_error_with_a_hint_for_its_interface(
    arm: CanMico, emulator: ArmEmulator
) -> None:
    emulator.inject(bus_gone=True)
    raised = _drive_until_error(arm)
    assert isinstance(raised, ConnectionError) and isinstance(raised, TimeoutError)
    assert "interface='virtual'" in str(raised) and "bitrate=1000000" in str(raised)
    assert "reaches only this process" in str(raised)
    assert "wiring" not in str(raised), "a virtual bus has no wiring"


def test_a_client_of_a_stopped_emulator_in_its_process_names_what_stopped_it(
    arm: CanMico, emulator: ArmEmulator
) -> None:
    def broken_physics(n: int) -> None:
        raise RuntimeError("the physics diverged")

    emulator.physics.step = broken_physics  # type: ignore[method-assign]
    emulator.step_physics = True
    raised = _drive_until_error(arm)
    assert isinstance(raised, EmulatorStopped)
    assert str(raised).startswith("the arm emulator stopped: RuntimeError: the physics diverged")
    assert "wiring" not in str(raised) and not emulator.is_running
    assert isinstance(emulator.error, RuntimeError)


def test_a_failing_bus_becomes_a_connection_error(arm: CanMico, emulator: ArmEmulator) -> None:
    arm._link._bus.shutdown()  # the USB-CAN adapter is unplugged
    raised = _drive_until_error(arm)
    assert isinstance(raised, CanConnectionError) and isinstance(raised, ConnectionError)
    assert "closed bus" in str(raised)


def test_a_bus_that_cannot_open_is_a_connection_error_with_a_hint() -> None:
    arm = CanMico(CanArmConfig("socketcan", "can7", bitrate=500_000))
    with pytest.raises(ConnectionError, match=r"channel='can7' bitrate=500000: check .*can7 up.*wiring"):
        arm.connect()
    assert not arm.is_connected


def test_connect_without_a_gateway_times_out(channel: str) -> None:
    arm = CanMico(CanArmConfig("virtual", channel, connect_timeout=0.1))
    with pytest.raises(GatewayLost, match="nothing at all heard"):
        arm.connect()
    assert not arm.is_connected


def test_connect_refuses_a_faulted_arm_unless_asked_to_clear(
    channel: str, emulator: ArmEmulator
) -> None:
    emulator.inject(actuator_fault=2)
    time.sleep(0.03)
    with pytest.raises(ActuatorFault, match="joint_2"):
        CanMico(CanArmConfig("virtual", channel)).connect()
    with CanMico(CanArmConfig("virtual", channel, clear_faults=True)) as arm:
        arm.send_targets(arm.read_state().position)
    assert emulator.latched_faults == {}


def test_stop_from_a_signal_handler_ends_a_send_loop(
    arm: CanMico, emulator: ArmEmulator, spy: Spy
) -> None:
    handler_seconds = []

    def on_signal(signum: int, frame: object) -> None:
        t0 = time.monotonic()
        arm.stop()
        handler_seconds.append(time.monotonic() - t0)

    previous = signal.signal(signal.SIGUSR1, on_signal)
    try:
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGUSR1)).start()
        with pytest.raises(ArmStopped):
            _drive(arm, arm.read_state().position + 0.2, 2.0)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert handler_seconds, "stop() returned inside the handler (a stop that blocked hits the timeout)"
    stopped = time.monotonic()
    assert spy.wait_for_stop() and _within(1.0, lambda: not emulator.servo_on)
    _assert_a_ramp(spy.commands_after(stopped))
    sent = len(spy.frames(p.PositionCommand))
    time.sleep(0.03)
    assert len(spy.frames(p.PositionCommand)) == sent
    assert arm.read_state().position.shape == (6,)  # feedback still flows


class StopAfterJoint3:
    """The link's bus, recording what each thread sends; right after joint 3's position
    command of the ``cycle``-th cycle leaves, the sending thread calls ``arm.stop()``."""

    def __init__(self, bus: can.BusABC, arm: CanMico, cycle: int) -> None:
        self.bus, self.arm, self.cycle = bus, arm, cycle
        self.sent: list[tuple[p.Frame, bool]] = []  # (frame, sent by the main thread)

    def send(self, message: can.Message, timeout: float | None = None) -> None:
        self.bus.send(message, timeout)
        frame = p.decode(message)
        by_main = threading.current_thread() is threading.main_thread()
        self.sent.append((frame, by_main))
        if by_main and isinstance(frame, p.PositionCommand) and frame.joint == 3:
            self.cycle -= 1
            if self.cycle == 0:
                self.arm.stop()

    def commands(self, joint: int, by_main: bool) -> list[float]:
        """Joint ``joint``'s position commands [rad] sent by the main thread or the other."""
        return [
            np.deg2rad(f.position_deg) for f, main in self.sent
            if main == by_main and isinstance(f, p.PositionCommand) and f.joint == joint
        ]

    def __getattr__(self, name: str):
        return getattr(self.bus, name)


def test_a_stop_between_two_joints_frames_ramps_each_joint_from_its_last_target_on_the_bus(
    arm: CanMico, emulator: ArmEmulator, spy: Spy
) -> None:
    link = arm._link
    bus = link._bus = StopAfterJoint3(link._bus, arm, cycle=30)
    goal = arm.read_state().position + np.array([0.6, -0.3, 0.3, 0.4, -0.4, 0.4])
    with pytest.raises(ArmStopped):
        _drive(arm, goal, 2.0)
    assert spy.wait_for_stop()
    motion = [bus.commands(joint, by_main=True) for joint in range(1, 7)]
    assert [len(m) for m in motion] == [30, 30, 30, 29, 29, 29], "the cycle was cut after joint 3"
    ramp = [bus.commands(joint, by_main=False) for joint in range(1, 7)]
    # Each joint's last two targets before the stop, then its ramp: slowing from the speed
    # the arm was sent, within the acceleration limit, with no step back to an older target.
    assert_only_a_ramp(np.array([m[-2:] + r for m, r in zip(motion, ramp)]).T, DT)


def test_stop_works_in_any_state(channel: str, emulator: ArmEmulator) -> None:
    arm = CanMico(CanArmConfig("virtual", channel))
    arm.stop()  # never connected
    arm.connect()
    arm.stop()
    arm.stop()
    with pytest.raises(ArmStopped, match="disconnect"):
        arm.send_targets(arm.read_state().position)
    arm.disconnect()
    arm.stop()  # disconnected
    arm.disconnect()
    with pytest.raises(NotConnectedError):
        arm.read_state()
    arm.connect()  # reconnecting resumes
    arm.send_targets(arm.read_state().position)
    arm.disconnect()


def test_pausing_the_commands_lets_the_arm_hold_without_an_error(
    arm: CanMico, emulator: ArmEmulator
) -> None:
    q = arm.read_state().position
    arm.send_targets(q + 0.1)
    # The 100 ms watchdog, then the next 100 Hz heartbeat, report the hold; both waits allow
    # for a loaded machine's scheduling.
    assert _within(1.0, lambda: arm.arm_holding) and emulator.servo_on
    arm.send_targets(q)
    assert _within(0.5, lambda: not arm.arm_holding)


def _within(seconds: float, condition) -> bool:
    """Whether ``condition()`` comes true within ``seconds`` (polled every 5 ms)."""
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_the_pc_heartbeat_keeps_the_servos_on_while_idle(channel: str) -> None:
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(pc_timeout=0.25)) as emulator:
        with CanMico(CanArmConfig("virtual", channel)) as arm:
            time.sleep(0.4)
            arm.read_state()
            assert emulator.servo_on and not emulator.pc_lost


# The emulator's reading faults and a slow link: each stops the arm with its error, and what
# the arm receives after the fault is detected is the stopping ramp and nothing else.


def _received_after(emulator: ArmEmulator, t: float) -> np.ndarray:
    """The targets [rad] the emulator took after ``t`` [s], one row per cycle of six."""
    rows: dict[int, list[float]] = {joint: [] for joint in range(1, 7)}
    for arrival, joint, target_deg in list(emulator.received):
        if arrival > t:
            rows[joint].append(np.deg2rad(target_deg))
    n = min(len(r) for r in rows.values())
    return np.array([rows[joint][:n] for joint in range(1, 7)]).T.reshape(n, 6)


def assert_only_a_ramp(targets: np.ndarray, dt: float) -> None:
    """Per joint: never faster than the last step, slowing at most at the acceleration
    limit, never turning back, and no farther than a stop from full speed goes."""
    steps = np.diff(targets, axis=0)
    slack = 2e-5  # the wire's 0.001 deg grid
    assert np.all(np.abs(steps[1:]) <= np.abs(steps[:-1]) + slack), steps
    assert np.all(np.abs(np.diff(np.abs(steps), axis=0)) <= ACCELERATION_LIMIT * dt**2 + slack), steps
    assert np.all(steps * steps[:1] >= -slack**2), "a joint turned back"
    travel = VELOCITY_LIMIT**2 / (2 * ACCELERATION_LIMIT) + 2 * VELOCITY_LIMIT * dt
    assert np.all(np.ptp(targets, axis=0) <= travel) if len(targets) else True


def _drive_to_until_error(arm: CanMico, goal: np.ndarray, seconds: float = 3.0) -> MicoError:
    end = time.monotonic() + seconds
    with pytest.raises(MicoError) as info:
        while time.monotonic() < end:
            arm.send_targets(goal)
            time.sleep(DT)
    return info.value


@pytest.mark.parametrize(
    "fault, error, message",
    [
        ({"stuck_joint": 1}, TrackingError, "joint_1's reading has not changed for .* a frozen reading"),
        ({"jump_joint": 2, "jump_deg": 25.0}, UntrustedReading, "joint_2 read .* from its reading"),
        ({"jump_joint": 5, "jump_deg": -25.0}, UntrustedReading, "joint_5 read .* from its reading"),
        ({"nan_joint": 3}, ReadingSaturated, "joint_3's position reading saturated"),
    ],
    ids=["stuck", "jump", "jump-continuous", "nan"],
)
@pytest.mark.slow
def test_a_reading_fault_in_motion_stops_the_arm_with_only_a_ramp_after_it(
    arm: CanMico, emulator: ArmEmulator, fault: dict, error: type[MicoError], message: str
) -> None:
    goal = arm.read_state().position + np.array([0.6, -0.3, 0.3, 0.4, -0.4, 0.4])
    end = time.monotonic() + 0.4
    while time.monotonic() < end:  # under way, at speed
        arm.send_targets(goal)
        time.sleep(DT)
    emulator.inject(**fault)
    raised = _drive_to_until_error(arm, goal)
    assert type(raised) is error and len(str(raised).splitlines()) == 1
    assert re.search(message, str(raised)), raised
    link = arm._link
    assert link.stopped_at is not None
    assert _within(0.6, lambda: not emulator.servo_on), "the ramp ends in StopServo"
    # The cycle under way when the fault was found may still arrive; after it, the ramp.
    after = _received_after(emulator, link.stopped_at + 0.002)
    assert_only_a_ramp(after, DT)


def test_a_delay_from_the_first_frame_is_refused_at_connect_before_any_command(channel: str) -> None:
    config = EmulatorConfig(faults=FaultPlan(delay=0.2))
    with ArmEmulator({"interface": "virtual", "channel": channel}, config) as emulator:
        arm = CanMico(CanArmConfig("virtual", channel, control_dt=DT))
        with pytest.raises(LinkTooSlow, match=r"the ACKs of StartServo took 2\d\d ms"):
            arm.connect()
        assert not arm.is_connected and emulator.commands == 0
        assert _within(0.5, lambda: not emulator.servo_on)


def test_the_latency_is_the_quickest_of_a_window_of_round_trips() -> None:
    watch = LatencyWatch(bound=0.05)
    for seq in range(4):
        watch.sent(seq, seq * 0.01)
        assert watch.replied(seq, seq * 0.01 + 0.2) is None  # the window is not full yet
    watch.sent(4, 0.04)
    assert watch.replied(4, 0.04 + 0.2) == pytest.approx(0.2)
    watch = LatencyWatch(bound=0.05)
    for seq in range(10):
        watch.sent(seq, seq * 0.01)
        # one late reply among quick ones is not a slow link
        assert watch.replied(seq, seq * 0.01 + (0.3 if seq == 7 else 0.004)) is None
    assert watch.replied(3, 1.0) is None, "a second reply of a cycle is not counted"
    assert watch.latencies().size == 10


def test_each_joint_is_judged_against_its_own_last_reading() -> None:
    guard = JointReadingGuard()
    assert guard.check(0, 1.0, 0.0) == 1.0
    assert guard.check(1, np.deg2rad(100.0), 0.001) == pytest.approx(np.deg2rad(100.0))
    # joint 1 moved 0.03 rad in 50 ms: possible at 0.628 rad/s, though joint 2 was read between
    assert guard.check(0, 1.03, 0.05) == 1.03
    with pytest.raises(UntrustedReading, match="joint_1 read"):
        guard.check(0, 1.03 + np.deg2rad(10.0), 0.06)
    assert guard.check(1, np.deg2rad(100.0 + 360.0), 0.06) == pytest.approx(np.deg2rad(100.0))


def test_a_braking_target_stops_at_the_goal_under_the_acceleration_limit() -> None:
    q, v, goal = np.zeros(6), np.zeros(6), np.full(6, 0.3)
    path = []
    for _ in range(400):
        nxt = braking_target(goal, q, DT)
        v_new = np.clip((nxt - q) / DT, v - ACCELERATION_LIMIT * DT, v + ACCELERATION_LIMIT * DT)
        q, v = q + v_new * DT, v_new
        path.append(q)
    path = np.array(path)
    assert np.all(path <= goal + 1e-4), "no overshoot beyond a few of the wire's 0.001 deg counts"
    np.testing.assert_allclose(path[-1], goal, atol=1e-6)


def test_a_ramp_brings_full_speed_to_rest_within_the_limits() -> None:
    ramp = ramp_targets(np.full(6, 3.0), VELOCITY_LIMIT, DT)
    steps = np.diff(np.vstack([np.full(6, 3.0) - VELOCITY_LIMIT * DT, np.full(6, 3.0), ramp]), axis=0) / DT
    assert np.all(np.diff(steps, axis=0) <= 1e-9) and np.allclose(steps[-1], 0.0)
    assert np.all(-np.diff(steps, axis=0) <= ACCELERATION_LIMIT * DT + 1e-9)
