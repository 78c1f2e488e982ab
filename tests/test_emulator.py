"""ArmEmulator: the twin answers the MICO CAN protocol on python-can's virtual bus."""

from __future__ import annotations

import dataclasses
import time
import uuid
from typing import Callable, Iterator

import can
import numpy as np
import pytest

from cli import main as cli
from robots.mico import JOINT_UPPER
from robots.mico import protocol as p
from robots.mico.config import EmulatorConfig
from robots.mico.emulator import ArmEmulator, FaultPlan
from robots.mico.errors import ConfigError, ProtocolError, UnknownNameError

from tests.ports import free_udp_channel

pytestmark = [pytest.mark.timeout(15), pytest.mark.realtime]


class Pc:
    """The PC's end of the bus, frame by frame."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)

    def send(self, frame: p.Frame) -> None:
        self.bus.send(p.encode(frame))

    def collect(self, seconds: float) -> list[p.Frame]:
        frames, end = [], time.monotonic() + seconds
        while (remaining := end - time.monotonic()) > 0:
            message = self.bus.recv(timeout=remaining)
            if message is not None:
                frames.append(p.decode(message))
        return frames

    def wait_for(self, match: Callable[[p.Frame], bool], timeout: float = 0.5) -> p.Frame:
        end = time.monotonic() + timeout
        while (remaining := end - time.monotonic()) > 0:
            message = self.bus.recv(timeout=remaining)
            if message is not None and match(frame := p.decode(message)):
                return frame
        raise AssertionError("no matching frame")

    def start_servo(self) -> None:
        self.send(p.PcHeartbeat(0))
        self.send(p.StartServo(None, 1))
        self.wait_for(lambda f: isinstance(f, p.Ack) and f.command == p.StartServo.COMMAND)


@pytest.fixture
def channel() -> str:
    return f"test-{uuid.uuid4()}"


@pytest.fixture
def pc(channel: str) -> Iterator[Pc]:
    pc = Pc(channel)
    yield pc
    pc.bus.shutdown()


@pytest.fixture
def emulator(channel: str, pc: Pc) -> Iterator[ArmEmulator]:
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(seed=0)) as emulator:
        yield emulator


def test_it_streams_every_joints_state_and_a_heartbeat_at_100_hz(
    pc: Pc, emulator: ArmEmulator
) -> None:
    frames = pc.collect(0.3)
    states = [f for f in frames if isinstance(f, p.JointStateReply)]
    heartbeats = [f for f in frames if isinstance(f, p.ArmHeartbeat)]
    assert 20 <= len(heartbeats) <= 40
    assert sorted({f.joint for f in states}) == [1, 2, 3, 4, 5, 6]
    assert abs(len(states) - 6 * len(heartbeats)) <= 6
    assert not heartbeats[-1].servo_on


def test_get_position_is_answered_by_every_joint(pc: Pc, emulator: ArmEmulator) -> None:
    pc.send(p.GetPosition(None, 1))
    frames = pc.collect(0.015)
    assert {f.joint for f in frames if isinstance(f, p.JointStateReply)} == set(range(1, 7))


def test_position_commands_are_refused_while_the_servos_are_off(
    pc: Pc, emulator: ArmEmulator
) -> None:
    pc.send(p.PositionCommand(1, 0.0, 5))
    nack = pc.wait_for(lambda f: isinstance(f, p.Nack))
    assert nack == p.Nack(1, p.PositionCommand.COMMAND, 5, p.NackReason.SERVO_OFF)


def test_it_follows_commands_within_the_speed_limit_and_replies_with_the_seq(
    pc: Pc, emulator: ArmEmulator
) -> None:
    pc.start_servo()
    start = emulator.arm.read_state().position
    target_deg = round(float(np.rad2deg(start[0] + 0.5)), 3)
    t0 = time.monotonic()
    for seq in range(30):
        pc.send(p.PcHeartbeat(seq))
        pc.send(p.PositionCommand(1, target_deg, seq))
        reply = pc.wait_for(lambda f: isinstance(f, p.PositionCommandReply))
        assert (reply.seq, reply.position_deg, reply.clipped) == (seq, target_deg, False)
        time.sleep(0.01)
    moved = emulator.arm.read_state().position[0] - start[0]
    assert 0.02 < moved <= 0.628 * (time.monotonic() - t0) + 0.01


def test_targets_outside_the_range_are_clipped_and_flagged(pc: Pc, emulator: ArmEmulator) -> None:
    pc.start_servo()
    pc.send(p.PositionCommand(2, 400.0, 1))
    reply = pc.wait_for(lambda f: isinstance(f, p.PositionCommandReply))
    assert reply.clipped and reply.position_deg == pytest.approx(np.rad2deg(JOINT_UPPER[1]))


def test_watchdog_holds_the_arm_100_ms_after_the_last_command(
    pc: Pc, emulator: ArmEmulator
) -> None:
    pc.start_servo()
    far = float(np.rad2deg(emulator.arm.read_state().position[0] + 1.0))
    pc.send(p.PositionCommand(1, far, 1))
    time.sleep(0.05)
    assert not emulator.holding
    pc.wait_for(lambda f: isinstance(f, p.ArmHeartbeat) and f.holding, timeout=0.2)
    held = emulator.arm.read_state().position[0]
    time.sleep(0.1)
    assert abs(emulator.arm.read_state().position[0] - held) < 0.002  # it moved 0.6 rad/s before
    pc.send(p.PositionCommand(1, far, 2))
    pc.wait_for(lambda f: isinstance(f, p.ArmHeartbeat) and not f.holding)


def test_servos_stop_without_the_pc_heartbeat(channel: str, pc: Pc) -> None:
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(pc_timeout=0.1)):
        pc.start_servo()
        beat = pc.wait_for(lambda f: isinstance(f, p.ArmHeartbeat) and not f.servo_on, 0.3)
        assert beat.pc_lost


def test_an_actuator_fault_is_reported_latched_and_cleared(pc: Pc, emulator: ArmEmulator) -> None:
    pc.start_servo()
    emulator.inject(actuator_fault=3, fault_code=p.ErrorCode.OVERTEMPERATURE)
    error = pc.wait_for(lambda f: isinstance(f, p.ReportError))
    assert error == p.ReportError(3, p.ErrorCode.OVERTEMPERATURE)
    beat = pc.wait_for(lambda f: isinstance(f, p.ArmHeartbeat))
    assert beat.fault_mask == 0b100 and not beat.servo_on
    pc.send(p.StartServo(None, 2))
    assert pc.wait_for(lambda f: isinstance(f, p.Nack)).reason == p.NackReason.FAULTED
    pc.send(p.ClearFault(None, 3))
    pc.wait_for(lambda f: isinstance(f, p.ArmHeartbeat) and f.fault_mask == 0)
    pc.start_servo()


def test_dropped_frames_silence_the_joints_but_not_the_heartbeat(
    pc: Pc, emulator: ArmEmulator
) -> None:
    emulator.inject(drop_rate=1.0)
    pc.collect(0.02)
    frames = pc.collect(0.1)
    assert frames and all(isinstance(f, p.ArmHeartbeat) for f in frames)


def test_delayed_frames_arrive_late(pc: Pc, emulator: ArmEmulator) -> None:
    emulator.inject(delay=0.15)
    pc.collect(0.02)
    frames = pc.collect(0.1)
    assert not any(isinstance(f, p.JointStateReply) for f in frames)
    pc.wait_for(lambda f: isinstance(f, p.JointStateReply), timeout=0.2)


def test_corrupted_joint_frames_fail_their_crc(pc: Pc, emulator: ArmEmulator) -> None:
    emulator.inject(corrupt_rate=1.0)
    time.sleep(0.02)
    while pc.bus.recv(timeout=0) is not None:  # frames from before the fault
        pass
    kinds = []
    for _ in range(35):
        try:
            kinds.append(type(p.decode(pc.bus.recv(timeout=0.1))).__name__)
        except ProtocolError as exc:
            assert "fails its CRC-8" in str(exc)
            kinds.append("corrupt")
    assert set(kinds) == {"corrupt", "ArmHeartbeat"}
    assert kinds.count("corrupt") >= 6 * kinds.count("ArmHeartbeat") - 6


def test_when_the_bus_goes_away_nothing_more_is_sent(pc: Pc, emulator: ArmEmulator) -> None:
    emulator.inject(bus_gone=True)
    time.sleep(0.03)
    pc.collect(0.01)
    assert pc.collect(0.05) == []
    assert not emulator.is_running


def test_fault_plans_parse_from_the_command_line_form() -> None:
    plan = FaultPlan.parse(["drop=0.1", "delay=0.08", "corrupt=0.01", "actuator=3:0x2", "bus-gone"])
    assert plan == FaultPlan(0.1, 0.08, 0.01, 3, 2, True)
    with pytest.raises(UnknownNameError, match="Valid faults: .*drop"):
        FaultPlan.parse(["dorp=0.1"])
    with pytest.raises(ConfigError, match=r"drop_rate must be in \[0, 1\]"):
        FaultPlan.parse(["drop=2"])


def test_reading_faults_parse_from_the_command_line_form() -> None:
    plan = FaultPlan.parse(["stuck=4", "jump=2:-12.5", "nan=1"])
    assert (plan.stuck_joint, plan.jump_joint, plan.jump_deg, plan.nan_joint) == (4, 2, -12.5, 1)
    assert FaultPlan.parse(["jump=3"]).jump_deg == 30.0
    with pytest.raises(ConfigError, match="stuck_joint must be a joint 1-6 or None, got 7"):
        FaultPlan.parse(["stuck=7"])
    with pytest.raises(ConfigError, match="Fault 'nan=x'"):
        FaultPlan.parse(["nan=x"])
    with pytest.raises(ConfigError, match="jump_deg must be a finite nonzero angle"):
        FaultPlan.parse(["jump=2:inf"])


def _states_of(pc: Pc, joint: int, seconds: float) -> list[p.JointStateReply]:
    return [f for f in pc.collect(seconds) if isinstance(f, p.JointStateReply) and f.joint == joint]


def _drive_joint_1(pc: Pc, emulator: ArmEmulator, seconds: float) -> None:
    """Commands joint 1 half a radian away, with the PC heartbeat, for ``seconds`` [s]."""
    target = round(float(np.rad2deg(emulator.arm.read_state().position[0] + 0.5)), 3)
    end = time.monotonic() + seconds
    seq = 0
    while time.monotonic() < end:
        seq = (seq + 1) & 0xFF
        pc.send(p.PcHeartbeat(seq))
        pc.send(p.PositionCommand(1, target, seq))
        time.sleep(0.01)


def test_a_stuck_reading_freezes_while_the_joint_moves(pc: Pc, emulator: ArmEmulator) -> None:
    pc.start_servo()
    emulator.inject(stuck_joint=1)
    _drive_joint_1(pc, emulator, 0.3)
    pc.collect(0.05)  # the frames queued while driving, the first ones perhaps from before the fault
    frozen = {f.position_deg for f in _states_of(pc, 1, 0.05)}
    moved = np.rad2deg(emulator.arm.read_state().position[0])
    assert len(frozen) == 1 and abs(moved - frozen.pop()) > 1.0


def test_a_jump_offsets_the_reading_from_the_fault_on(pc: Pc, emulator: ArmEmulator) -> None:
    before = _states_of(pc, 2, 0.05)[-1].position_deg
    emulator.inject(jump_joint=2, jump_deg=-20.0)
    pc.collect(0.02)
    after = _states_of(pc, 2, 0.05)[-1].position_deg
    assert after == pytest.approx(before - 20.0, abs=0.01)


def test_a_nan_reading_goes_out_saturated_and_the_emulator_keeps_running(pc: Pc, emulator: ArmEmulator) -> None:
    emulator.inject(nan_joint=3)
    pc.collect(0.02)
    states = _states_of(pc, 3, 0.05)
    assert states and all(f.saturated and f.position_deg == 4194.303 for f in states)
    assert emulator.is_running and emulator.error is None


def _first_state_after_first_heartbeat(pc: Pc, timeout: float = 10.0) -> float:
    """Time from the gateway's first heartbeat to the first joint state heard [s]."""
    first_beat, end = None, time.monotonic() + timeout
    while time.monotonic() < end:
        message = pc.bus.recv(timeout=0.5)
        now = time.monotonic()
        frame = p.decode(message) if message is not None else None
        if isinstance(frame, p.ArmHeartbeat) and first_beat is None:
            first_beat = now
        elif isinstance(frame, p.JointStateReply) and first_beat is not None:
            return now - first_beat
    raise AssertionError("no heartbeat and state heard")


def test_a_delay_given_from_the_start_delays_even_the_first_frame(channel: str, pc: Pc) -> None:
    config = EmulatorConfig(faults=FaultPlan(delay=0.15))
    with ArmEmulator({"interface": "virtual", "channel": channel}, config):
        assert _first_state_after_first_heartbeat(pc) >= 0.13
    with ArmEmulator({"interface": "virtual", "channel": channel}):
        assert _first_state_after_first_heartbeat(pc) < 0.05


def test_twin_emulate_arm_delays_from_the_first_frame(channel: str, pc: Pc) -> None:
    import concurrent.futures

    argv = ("--can-interface", "virtual", "--can-channel", channel, "--duration", "0.6", "--fault", "delay=0.2")
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        late = pool.submit(_first_state_after_first_heartbeat, pc)
        assert _twin_emulate_arm(*argv) == 0
        assert late.result() >= 0.18


def _twin_emulate_arm(*argv: str) -> int:
    """Runs ``twin emulate-arm ARGV`` as the console script does."""
    return cli.main(["emulate-arm", *argv])


def test_twin_emulate_arm_runs_for_its_duration(channel: str, pc: Pc) -> None:
    start = time.monotonic()
    code = _twin_emulate_arm(
        "--can-interface", "virtual", "--can-channel", channel, "--duration", "0.2"
    )
    assert code == 0 and time.monotonic() - start >= 0.2  # an emulator that never ends hits the timeout
    assert any(isinstance(f, p.ArmHeartbeat) for f in pc.collect(0.01))


@pytest.mark.slow
def test_sigterm_ends_twin_emulate_arm_as_ctrl_c_does_with_its_counts_and_exit_code_0(channel: str) -> None:
    import signal
    import subprocess
    import sys

    emulator = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "emulate-arm", "--can-interface", "virtual", "--can-channel", channel,
         "--no-realtime"],
        stderr=subprocess.PIPE, text=True,
    )
    try:
        assert emulator.stderr.readline().startswith(f"emulating the MICO on virtual:{channel} at 100 Hz")
    finally:
        emulator.send_signal(signal.SIGTERM)
        err = emulator.communicate(timeout=10)[1]
    assert emulator.returncode == 0, err
    assert " cycles, 0 position commands, " in err.strip().splitlines()[-1]


def test_twin_emulate_arm_rejects_an_unknown_fault(channel: str) -> None:
    argv = ("--can-interface", "virtual", "--can-channel", channel, "--fault", "melt=1")
    assert _twin_emulate_arm(*argv) == 2


def test_fault_codes_are_checked_when_the_fault_is_configured() -> None:
    for code in (0, 0x10000, 0x20, -1):
        with pytest.raises(ConfigError, match=r"fault_code must be a nonzero combination .*0x0010 rs485_timeout"):
            FaultPlan(actuator_fault=3, fault_code=code)
    assert FaultPlan(actuator_fault=3, fault_code=0x11).fault_code == 0x11


def test_twin_emulate_arm_refuses_a_fault_code_outside_the_error_bits(channel: str, capsys) -> None:
    argv = ("--can-interface", "virtual", "--can-channel", channel, "--fault", "actuator=3:0x10000")
    assert _twin_emulate_arm(*argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fault_code must be a nonzero combination" in err[0]


def _with_readings(emulator: ArmEmulator, change: Callable) -> None:
    """Makes every reading of the emulated arm pass through ``change(state)``."""
    read = emulator.arm.read_state
    emulator.arm.read_state = lambda: change(read())  # type: ignore[method-assign]


@pytest.mark.parametrize(
    "field, value_si, edge",
    [
        ("position", np.deg2rad(5000.0), 4194.303),
        ("position", -np.inf, -4194.304),
        ("velocity", np.deg2rad(400.0), 327.67),
        ("velocity", -np.inf, -327.68),
        ("torque", 3691.27, 327.67),
        ("torque", -1e9, -327.68),
    ],
)
def test_readings_beyond_the_wire_saturate_and_the_emulator_keeps_running(
    pc: Pc, emulator: ArmEmulator, field: str, value_si: float, edge: float
) -> None:
    def change(state):
        values = getattr(state, field).copy()
        values[4] = value_si
        return dataclasses.replace(state, **{field: values})

    _with_readings(emulator, change)
    frames = [f for f in pc.collect(0.05) if isinstance(f, p.JointStateReply)]
    flagged = [f for f in frames if f.saturated]
    assert flagged and all(f.joint == 5 for f in flagged)
    assert all(getattr(f, {"position": "position_deg", "velocity": "velocity_deg_s", "torque": "torque_nm"}[field]) == edge for f in flagged)
    assert emulator.is_running and emulator.error is None
    assert emulator.saturated_frames >= len(flagged)


def test_a_nan_reading_stops_the_emulator_with_its_error_kept(pc: Pc, emulator: ArmEmulator) -> None:
    pc.start_servo()
    _with_readings(emulator, lambda s: dataclasses.replace(s, torque=np.full(6, np.nan)))
    time.sleep(0.05)
    assert not emulator.is_running and not emulator.servo_on
    assert isinstance(emulator.error, ProtocolError) and "torque_nm is NaN" in str(emulator.error)


def test_twin_emulate_arm_exits_non_zero_with_one_line_naming_what_stopped_it(
    channel: str, capsys, monkeypatch
) -> None:
    def broken(self, joint, state=None):
        raise RuntimeError("the simulation diverged")

    monkeypatch.setattr(ArmEmulator, "_state_frame", broken)
    start = time.monotonic()
    # 60 s: one that ran for its duration instead of stopping at the error hits the timeout (15 s).
    code = _twin_emulate_arm("--can-interface", "virtual", "--can-channel", channel, "--duration", "60")
    assert code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == "twin emulate-arm: error: the arm emulator stopped: RuntimeError: the simulation diverged"


def _wait_until(condition: Callable[[], bool], timeout: float = 2.0) -> bool:
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


def test_an_emulator_alone_on_its_channel_hears_no_other_arm(pc: Pc, emulator: ArmEmulator) -> None:
    pc.start_servo()
    assert _wait_until(lambda: emulator.frames_sent > 100)
    assert emulator.foreign_frames == 0


def test_an_emulator_started_next_to_another_hears_the_other_arm(channel: str, emulator: ArmEmulator) -> None:
    assert _wait_until(lambda: emulator.cycles > 20)
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(seed=1)) as second:
        assert _wait_until(lambda: second.foreign_frames > 70)


def test_twin_emulate_arm_warns_of_another_arm_on_its_channel(channel: str, emulator: ArmEmulator, capsys) -> None:
    assert _wait_until(lambda: emulator.cycles > 20)
    code = _twin_emulate_arm("--can-interface", "virtual", "--can-channel", channel, "--duration", "0.5")
    err = capsys.readouterr().err
    assert code == 0
    assert f"warning: another arm answers on virtual:{channel} (" in err
    assert "Give each emulator a channel of its own." in err and "frames of another arm" in err


def test_on_udp_multicast_its_own_looped_back_frames_are_not_another_arm() -> None:
    from robots.mico.bus import bus_config

    channel = free_udp_channel()
    with ArmEmulator(bus_config("udp_multicast", channel), EmulatorConfig(seed=0)) as first:
        assert _wait_until(lambda: first.frames_sent > 200)
        assert first.foreign_frames == 0
        with ArmEmulator(bus_config("udp_multicast", channel), EmulatorConfig(seed=1)) as second:
            assert _wait_until(lambda: second.foreign_frames > 70 and first.foreign_frames > 70)
