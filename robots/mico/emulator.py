"""``ArmEmulator``: the twin answering the CAN protocol of ``PROTOCOL.md`` as the arm would.

The emulator plays the MICO's CAN gateway and its six actuators. In its own thread, at
100 Hz (the MICO base's loop), it applies the latest position commands through
:class:`~robots.mico.sim.SimMico` (joint ranges and speed limits), steps the physics in
real time (or has a larger world, board, ball and person, step: ``world_step``; the thread
is then the physics' one owner), and sends six :class:`~robots.mico.protocol.JointStateReply`
frames, their readings saturated to the wire's ranges, and one
:class:`~robots.mico.protocol.ArmHeartbeat`. Without a position command for 100 ms it
holds where it is (watchdog); without a PC heartbeat for 0.5 s it stops the servos. Any
exception stops the loop with the servos off; it is kept in :attr:`ArmEmulator.error`.

Faults are injected with :class:`FaultPlan` between the gateway and the actuators: frames
from the joints are dropped, delayed or corrupted, a joint reports an error, a joint's
reading freezes, jumps or is NaN; the gateway's own heartbeat is untouched. ``bus_gone`` takes the gateway off the bus (its ``can.Bus`` is
shut down; nothing is sent or answered any more) and the servos stop.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import heapq
import itertools
import threading
from typing import Any, Callable, Mapping

import can
import numpy as np
from dm_control import mujoco as dm_mujoco

from robots.mico import local_emulators
from robots.mico import protocol as p
from robots.mico.bus import make_this_thread_realtime, open_bus
from robots.mico.config import EmulatorConfig, FaultPlan
from robots.mico.errors import ProtocolError
from robots.mico.limits import JOINT_LOWER, JOINT_UPPER
from robots.mico.arm import JointState
from robots.mico.sim import SimMico
from robots.pacing import Clock, Pacer

# Own frames remembered to tell their loopback from another arm's: a second of frames.
_OWN_FRAMES_KEPT = 1000
# Position commands remembered (ten minutes of six joints at 100 Hz).
RECEIVED_KEPT = 360_000


def load_arm_physics() -> dm_mujoco.Physics:
    """Returns the physics of ``mico.xml`` alone, at its ``home`` keyframe."""
    from robots.mico import MICO_XML

    physics = dm_mujoco.Physics.from_xml_path(str(MICO_XML))
    physics.reset(keyframe_id=0)
    return physics


class ArmEmulator:
    """Answers the MICO CAN protocol from a simulated arm, in a background thread.

    Args:
        bus: An open ``can.Bus`` (the caller closes it unless ``bus_gone`` does), or the
            keyword arguments of ``can.Bus`` (the emulator opens and closes it).
        config: How it runs (rate, watchdogs, faults, priority); see
            :class:`~robots.mico.config.EmulatorConfig`.
        physics: Physics holding the arm; None loads ``mico.xml`` at its home pose.
        prefix: Prefix of the arm's names in ``physics`` (``"mico/"`` in the board scene).
        world_step: Steps ``physics`` one cycle (:attr:`substeps` physics steps) in place
            of ``physics.step``: a larger world (board, ball, person) that this thread
            owns. No other thread may touch ``physics`` then (MuJoCo releases the GIL
            while it steps: a read from another thread can see half a step).
        clock: The loop's clock; the wall clock by default.

    Attributes:
        error: The exception that stopped the loop, or None. Any exception stops it (the
            servos go off); it is kept here, never lost.
        saturated_frames: State frames sent with a reading clamped to the wire's range.
        longest_cycle_gap: Longest time between two cycles' state frames [s] (10 ms due).
        received: The position commands taken while the servos were on, oldest first:
            (arrival [s] on the emulator's clock, joint 1-6, target [deg]); what the arm was
            asked to do, for a test to judge.
    """

    def __init__(
        self,
        bus: can.BusABC | Mapping[str, Any],
        config: EmulatorConfig | None = None,
        *,
        physics: dm_mujoco.Physics | None = None,
        prefix: str = "",
        world_step: Callable[[], None] | None = None,
        clock: Clock | None = None,
    ) -> None:
        config = config if config is not None else EmulatorConfig()
        self.config = config
        self.period = 1.0 / config.rate_hz
        self.pacer = Pacer(self.period, clock)
        self.clock = self.pacer.clock
        self.watchdog = config.watchdog
        self.pc_timeout = config.pc_timeout
        self.step_physics = config.step_physics
        self.world_step = world_step
        self.realtime = config.realtime
        self.is_realtime = False
        self.physics = physics if physics is not None else load_arm_physics()
        self.arm = SimMico(self.physics, prefix, control_dt=self.period)
        self.arm.connect()
        self.arm.stop()  # servo off until StartServo
        self.substeps = max(1, round(self.period / self.physics.timestep()))
        self.faults = config.faults
        self._random = np.random.default_rng(config.seed)
        self._thread: threading.Thread | None = None
        self._running = False
        self._delayed: list[tuple[float, int, can.Message]] = []
        self._stuck: dict[int, tuple[float, float]] = {}  # frozen readings [deg, deg/s]
        self._order = itertools.count()
        # Arm state; written by the emulator's thread only.
        self.servo_on = False
        self.holding = False
        self.pc_lost = False
        self.latched_faults: dict[int, int] = {}
        self.q_target = self.arm.read_state().position
        self.cycles = 0
        self.commands = 0
        self.rejected_frames = 0
        self.saturated_frames = 0
        self.longest_cycle_gap = 0.0
        self.received: collections.deque[tuple[float, int, float]] = collections.deque(maxlen=RECEIVED_KEPT)
        # Arm frames heard that this emulator did not send (UDP multicast loops its own
        # back; the virtual bus does not): another arm answers on the channel.
        self.frames_sent = 0
        self.foreign_frames = 0
        # The last frames sent, oldest first; of each, how many are not yet heard back
        # and how many are (the loopback comes in the order of sending).
        self._own_sent: collections.deque[tuple[int, bytes]] = collections.deque()
        self._own_pending: collections.Counter[tuple[int, bytes]] = collections.Counter()
        self._own_heard: collections.Counter[tuple[int, bytes]] = collections.Counter()
        self._last_cycle = 0.0
        self.error: BaseException | None = None
        self._last_command = 0.0
        self._last_pc_heartbeat = 0.0
        self._owns_bus = not isinstance(bus, can.BusABC)
        self._bus = open_bus(dict(bus)) if self._owns_bus else bus
        if self._owns_bus:
            local_emulators.register(bus, self)

    # Control from other threads.

    def start(self) -> "ArmEmulator":
        """Starts answering in a background thread; returns self."""
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._run, name="ArmEmulator", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stops the thread and closes the bus if the emulator opened it; idempotent."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._owns_bus:
            self._bus.shutdown()

    def __enter__(self) -> "ArmEmulator":
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def inject(self, faults: FaultPlan | None = None, **changes: Any) -> FaultPlan:
        """Replaces the fault plan, or changes some of its fields; returns the new plan.

        Example: ``emulator.inject(drop_rate=1.0)``, ``emulator.inject(FaultPlan())``.
        """
        self.faults = dataclasses.replace(faults or self.faults, **changes)
        return self.faults

    @property
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # The emulator's thread.

    def _run(self) -> None:
        if self.realtime:
            self.is_realtime = make_this_thread_realtime()
        clock, pacer = self.clock, self.pacer
        pacer.reset()
        try:
            self._last_cycle = clock.now()
            self._cycle(self._last_cycle)
            while self._running and not self.faults.bus_gone:
                now = clock.now()
                if now >= pacer.next_due:
                    self.longest_cycle_gap = max(self.longest_cycle_gap, now - self._last_cycle)
                    self._last_cycle = now
                    self._cycle(now)
                    pacer.tick()
                self._release_delayed(now)
                wake = min(pacer.next_due, self._delayed[0][0]) if self._delayed else pacer.next_due
                message = self._bus.recv(timeout=max(0.0, wake - clock.now()))
                if message is not None:
                    self._handle(message, clock.now())
        except Exception as exc:  # any: kept, reported by the owner, never a silent death
            self.error = exc
        finally:
            self._running = False
            if self.faults.bus_gone:  # off the bus, the gateway stops its servos
                self._bus.shutdown()
            with contextlib.suppress(Exception):  # the physics may be what failed
                self._servo_off()

    def _cycle(self, now: float) -> None:
        """One 10 ms loop of the base: safety checks, control, physics, state frames."""
        if self.servo_on and now - self._last_pc_heartbeat > self.pc_timeout:
            self.pc_lost = True
            self._servo_off()
        fault = self.faults.actuator_fault
        if fault is not None and fault not in self.latched_faults:
            self.latched_faults[fault] = self.faults.fault_code
            self._servo_off()
            self._send_from_joint(p.ReportError(fault, self.faults.fault_code))
        if self.servo_on and not self.holding and now - self._last_command > self.watchdog:
            self.holding = True
            self.arm.stop()
        if self.servo_on and not self.holding:
            self.arm.send_targets(self.q_target)
        if self.world_step is not None:
            self.world_step()
        elif self.step_physics:
            self.physics.step(self.substeps)
        state = self.arm.read_state()
        for joint in range(1, 7):
            self._send_from_joint(self._state_frame(joint, state))
        mask = sum(1 << (joint - 1) for joint in self.latched_faults)
        heartbeat = p.ArmHeartbeat(
            self.cycles & 0xFFFF, self.servo_on, self.holding, self.pc_lost, mask
        )
        self._send(p.encode(heartbeat))
        self.cycles += 1

    def _state_frame(self, joint: int, state: JointState | None = None) -> p.JointStateReply:
        """Joint ``joint``'s state frame, its readings saturated to the wire's ranges."""
        state = state if state is not None else self.arm.read_state()
        i = joint - 1
        position_deg, velocity_deg_s = self._reading(
            joint, float(np.rad2deg(state.position[i])), float(np.rad2deg(state.velocity[i]))
        )
        frame = p.JointStateReply(joint, position_deg, velocity_deg_s, float(state.torque[i])).clamped()
        self.saturated_frames += frame.saturated
        return frame

    def _reading(self, joint: int, position_deg: float, velocity_deg_s: float) -> tuple[float, float]:
        """Joint ``joint``'s position [deg] and velocity [deg/s] as its faulty sensor gives them.

        A frozen reading keeps the values of the first cycle the fault is on. The wire has
        no NaN: a NaN position is sent as the range's end, saturated, as a gateway that
        cannot encode its actuator's reading would.
        """
        faults = self.faults
        if faults.stuck_joint != joint:
            self._stuck.pop(joint, None)
        elif joint in self._stuck:
            return self._stuck[joint]
        else:
            self._stuck[joint] = (position_deg, velocity_deg_s)
        if faults.jump_joint == joint:
            position_deg += faults.jump_deg
        if faults.nan_joint == joint:
            position_deg = np.inf
        return position_deg, velocity_deg_s

    def _servo_off(self) -> None:
        self.servo_on = False
        self.holding = False
        self.arm.stop()

    def _handle(self, message: can.Message, now: float) -> None:
        """Answers one frame from the PC; frames not for the arm are ignored."""
        if message.arbitration_id >> 8 & 0xFF != p.PC:
            self._hear_arm_frame(message)  # its own (UDP multicast loops them back), or another arm's
            return
        try:
            frame = p.decode(message)
        except ProtocolError:
            self.rejected_frames += 1
            return
        if not frame.TO_ARM:
            return
        joints = [frame.joint] if getattr(frame, "joint", None) else list(range(1, 7))
        if isinstance(frame, p.PcHeartbeat):
            self._last_pc_heartbeat = now
            self.pc_lost = False
        elif isinstance(frame, p.GetPosition):
            for joint in joints:
                self._send_from_joint(self._state_frame(joint))
        elif isinstance(frame, p.PositionCommand):
            self._position_command(frame, now)
        elif isinstance(frame, p.StartServo) and self.latched_faults:
            for joint in joints:
                self._send_from_joint(
                    p.Nack(joint, frame.COMMAND, frame.seq, p.NackReason.FAULTED)
                )
        else:  # StartServo, StopServo, ClearFault: done by the arm, acknowledged by each joint
            if isinstance(frame, p.StartServo):
                self._servo_on(now)
            elif isinstance(frame, p.StopServo):
                self._servo_off()
            else:
                self.latched_faults.clear()
                self.faults = dataclasses.replace(self.faults, actuator_fault=None)
            for joint in joints:
                self._send_from_joint(p.Ack(joint, frame.COMMAND, frame.seq))

    def _servo_on(self, now: float) -> None:
        """Starts following commands from where the arm is, with fresh timers."""
        if not self.servo_on:
            self.servo_on, self.holding, self.pc_lost = True, False, False
            self.q_target = self.arm.read_state().position
            self.arm.connect()
            self._last_command = self._last_pc_heartbeat = now

    def _position_command(self, frame: p.PositionCommand, now: float) -> None:
        if not self.servo_on:
            reason = p.NackReason.FAULTED if self.latched_faults else p.NackReason.SERVO_OFF
            self._send_from_joint(p.Nack(frame.joint, frame.COMMAND, frame.seq, reason))
            return
        i = frame.joint - 1
        target = float(np.clip(np.deg2rad(frame.position_deg), JOINT_LOWER[i], JOINT_UPPER[i]))
        clipped = target != np.deg2rad(frame.position_deg)
        self.q_target[i] = target
        self.commands += 1
        self.received.append((now, frame.joint, frame.position_deg))
        self._last_command = now
        if self.holding:
            self.holding = False
            self.arm.connect()
        accepted = float(np.rad2deg(target)) if clipped else frame.position_deg
        self._send_from_joint(p.PositionCommandReply(frame.joint, accepted, frame.seq, clipped))

    # Sending, through the fault plan.

    def _send_from_joint(self, frame: p.Frame) -> None:
        """Sends a frame of a joint, dropped, corrupted or delayed as the plan says."""
        faults = self.faults
        if faults.drop_rate and self._random.random() < faults.drop_rate:
            return
        message = p.encode(frame)
        if faults.corrupt_rate and self._random.random() < faults.corrupt_rate:
            bit = int(self._random.integers(64))
            message.data[bit // 8] ^= 1 << (bit % 8)
        if faults.delay > 0:
            heapq.heappush(
                self._delayed, (self.clock.now() + faults.delay, next(self._order), message)
            )
        else:
            self._send(message)

    def _release_delayed(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            self._send(heapq.heappop(self._delayed)[2])

    def _send(self, message: can.Message) -> None:
        if not self.faults.bus_gone:
            self._remember_own(message)  # first: its loopback can arrive before send returns
            self._bus.send(message)

    def _remember_own(self, message: can.Message) -> None:
        key = (message.arbitration_id, bytes(message.data))
        self.frames_sent += 1
        self._own_sent.append(key)
        self._own_pending[key] += 1
        if len(self._own_sent) > _OWN_FRAMES_KEPT:
            old = self._own_sent.popleft()  # heard back already, or never to be
            counts = self._own_heard if self._own_heard[old] > 0 else self._own_pending
            counts[old] -= 1
            if not counts[old]:
                del counts[old]

    def _hear_arm_frame(self, message: can.Message) -> None:
        """Counts ``message`` in :attr:`foreign_frames` unless it is one this emulator sent.

        A lower bound: another arm's frame equal to one of ours counts as ours. Frames at
        rest are equal, the heartbeats carry each arm's cycle count: an emulator started
        after another hears that one's heartbeats (counts it has not reached) as foreign.
        """
        key = (message.arbitration_id, bytes(message.data))
        if self._own_pending[key] > 0:
            self._own_pending[key] -= 1
            self._own_heard[key] += 1
        else:
            self.foreign_frames += 1
