"""``CanLink``: the MICO's CAN link, through python-can: the I/O loop and the safety rules.

It speaks ``PROTOCOL.md`` to the MICO's CAN gateway (or to
:class:`~robots.mico.emulator.ArmEmulator`) on any python-can interface: socketcan, pcan,
kvaser, slcan, udp_multicast (across processes), virtual (one process). A background
thread does the I/O and nothing else: it reads the arm's frames, keeps the latest state of
each joint, sends the PC heartbeat and watches the feedback: without a complete state for
``feedback_timeout`` the arm is stopped and the next call raises. It takes in every frame
waiting on the bus before it judges the feedback, so a PC busy elsewhere for a moment is
not mistaken for a silent arm; the gaps it sees are kept (:meth:`CanLink.feedback_gaps`).

The link runs in the process that holds its bus. :class:`~robots.mico.can_arm.CanMico`
puts it in a small process of its own (:mod:`robots.mico.io_process`), so nothing the
run's interpreter does delays a frame; on python-can's virtual bus, which reaches only one
process, it stays in the caller's.

Safety rules, all before a frame leaves:

* targets that are NaN, infinite or of the wrong shape raise :class:`InvalidTargetError`;
* every target is clipped with :func:`~robots.mico.limits.clip_targets` against the last
  measured position, and rounded to the wire's 0.001 deg grid towards the allowed interval,
  so what is sent is inside the joint ranges and one ``control_dt`` step of the speed limits;
* every target is acceleration-limited first
  (:class:`~robots.mico.safety.AccelerationLimiter`, per joint, from a motion at rest after
  the arm's hold);
* every position reading is checked where it is read, in the reader thread, frame by frame
  (:class:`~robots.mico.can_checks.JointReadingGuard`: finite, in range, no jump beyond the
  speed limit for the time since the joint's last reading), and the commanded motion is
  compared with the measured one at each command
  (:class:`~robots.mico.safety.TrackingMonitor`: a frozen reading under a commanded motion);
* the round trip of each command cycle to its reply is the link's latency
  (:class:`~robots.mico.can_checks.LatencyWatch`): steadily beyond the feedback timeout,
  the frames are old however regular they come, and the arm is stopped;
* a measured position that saturated the wire's range (the joint's angle is unknown), or
  one so far out of a joint's range that no target is both in the range and one step
  away, stops the arm and raises; saturated velocity or torque readings are counted
  (:attr:`CanLink.saturated_readings`);
* any error (feedback timeout, NACK, actuator fault, corrupt frame, bus failure, an
  untrusted reading, a tracking error, a slow link) stops the arm and is raised by the next
  call; it is raised again until ``disconnect()``. A stop is a ramp: the reader thread sends
  the bounded-deceleration targets of :func:`~robots.mico.can_checks.ramp_targets` from the
  last commanded motion, one per control period, then StopServo.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import can
import numpy as np

from robots.mico import local_emulators
from robots.mico import protocol as p
from robots.mico.arm import Arm, JointState
from robots.mico.bus import make_this_thread_realtime, open_bus
from robots.mico.can_checks import (
    FrozenReadingWatch,
    JointReadingGuard,
    LatencyWatch,
    braking_target,
    ramp_targets,
)
from robots.mico.config import CanArmConfig
from robots.mico.errors import (
    ActuatorFault,
    ArmStopped,
    CanConnectionError,
    CommandRejected,
    EmulatorStopped,
    FeedbackTimeout,
    GatewayLost,
    LinkTooSlow,
    MicoError,
    NoSafeTarget,
    NotConnectedError,
    ProtocolError,
    ReadingSaturated,
    TrackingError,
    UntrustedReading,
    check_targets,
)
from robots.mico.limits import (
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    VELOCITY_LIMIT,
    clip_targets,
)
from robots.mico.safety import AccelerationLimiter, TrackingMonitor

# How long stop() waits for the reader thread to put the stop frame on the bus [s].
STOP_WAIT = 0.02
# Reader thread's longest sleep in bus.recv [s]: the latency of stop() and of the watch.
READER_POLL = 0.005
# Longest wait of a call for the reader thread to take in the bus [s].
READER_WAIT = 1.0
# Feedback gaps kept for the statistics (the last 10 minutes of one joint at 100 Hz).
GAPS_KEPT = 60_000
# Time without a command after which the arm's watchdog holds it (PROTOCOL.md) [s]: the
# next command starts a motion from rest, for the acceleration limit and the tracking.
ARM_WATCHDOG = 0.1
# Longest wait of disconnect() for a stop's ramp to go out [s]: the longest ramp, from the
# 48 deg/s limit at 200 deg/s^2, is 0.24 s.
RAMP_WAIT = 0.5


def _names(joints: np.ndarray) -> str:
    return ", ".join(JOINT_NAMES[i] for i in np.flatnonzero(joints))


class CanLink(Arm):
    """The real MICO, through a CAN gateway, its I/O in a thread of this process.

    Args:
        config: Which bus, the timeouts, the control period and the I/O's priority; see
            :class:`~robots.mico.config.CanArmConfig`.

    Attributes:
        arm_holding: The arm's command watchdog holds it (no command for 100 ms).
        replies: Number of position command replies (0x11) received.
        saturated_readings: State frames with the saturation flag, per joint.
        is_realtime: The I/O thread got real-time priority.
    """

    backend = "can"

    def __init__(self, config: CanArmConfig) -> None:
        self.config = config
        self.interface = config.interface
        self.channel = config.channel
        self.bitrate = config.bitrate
        self.feedback_timeout = config.feedback_timeout
        self.control_dt = config.control_dt
        self.connect_timeout = config.connect_timeout
        self.heartbeat_period = config.heartbeat_period
        self.clear_faults = config.clear_faults
        self.realtime = config.realtime
        self.is_realtime = False
        self.bus_config = config.bus
        self._bus: can.BusABC | None = None
        self._reader: threading.Thread | None = None
        self._running = False
        self._lock = threading.Lock()  # guards the joint state; never taken by stop()
        # Held while a cycle's frames leave; the reader thread takes it to begin a stop's ramp,
        # so the ramp starts after the frames on the bus and from them. Never taken by stop().
        self._send_lock = threading.Lock()
        self._reset()

    def _reset(self) -> None:
        """Forgets everything of a previous connection."""
        self._position_deg = np.zeros(6)
        self._velocity_deg_s = np.zeros(6)
        self._torque_nm = np.zeros(6)
        self._rx_time = np.full(6, -np.inf)  # monotonic arrival of each joint's state [s]
        self._last_heard = -np.inf  # arrival of any valid frame from the arm [s]
        self._heartbeats = 0
        self._last_heartbeat = -np.inf  # arrival of the gateway's last heartbeat [s]
        self._fault_mask = 0
        self._acks: dict[tuple[int, int], set[int | None]] = {}
        self._streaming = False
        self._error: MicoError | None = None
        self._stop_requests = 0
        self._stops_sent = 0
        self.stopped_at: float | None = None  # when the first stop or error came [s]
        self._seq = 0
        self.arm_holding = False
        self.replies = 0
        self.saturated_readings = np.zeros(6, dtype=int)
        self._gaps = np.zeros(GAPS_KEPT)
        self._gap_count = 0
        self._reader_beat = -np.inf  # when the reader last took in the bus and watched [s]
        self._guard = JointReadingGuard()
        self._tracking = TrackingMonitor()
        self._limiter = AccelerationLimiter()
        self._latency = LatencyWatch(self.feedback_timeout)
        # Per joint, its last target on the bus [rad] and the motion it asked for [rad/s],
        # written as each frame leaves: a stop may cut a cycle after some joints' frames.
        self._sent_motion: list[tuple[float, float]] | None = None
        self._last_limited = np.zeros(6)  # the last point of the commanded path [rad]
        self._travel_origin = np.zeros(6)  # where the arm was at the hold [rad]
        self._tracked_target = np.zeros(6)  # the last target sent, or that position [rad]
        self._frozen = FrozenReadingWatch()
        self._changed_at = np.full(6, -np.inf)  # when each joint's reading last changed [s]
        self._last_send = -np.inf  # when the last targets began to leave [s]
        self._ramp: list[np.ndarray] = []  # a stop's targets still to send [rad]
        self._next_ramp = -np.inf  # when the next of them is due [s]

    # Connection.

    @property
    def is_connected(self) -> bool:
        return self._bus is not None

    def _connection_error(self, what: str) -> CanConnectionError:
        return CanConnectionError(what, self.interface, self.channel, self.bitrate)

    def _link_lost(self, what: str) -> MicoError:
        """GatewayLost, or, when this process's emulator on the bus stopped, what stopped it."""
        error = local_emulators.stopped_error(self.bus_config)
        if error is not None:
            return EmulatorStopped(
                f"the arm emulator stopped: {type(error).__name__}: {error} ({what})"
            )
        return GatewayLost(what, self.interface, self.channel, self.bitrate)

    def feedback_gaps(self) -> np.ndarray:
        """Time between two state frames of a joint, as the reader took them in [s]
        (the last ``GAPS_KEPT``, all joints)."""
        return self._gaps[: min(self._gap_count, GAPS_KEPT)].copy()

    def latencies(self) -> np.ndarray:
        """Round trips of command cycles to their first reply [s] (the link's latency)."""
        return self._latency.latencies()

    def connect(self) -> None:
        """Opens the bus, starts the servos and waits for the first complete state.

        Idempotent. After ``stop()`` or an error, ``disconnect()`` first.

        Raises:
            CanConnectionError: The bus cannot be opened.
            GatewayLost: Nothing heard from the gateway within ``connect_timeout``.
            FeedbackTimeout: Not every joint answered within ``connect_timeout``.
            ActuatorFault: A joint has a latched fault (see ``clear_faults``).
        """
        if self._bus is not None:
            return
        self._bus = open_bus(self.bus_config)
        self._reset()
        self._running = True
        self._reader = threading.Thread(target=self._read, name="CanLink-reader", daemon=True)
        self._reader.start()
        try:
            start = time.monotonic()
            self._send(p.PcHeartbeat(0), "sending the PC heartbeat")
            self._wait(lambda: self._heartbeats > 0, "the gateway's heartbeat", start)
            if self._fault_mask and not self.clear_faults:
                raise self._fault_error(self._fault_mask)
            if self._fault_mask:
                self._request(p.ClearFault, start)
                self._wait(lambda: self._fault_mask == 0, "the faults to clear", start)
            self._request(p.StartServo, start)
            asked = time.monotonic()
            self._send(p.GetPosition(None, self._next_seq()), "asking for the joint state")
            self._wait(lambda: bool(np.all(self._rx_time >= asked)), "the first state", start)
            self._streaming = True
        except BaseException:
            self.disconnect()
            raise

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _request(self, frame_type: type[p.Frame], start: float) -> None:
        """Sends a request to all joints and waits for the six ACKs."""
        seq = self._next_seq()
        key = (frame_type.COMMAND, seq)
        self._acks[key] = set()
        asked = time.monotonic()
        self._send(frame_type(None, seq), f"sending {frame_type.__name__}")
        self._wait(lambda: len(self._acks[key]) == 6, f"the ACKs of {frame_type.__name__}", start)
        took = time.monotonic() - asked
        if took > self.feedback_timeout:
            raise self._too_slow(f"the ACKs of {frame_type.__name__} took {took * 1e3:.0f} ms")

    def _too_slow(self, what: str) -> LinkTooSlow:
        error = LinkTooSlow(
            f"{what}: the arm's answers come {self.feedback_timeout * 1e3:.0f} ms late or later "
            "(a delay on the link or in the gateway; each frame is old when it arrives); the arm "
            "was stopped."
        )
        self._fail(error)
        return error

    def _wait(self, done: Callable[[], bool], what: str, start: float) -> None:
        """Polls until ``done()``, an error, or ``connect_timeout`` after ``start``."""
        while not done():
            if self._error is not None:
                raise self._error
            if time.monotonic() - start > self.connect_timeout:
                waited = f"waited {self.connect_timeout:g} s for {what}"
                if self._last_heard < start:
                    raise self._link_lost(f"{waited}; nothing at all heard from the gateway")
                raise FeedbackTimeout(f"{waited}; joints answering: {self._answering(start)}.")
            time.sleep(0.001)

    def _answering(self, since: float) -> str:
        return _names(self._rx_time >= since) or "none"

    def disconnect(self) -> None:
        """Stops the arm, ends the reader thread and closes the bus; idempotent."""
        if self._bus is None:
            return
        self.stop()
        deadline = time.monotonic() + RAMP_WAIT
        while (self._ramp or self._stops_sent < self._stop_requests) and self._reader_alive() and time.monotonic() < deadline:
            time.sleep(0.001)
        self._running = False
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=1.0)
        try:
            self._bus.shutdown()
        except (can.CanError, OSError):
            pass  # the bus is already gone; there is nothing left to close
        self._bus = None
        self._reader = None

    # The arm interface.

    def read_state(self) -> JointState:
        """Returns the latest complete joint state [rad, rad/s, Nm].

        ``timestamp`` is the monotonic arrival time of the oldest joint's state [s].

        Raises:
            NotConnectedError: Before ``connect()``.
            FeedbackTimeout: A joint's state is older than ``feedback_timeout``.
            GatewayLost: Nothing at all heard from the gateway for ``feedback_timeout``.
            MicoError: Any earlier error of this connection, again.
        """
        self._check()
        with self._lock:
            return JointState(
                position=np.deg2rad(self._position_deg),
                velocity=np.deg2rad(self._velocity_deg_s),
                torque=self._torque_nm.copy(),
                timestamp=float(self._rx_time.min()),
            )

    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Sends joint targets [rad], clipped into the ranges and one step of the speed limits.

        Returns:
            The targets sent [rad], exactly as the arm decodes them.

        Raises:
            InvalidTargetError: NaN, infinite or wrongly shaped targets (nothing sent).
            ArmStopped: After ``stop()`` (nothing sent).
            CanConnectionError: The bus failed while sending.
            MicoError: Any error :meth:`read_state` raises.
        """
        self._check()
        q_target = check_targets(q_target)
        if self._stop_requests:
            raise ArmStopped(
                "CanMico was stopped; disconnect() and connect() again to send targets."
            )
        now = time.monotonic()
        with self._lock:
            q_measured = np.deg2rad(self._position_deg)
        if now - self._last_send > ARM_WATCHDOG:  # the arm holds: a motion from rest
            self._limiter.reset()
            self._tracking.reset()
            self._frozen.reset()
            self._last_limited = self._travel_origin = self._tracked_target = q_measured
        # The acceleration-limited path towards the goal, in the ranges; the clip to one
        # speed step of the reading comes after it, so a reading that stops moving (frozen)
        # leaves the path running ahead of it.
        q_goal = q_target.clip(JOINT_LOWER, JOINT_UPPER)
        q_braking = braking_target(q_goal, self._last_limited, self.control_dt)
        q_limited = self._limiter.limit_target(q_braking, q_measured, self.control_dt)
        try:
            self._track(q_measured, now)
            self._frozen.check(q_limited - q_measured, self._changed_at.copy(), now)
        except TrackingError as exc:
            self._fail(exc)
            raise
        self._last_limited = q_limited
        q_clipped = clip_targets(q_limited, q_measured, self.control_dt)
        counts = self._wire_counts(q_clipped, q_measured)
        q_sent = np.deg2rad(counts / p.POSITION_PER_DEG)
        self._tracked_target = q_sent
        seq = self._next_seq()
        self._latency.sent(seq, now)
        with self._send_lock:
            held = self._sent_motion is None or now - self._last_send > ARM_WATCHDOG
            motion = [(float(q), 0.0) for q in q_sent] if held else list(self._sent_motion)
            self._sent_motion, self._last_send = motion, now
            for i, count in enumerate(counts):
                if self._stop_requests:  # an error of the reader, or stop() from a signal handler
                    raise self._error or ArmStopped("CanMico was stopped while sending targets.")
                frame = p.PositionCommand(i + 1, count / p.POSITION_PER_DEG, seq)
                self._send(frame, "sending a position command")
                if not held:
                    motion[i] = (float(q_sent[i]), float(q_sent[i] - motion[i][0]) / self.control_dt)
        return q_sent

    def _track(self, q_measured: np.ndarray, now: float) -> None:
        """Compares the measured motion since the hold with the motion the targets sent
        asked for: the arm should be at the last target by now, give or take its lag.

        The monitor is shown the reading less the targets' travel, with no motion of its
        own: its error is then the targets' travel minus the measured one, however unevenly
        this process calls (a busy learner), so lag stays lag and is never counted twice.
        """
        travel = self._tracked_target - self._travel_origin
        self._tracking.update(np.zeros(6), q_measured - travel, now)

    def _wire_counts(self, q_clipped: np.ndarray, q_measured: np.ndarray) -> np.ndarray:
        """Rounds clipped targets to the wire's counts, never outside the allowed interval.

        Raises:
            NoSafeTarget: No count of a joint is in its range and one step from the
                measured position (the arm is stopped first).
        """
        step = VELOCITY_LIMIT * self.control_dt
        per_rad = np.rad2deg(1.0) * p.POSITION_PER_DEG
        lower = np.ceil(np.maximum(JOINT_LOWER, q_measured - step) * per_rad)
        upper = np.floor(np.minimum(JOINT_UPPER, q_measured + step) * per_rad)
        if np.any(lower > upper):
            error = NoSafeTarget(
                f"{_names(lower > upper)} measured at "
                f"{np.rad2deg(q_measured[lower > upper]).round(3).tolist()} deg, more than one "
                "speed step outside the joint range: no target is safe; the arm was stopped."
            )
            self._fail(error)
            raise error
        counts = np.clip(np.round(q_clipped * per_rad), lower, upper)
        return counts.astype(np.int64)

    def stop(self) -> None:
        """Stops the servos: the arm holds where it is. Works in any state.

        Safe in a signal handler: it takes no lock. It raises a flag that
        :meth:`send_targets` honours at once, and the reader thread starts the stop: the
        ramp of the last commanded motion to rest, then StopServo to all joints (at once
        when the arm is at rest); it waits at most 20 ms for the stop to begin. Without a
        reader thread StopServo goes out at once.
        """
        self._note_stop()
        self._stop_requests += 1
        reader = self._reader
        if reader is threading.current_thread():
            self._begin_stop()
            return
        if reader is None or not reader.is_alive():
            self._send_stop()
            return
        deadline = time.monotonic() + STOP_WAIT
        while self._stops_sent < self._stop_requests and time.monotonic() < deadline:
            time.sleep(0.0005)

    def _note_stop(self) -> None:
        if self.stopped_at is None:
            self.stopped_at = time.monotonic()

    def _begin_stop(self) -> None:
        """In the reader thread: starts the stop's ramp from the last commanded motion, or,
        with the arm at rest (or held by its watchdog), sends StopServo at once."""
        requests = self._stop_requests
        if self._ramp:  # a stop under way goes on
            self._stops_sent = requests
            return
        with self._send_lock:
            motion = None if self._sent_motion is None else list(self._sent_motion)
            moving = motion is not None and time.monotonic() - self._last_send <= ARM_WATCHDOG
        q_last, v_last = np.array(motion).T if moving else (None, np.zeros(6))
        if np.any(v_last):
            self._ramp = list(ramp_targets(q_last, v_last, self.control_dt))
            self._next_ramp = -np.inf
            self._stops_sent = requests
            self._send_ramp_point(time.monotonic())
        else:
            self._send_stop()

    def _send_ramp_point(self, now: float) -> None:
        """Sends the ramp's next targets once due; after its last, StopServo."""
        if now < self._next_ramp:
            return
        bus, q = self._bus, self._ramp.pop(0)
        self._next_ramp = now + self.control_dt
        per_rad = np.rad2deg(1.0) * p.POSITION_PER_DEG
        counts = np.clip(np.round(q * per_rad), np.ceil(JOINT_LOWER * per_rad), np.floor(JOINT_UPPER * per_rad))
        seq = self._next_seq()
        try:
            for i, count in enumerate(counts):
                bus.send(p.encode(p.PositionCommand(i + 1, count / p.POSITION_PER_DEG, seq)), timeout=self.feedback_timeout)
        except (can.CanError, OSError):
            self._ramp = []  # the bus is failing: no ramp can reach the arm
        if not self._ramp:
            self._send_stop()

    def _send_stop(self) -> None:
        """Puts StopServo to all joints on the bus, best effort."""
        requests, bus = self._stop_requests, self._bus
        self._ramp = []
        if bus is None:
            return
        try:
            bus.send(p.encode(p.StopServo(None, 0)), timeout=self.feedback_timeout)
        except (can.CanError, OSError):
            pass  # best effort: the bus is failing; that error is raised by the next call
        self._stops_sent = requests

    def _send(self, frame: p.Frame, what: str) -> None:
        bus = self._bus
        if bus is None:
            raise NotConnectedError("CanMico is not connected; call connect() first.")
        try:
            bus.send(p.encode(frame), timeout=self.feedback_timeout)
        except (can.CanError, OSError) as exc:
            error = self._connection_error(f"{what} failed ({exc})")
            self._fail(error)
            raise error from exc

    # Errors and the feedback watch.

    def _check(self) -> None:
        if self._bus is None:
            raise NotConnectedError("CanMico is not connected; call connect() first.")
        now = time.monotonic()
        if self._streaming and self._error is None and np.any(now - self._rx_time > self.feedback_timeout):
            self._await_reader(now)
        if self._error is not None:
            raise self._error

    def _await_reader(self, now: float) -> None:
        """Lets the reader judge stale feedback: it takes in what waits on the bus first.

        A reader that has not run since ``now`` (this process was busy elsewhere) is waited
        for; nothing is sent meanwhile, and the arm's own 100 ms watchdog holds it. One
        that does not come within ``READER_WAIT`` fails the connection.
        """
        deadline = now + READER_WAIT
        while self._reader_beat < now and self._reader_alive() and time.monotonic() < deadline:
            time.sleep(0.001)
        if self._reader_beat < now and self._error is None:
            self._fail(FeedbackTimeout(
                f"the CAN reader thread did not run for {time.monotonic() - now:.2f} s (this PC "
                "is overloaded, or the thread died); the arm was stopped."
            ))

    def _reader_alive(self) -> bool:
        return self._reader is not None and self._reader.is_alive()

    def _fail(self, error: MicoError) -> None:
        """Records the first error of the connection and stops the arm."""
        if self._error is None:
            self._error = error
        self._note_stop()
        self._stop_requests += 1
        if self._reader is threading.current_thread():
            self._begin_stop()

    def _watch(self, now: float) -> None:
        """Fails if a joint's state is older than the feedback timeout."""
        if not self._streaming or self._error is not None:
            return
        stale = now - self._rx_time > self.feedback_timeout
        if not stale.any():
            return
        timeout_ms = f"{self.feedback_timeout * 1e3:.0f} ms"
        silence = now - self._last_heartbeat
        # The gateway's 100 Hz heartbeat tells a silent joint from a dead link.
        if silence > self.feedback_timeout / 2:
            self._fail(self._link_lost(
                f"nothing heard from the gateway for {silence * 1e3:.0f} ms (no state, no "
                f"heartbeat; feedback timeout {timeout_ms}); the arm was stopped"
            ))
        else:
            age = (now - self._rx_time.min()) * 1e3
            self._fail(FeedbackTimeout(
                f"no state from {_names(stale)} for {age:.0f} ms (feedback timeout "
                f"{timeout_ms}) while the gateway is alive; the arm was stopped."
            ))

    # The reader thread.

    def _read(self) -> None:
        try:
            self._read_loop()
        finally:
            if self._ramp:  # the loop ended inside a stop: its end goes out now
                self._send_stop()

    def _read_loop(self) -> None:
        bus = self._bus
        assert bus is not None
        if self.realtime:
            self.is_realtime = make_this_thread_realtime()
        next_heartbeat = time.monotonic() + self.heartbeat_period
        counter = 1
        while self._running:
            if self._stops_sent != self._stop_requests:
                self._begin_stop()
            now = time.monotonic()
            if self._ramp:
                self._send_ramp_point(now)
            if now >= next_heartbeat:
                next_heartbeat = now + self.heartbeat_period
                try:
                    bus.send(p.encode(p.PcHeartbeat(counter & 0xFFFF)))
                except (can.CanError, OSError) as exc:
                    self._fail(self._connection_error(f"sending the PC heartbeat failed ({exc})"))
                    return
                counter += 1
            try:
                now = self._take_in(bus)
            except (can.CanError, OSError) as exc:
                if self._running:
                    self._fail(self._connection_error(f"receiving failed ({exc})"))
                return
            self._watch(now)
            self._reader_beat = now

    def _take_in(self, bus: can.BusABC) -> float:
        """Handles every frame waiting on the bus; returns a time [s] by which every frame
        that had come is handled: the time to judge the feedback at.

        The time is read before a last look finds the bus empty: this thread can lose the
        interpreter after any look (another thread holds it, and may itself be off the
        cores), and a time read after that would judge frames still waiting as missing.
        """
        message = bus.recv(timeout=READER_POLL)
        while True:
            while message is not None:
                self._handle(message)
                message = bus.recv(timeout=0.0)
            now = time.monotonic()
            message = bus.recv(timeout=0.0)
            if message is None:
                return now

    def _handle(self, message: can.Message) -> None:
        """Takes in one frame; frames not addressed to the PC are someone else's."""
        if not message.is_extended_id or message.arbitration_id & 0xFF != p.PC:
            return
        try:
            frame = p.decode(message)
        except ProtocolError as exc:
            self._fail(exc)
            return
        now = time.monotonic()
        self._last_heard = now
        if isinstance(frame, p.JointStateReply):
            i = frame.joint - 1
            if self._streaming:
                self._gaps[self._gap_count % GAPS_KEPT] = now - self._rx_time[i]
                self._gap_count += 1
            if frame.saturated:
                self._saturated(frame)
            try:
                position_deg = np.rad2deg(self._guard.check(i, np.deg2rad(frame.position_deg), now))
            except UntrustedReading as exc:
                self._fail(exc)
                return
            if position_deg != self._position_deg[i]:
                self._changed_at[i] = now
            with self._lock:
                self._position_deg[i] = position_deg
                self._velocity_deg_s[i] = frame.velocity_deg_s
                self._torque_nm[i] = frame.torque_nm
                self._rx_time[i] = now
        elif isinstance(frame, p.ArmHeartbeat):
            self.arm_holding = frame.holding
            self._fault_mask = frame.fault_mask
            self._heartbeats += 1
            self._last_heartbeat = now
            if self._streaming and frame.fault_mask:
                self._fail(self._fault_error(frame.fault_mask))
            elif self._streaming and frame.pc_lost:
                self._fail(ArmStopped("the gateway missed the PC heartbeat; its servos are off."))
        elif isinstance(frame, p.ReportError):
            self._fail(ActuatorFault(
                f"{JOINT_NAMES[frame.joint - 1]} reports error {frame.code:#06x} "
                f"({p.ErrorCode(frame.code)!r}); the arm stopped. Fix the cause, then connect "
                "with CanMico(CanArmConfig(..., clear_faults=True))."
            ))
        elif isinstance(frame, p.Ack):
            self._acks.get((frame.command, frame.seq), set()).add(frame.joint)
        elif isinstance(frame, p.Nack):
            self._nack(frame)
        elif isinstance(frame, p.PositionCommandReply):
            self.replies += 1
            late = self._latency.replied(frame.seq, now)
            if late is not None:
                self._too_slow(f"the quickest of the last position commands' replies took {late * 1e3:.0f} ms")

    def _saturated(self, frame: p.JointStateReply) -> None:
        """Counts a saturated reading; a saturated position (the angle is unknown) fails."""
        self.saturated_readings[frame.joint - 1] += 1
        edge = (p.POSITION_MASK >> 1) / p.POSITION_PER_DEG
        if abs(frame.position_deg) >= edge:
            self._fail(ReadingSaturated(
                f"{JOINT_NAMES[frame.joint - 1]}'s position reading saturated at "
                f"{frame.position_deg:g} deg (the wire's range is +-{edge:g} deg): where the "
                "joint is, is unknown; the arm was stopped."
            ))

    @staticmethod
    def _fault_error(fault_mask: int) -> ActuatorFault:
        faulted = np.array([fault_mask >> i & 1 for i in range(6)], dtype=bool)
        return ActuatorFault(
            f"the arm reports a latched fault on {_names(faulted)}; its servos are off. Fix "
            "the cause, then connect with CanMico(CanArmConfig(..., clear_faults=True))."
        )

    def _nack(self, frame: p.Nack) -> None:
        try:
            reason: int = p.NackReason(frame.reason)
        except ValueError:
            reason = frame.reason
        if reason == p.NackReason.SERVO_OFF and self._stop_requests:
            return  # a command that crossed our own stop on the bus
        source = "the gateway" if frame.joint is None else JOINT_NAMES[frame.joint - 1]
        what = f"{source} refused command {frame.command:#04x} (seq {frame.seq}): {reason!r}"
        if reason == p.NackReason.FAULTED:
            self._fail(ActuatorFault(
                f"{what}; fix the cause, then connect with CanMico(CanArmConfig(..., clear_faults=True))."
            ))
        else:
            self._fail(CommandRejected(f"{what}; the arm was stopped."))
