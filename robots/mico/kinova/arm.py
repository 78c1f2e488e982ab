"""``KinovaMico``: the :class:`~robots.mico.arm.Arm` interface over Kinova's own SDK, on USB.

The way kinova-ros drives the arm: ``InitAPI`` (retried on ``ERROR_NO_DEVICE_FOUND``, as
the arm's USB may enumerate late), the arm picked by serial number (``GetDevices`` /
``SetActiveDevice``), the control API kick-started (start, stop, start: kinova-ros users'
cure for a base that ignores the first ``StartControlAPI``), ``SetAngularControl``; then
angular-velocity trajectory points (``SendBasicTrajectory``), one per 10 ms cycle of the
arm's base, from a thread of its own held to 100 Hz by one :class:`~robots.pacing.Pacer`.
A velocity point holds for one cycle: an arm whose stream stops, stops.

Each cycle the thread reads the joint angles (``GetAngularPosition``) and sends the
velocity that drives them to the last joint target; it reads one more of velocities,
torques, currents and the trajectory FIFO's fill in turn, so a cycle costs three USB calls.

Safety rules (:mod:`robots.mico.safety` where they are shared with the CAN path):

* nothing is sent to the SDK before ``SetActiveDevice`` succeeded (a wrong serial sends
  nothing to the SDK's default device); a failed ``InitAPI`` is closed again;
* every angle reading is checked where it is read, in the stream
  (:class:`~robots.mico.safety.ReadingGuard`: finite, in range after normalising whole
  turns, no jump beyond the speed limit for the time since the last); the commanded motion
  is compared with the measured one (:class:`~robots.mico.safety.TrackingMonitor`: a
  frozen reading under a commanded motion);
* targets that are NaN, infinite or of the wrong shape raise :class:`InvalidTargetError`;
  every target is clipped with :func:`~robots.mico.limits.clip_targets`;
* the velocity streamed is within the speed limits, changes by at most the acceleration
  limit per point (:class:`~robots.mico.safety.AccelerationLimiter`), and is never more than
  the joint can brake from before the end of its range or the target;
* one mutex around every SDK call (:class:`~robots.mico.kinova.sdk.KinovaSdk`); a watchdog
  thread fails the connection when a call has not returned within ``CALL_LIMIT``; a joint
  state older than ``feedback_timeout`` raises :class:`FeedbackTimeout`; a FIFO holding more
  than ``BACKLOG_LIMIT`` points raises :class:`TrajectoryBacklog`; every SDK call's return
  code is checked (:class:`KinovaCallFailed`);
* an error stops the arm and is raised by every later call until ``disconnect()``.

A stop is a bounded-deceleration ramp to zero (:func:`~robots.mico.safety.stopping_ramp`,
one point per cycle), then ``EraseAllTrajectories`` and one zero-velocity point; after an
error, ``StopControlAPI`` too. On disconnect, after those, ``StopControlAPI`` and
``CloseAPI``, each called only once the stream is out of the library (the mutex).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from robots.mico.arm import Arm, JointState
from robots.mico.errors import (
    ArmStopped,
    FeedbackTimeout,
    MicoError,
    NoSafeTarget,
    NotConnectedError,
    UntrustedReading,
    check_targets,
)
import robots.mico.kinova.types as t
import robots.mico.kinova.units as units
from robots.mico.kinova.errors import (
    KinovaCallFailed,
    KinovaCallHung,
    KinovaDeviceNotFound,
    KinovaSdkMissing,
    TrajectoryBacklog,
)
from robots.mico.kinova.config import KinovaArmConfig
from robots.mico.kinova.sdk import KinovaSdk
from robots.mico.limits import (
    ACCELERATION_LIMIT,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    VELOCITY_LIMIT,
    clip_targets,
)
from robots.mico.safety import AccelerationLimiter, ReadingGuard, TrackingMonitor, braking_limit, stopping_ramp
from robots.pacing import Clock, Pacer, WallClock

# The base's control cycle [s]: one angular-velocity point per cycle.
STREAM_PERIOD = 0.01
# Time in which the streamed velocity would close the gap to the target [s]: three cycles,
# so that the one cycle the base takes to act on a point cannot make the loop ring.
RESPONSE_TIME = 0.03
# Most points the FIFO may hold before the stream counts as too fast (50 ms of lag).
BACKLOG_LIMIT = 5
# Longest wait of a call for a stream thread that did not run to take its readings [s].
STREAM_WAIT = 1.0
# How long stop() waits for the stream to ramp to rest and erase the trajectories [s]: the
# longest ramp (48 deg/s at 200 deg/s^2) is 25 cycles.
STOP_WAIT = 0.4
# Longest an SDK call may take before the watchdog takes the library for hung [s].
CALL_LIMIT = 0.1
# How often the watchdog looks [s].
WATCH_PERIOD = 0.005
# Longest wait of a shutdown call for the mutex while the stream is inside the library [s].
SHUTDOWN_WAIT = 3.0
# InitAPI attempts on ERROR_NO_DEVICE_FOUND, and the wait between them [s].
INIT_ATTEMPTS = 3
INIT_RETRY_WAIT = 0.5
# Intervals between points kept for the statistics (10 minutes at 100 Hz).
INTERVALS_KEPT = 60_000
# The codes InitAPI returns with Kinova's library but no comm layer, and with no arm on USB.
ERROR_LOAD_COMM_DLL = 2002
ERROR_NO_DEVICE_FOUND = 1015
NO_ARM = (
    "Is the MICO powered and plugged in, and does the udev rule for USB vendor 22cd let this "
    "user open it (docs/hardware.md)?"
)
# The readings taken one per cycle, in turn, after the angles.
_ROTATION = ("GetAngularVelocity", "GetAngularForce", "GetAngularCurrent", "GetGlobalTrajectoryInfo")


def _six(answer: t.AngularPosition) -> np.ndarray:
    a = answer.Actuators
    return np.array([a.Actuator1, a.Actuator2, a.Actuator3, a.Actuator4, a.Actuator5, a.Actuator6], dtype=float)


def _serial(device: t.KinovaDevice) -> str:
    return device.SerialNumber.decode("ascii", "replace").strip()


class KinovaMico(Arm):
    """The real MICO, through Kinova's USB command layer.

    Args:
        config: The library, the arm's serial number, the feedback timeout and the control
            period (:class:`~robots.mico.kinova.config.KinovaArmConfig`).
        clock: Where the stream's time comes from; the wall clock by default.

    Raises:
        KinovaSdkMissing: The library is refused or cannot be loaded (at construction:
            before any arm moves).

    Attributes:
        points_sent: Velocity points sent since ``connect()``.
        fifo_count: Points in the base's FIFO at the last look.
        firmware: The arm's firmware version as ``GetDevices`` lists it, e.g. ``"6.2.5"``
            (the version GetGeneralInformations reports, without its 200-byte structure).
    """

    backend = "kinova"

    def __init__(self, config: KinovaArmConfig = KinovaArmConfig(), clock: Clock | None = None) -> None:
        self.config = config
        self.sdk = KinovaSdk(config.library)
        self.serial = config.serial
        self.feedback_timeout = config.feedback_timeout
        self.control_dt = config.control_dt
        self.clock: Clock = clock if clock is not None else WallClock()
        self._connected = False
        self._thread: threading.Thread | None = None
        self._watchdog: threading.Thread | None = None
        self._lock = threading.Lock()  # guards the readings and the target; never taken by stop()
        self._watch_stop = threading.Event()
        self.device: t.KinovaDevice | None = None
        self.firmware = ""
        self.shutdown_errors: list[str] = []
        self._reset()

    def _reset(self) -> None:
        self._position = np.zeros(6)  # the last trusted angles [rad], normalised
        self._velocity_reading = np.zeros(6)
        self._torque_nm = np.zeros(6)
        self._current_a = np.zeros(6)
        self._read_at = np.full(3, -np.inf)  # clock time of the angles, velocities, torques [s]
        self._q_target: np.ndarray | None = None
        self._running = False
        self._active = False  # SetActiveDevice succeeded: the SDK talks to our arm
        self._error: MicoError | None = None
        self._stop_requests = 0
        self._stops_done = 0
        self._ramp: list[np.ndarray] | None = None
        self._v_sent = np.zeros(6)  # the last velocity sent [rad/s]
        self.points_sent = 0
        self.fifo_count = 0
        self._intervals = np.zeros(INTERVALS_KEPT)
        self._last_point = -np.inf
        self._call_started = np.inf  # when the stream's SDK call in progress began [s]
        self.guard = ReadingGuard()
        self.tracking = TrackingMonitor()
        self.limiter = AccelerationLimiter()

    # Connection.

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        """Opens the SDK, picks the arm, takes control and starts the 100 Hz stream.

        Idempotent. After ``stop()`` or an error, ``disconnect()`` first.

        Raises:
            KinovaCallFailed: An SDK call returned an error code (named).
            KinovaDeviceNotFound: No MICO on USB, or none with ``serial``.
            UntrustedReading: The first angles cannot be true (nothing was streamed).
        """
        if self._connected:
            return
        self._reset()
        self._init_api()
        self._connected = True
        try:
            self.device = self._pick(self.sdk.devices())
            self.sdk.call("SetActiveDevice", self.device)
            self._active = True
            d = self.device
            self.firmware = f"{d.VersionMajor}.{d.VersionMinor}.{d.VersionRelease}"
            for name in ("StartControlAPI", "StopControlAPI", "StartControlAPI", "SetAngularControl", "EraseAllTrajectories"):
                self.sdk.call(name)
            self._take("GetAngularPosition")
            for name in _ROTATION:
                self._take(name)
            self._q_target = self._position.copy()
            self._running = True
            self._thread = threading.Thread(target=self._stream, name="KinovaMico-stream", daemon=True)
            self._watch_stop.clear()
            self._watchdog = threading.Thread(target=self._watch, name="KinovaMico-watchdog", daemon=True)
            self._thread.start()
            self._watchdog.start()
        except BaseException:
            self.disconnect()
            raise

    def _init_api(self) -> None:
        """InitAPI, retried while no arm is found yet, closed again when it fails; with what to
        do for the two codes it gives on a desk without a working setup."""
        for attempt in range(1, INIT_ATTEMPTS + 1):
            try:
                self.sdk.call("InitAPI")
                return
            except KinovaCallFailed as exc:
                failure = exc
                if exc.code != ERROR_NO_DEVICE_FOUND or attempt == INIT_ATTEMPTS:
                    break
                self.clock.sleep(INIT_RETRY_WAIT)
        try:
            self.sdk.call("CloseAPI")  # InitAPI may have opened the comm layer before it failed
        except KinovaCallFailed:
            pass  # not initialised: there was nothing to close
        if failure.code == ERROR_LOAD_COMM_DLL:
            raise KinovaSdkMissing(
                f"Kinova's InitAPI returned {t.error_name(failure.code)}: the command layer "
                f"{self.sdk.library!r} loads USBCommLayerUbuntu.so (and libusb-1.0) by name; put "
                "the folder holding both on LD_LIBRARY_PATH, or install both where ldconfig finds them."
            ) from failure
        if failure.code == ERROR_NO_DEVICE_FOUND:
            raise KinovaDeviceNotFound(
                f"Kinova's InitAPI returned {t.error_name(failure.code)} {INIT_ATTEMPTS} times. {NO_ARM}"
            ) from failure
        raise failure

    def _pick(self, devices: list[t.KinovaDevice]) -> t.KinovaDevice:
        """The arm asked for by serial, or the only one."""
        found = ", ".join(f"{_serial(d)} ({t.MICO_DEVICE_TYPES.get(d.DeviceType, f'device type {d.DeviceType}, not a 6-DOF MICO')})" for d in devices) or "none"
        if self.serial is not None:
            chosen = [d for d in devices if _serial(d) == self.serial]
            if not chosen:
                raise KinovaDeviceNotFound(f"no Kinova arm with serial {self.serial!r} on USB; arms found: {found}.")
        else:
            chosen = devices
            if len(chosen) > 1:
                raise KinovaDeviceNotFound(f"{len(chosen)} Kinova arms on USB: {found}; choose one with --kinova-serial.")
            if not chosen:
                raise KinovaDeviceNotFound(f"GetDevices lists no Kinova arm. {NO_ARM}")
        if chosen[0].DeviceType not in t.MICO_DEVICE_TYPES:
            raise KinovaDeviceNotFound(f"the arm {found} is not a 6-DOF MICO; this backend drives only the m1n6s200.")
        return chosen[0]

    def disconnect(self) -> None:
        """Stops the arm, ends the stream, releases control and closes the SDK; idempotent.

        The shutdown's SDK calls wait for the mutex: none runs while the stream is inside a
        library call; one still inside after ``SHUTDOWN_WAIT`` is named and the rest skipped.
        Their failures (after the link was lost they all fail) are kept in
        :attr:`shutdown_errors`, not raised over the error that ended the connection.
        """
        if not self._connected:
            return
        self.stop()
        self._running = False
        self._watch_stop.set()
        for thread in (self._thread, self._watchdog):
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=1.0)
        self._thread = self._watchdog = None
        self.shutdown_errors = []
        names = ("StopControlAPI", "CloseAPI") if self._active else ("CloseAPI",)
        try:
            if self._active and self._stops_done < self._stop_requests:
                self._halt()  # the stream never ran, or ended before it could
            for name in names:
                try:
                    self.sdk.call(name, wait=SHUTDOWN_WAIT)
                except KinovaCallFailed as exc:
                    self.shutdown_errors.append(str(exc))
        except KinovaCallHung as exc:
            self.shutdown_errors.append(f"{exc} The shutdown was skipped; the arm holds without points.")
        self._connected = False

    # The arm interface.

    def recording_meta(self) -> dict[str, str]:
        """The backend, the arm's serial, its firmware and the command layer's version."""
        meta = super().recording_meta()
        if self.device is not None:
            api = ".".join(map(str, self.sdk.api_version()))
            meta.update(kinova_serial=_serial(self.device), kinova_firmware=self.firmware, kinova_api=api)
        return meta

    def read_state(self) -> JointState:
        """Returns the latest joint state [rad, rad/s, Nm].

        ``timestamp`` is the clock time of the oldest of its three readings [s].

        Raises:
            NotConnectedError: Before ``connect()``.
            FeedbackTimeout: A reading is older than ``feedback_timeout``.
            MicoError: Any earlier error of this connection, again.
        """
        self._check()
        with self._lock:
            return JointState(
                position=self._position.copy(),
                velocity=units.velocities_from_kinova(self._velocity_reading),
                torque=self._torque_nm.copy(),
                timestamp=float(self._read_at.min()),
                current=self._current_a.copy(),
            )

    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Sets the joint targets [rad] the stream drives to, clipped into the ranges and
        one step of the speed limits from the measured position.

        Returns:
            The targets set [rad].

        Raises:
            InvalidTargetError: NaN, infinite or wrongly shaped targets (nothing set).
            ArmStopped: After ``stop()`` (nothing set).
            NoSafeTarget: No target is safe (the arm is stopped first).
            MicoError: Any error :meth:`read_state` raises.
        """
        self._check()
        q_target = check_targets(q_target)
        if self._stop_requests:
            raise ArmStopped("KinovaMico was stopped; disconnect() and connect() again to send targets.")
        with self._lock:
            q_measured = self._position.copy()
        step = VELOCITY_LIMIT * self.control_dt
        unsafe = np.maximum(JOINT_LOWER, q_measured - step) > np.minimum(JOINT_UPPER, q_measured + step)
        if unsafe.any():
            error = NoSafeTarget(
                f"{', '.join(JOINT_NAMES[i] for i in np.flatnonzero(unsafe))} measured at "
                f"{np.rad2deg(q_measured[unsafe]).round(3).tolist()} deg, more than one speed "
                "step outside the joint range: no target is safe; the arm was stopped."
            )
            self._fail(error)
            raise error
        q_sent = clip_targets(q_target, q_measured, self.control_dt)
        with self._lock:
            self._q_target = q_sent
        return q_sent

    def stop(self) -> None:
        """Stops the arm: a bounded-deceleration ramp to rest, the FIFO erased, one
        zero-velocity point, then no more points.

        Safe in a signal handler: it takes no lock. It raises a flag that
        :meth:`send_targets` and the stream honour at once; the stream ramps down within
        ``STOP_WAIT``, and this waits at most that long for it.
        """
        self._stop_requests += 1
        thread = self._thread
        if thread is None or not thread.is_alive() or thread is threading.current_thread():
            if self._connected and self._active:
                self._halt()
            return
        deadline = self.clock.now() + STOP_WAIT
        while self._stops_done < self._stop_requests and self.clock.now() < deadline and thread.is_alive():
            self.clock.sleep(0.001)

    def command_intervals(self) -> np.ndarray:
        """Time between two velocity points as the stream sent them [s] (the last ``INTERVALS_KEPT``)."""
        n = max(0, self.points_sent - 1)
        return self._intervals[: min(n, INTERVALS_KEPT)].copy()

    # Stopping.

    def _drained(self) -> bool:
        """The FIFO ran dry since the last point (a gap in the stream): the base stands."""
        return self.clock.now() - self._last_point > (self.fifo_count + 2) * STREAM_PERIOD

    def _ramp_from(self) -> list[np.ndarray]:
        """The stopping ramp from the velocity the base is running at: the last point sent,
        unless the FIFO ran dry since (then the base already stands: one zero point)."""
        v0 = np.zeros(6) if self._drained() else self._v_sent
        return list(stopping_ramp(v0, ACCELERATION_LIMIT, STREAM_PERIOD))

    def _finish_stop(self, requests: int) -> None:
        """After the ramp: EraseAllTrajectories, one zero point; after an error, StopControlAPI."""
        try:
            self.sdk.call("EraseAllTrajectories")
            self._send(np.zeros(6))
            if self._error is not None:
                self.sdk.call("StopControlAPI")
        except KinovaCallFailed as exc:
            if self._error is None:
                self._error = exc
        self._ramp = None
        self._stops_done = requests

    def _halt(self) -> None:
        """The whole stop at once, paced by the clock: for a stop without a stream."""
        requests = self._stop_requests
        try:
            for v in self._ramp_from()[:-1]:
                self._send(v)
                self.clock.sleep(STREAM_PERIOD)
        except KinovaCallFailed as exc:
            if self._error is None:
                self._error = exc
        self._finish_stop(requests)

    def _fail(self, error: MicoError) -> None:
        """Records the first error of the connection and stops the arm; later errors (the
        same fault read again) change nothing."""
        if self._error is not None:
            return
        self._error = error
        self._stop_requests += 1
        if self._thread is None and self._active:
            self._halt()

    def _check(self) -> None:
        if not self._connected:
            raise NotConnectedError("KinovaMico is not connected; call connect() first.")
        if self._error is None and self._running:
            now = self.clock.now()
            if now - float(self._read_at.min()) > self.feedback_timeout:
                self._await_stream(now)
        if self._error is not None:
            raise self._error

    def _await_stream(self, now: float) -> None:
        """Judges stale readings: an SDK call hanging longer than the feedback timeout fails
        the connection; a stream thread that merely did not run (this PC busy elsewhere;
        without points the base stops the arm by itself) is waited for, up to ``STREAM_WAIT``.
        """
        deadline = now + STREAM_WAIT
        while self._error is None:
            t_now = self.clock.now()
            if t_now - self._call_started > self.feedback_timeout:
                self._fail(self._stale(t_now - self._call_started, "a call that has not returned"))
            elif t_now - float(self._read_at.min()) <= self.feedback_timeout:
                return
            elif t_now > deadline or not (self._thread is not None and self._thread.is_alive()):
                self._fail(self._stale(t_now - float(self._read_at.min()), "no reading"))
            else:
                self.clock.sleep(0.001)

    def _stale(self, age: float, what: str) -> FeedbackTimeout:
        return FeedbackTimeout(
            f"no joint reading from Kinova's SDK for {age * 1e3:.0f} ms ({what}; feedback "
            f"timeout {self.feedback_timeout * 1e3:.0f} ms); the arm was stopped."
        )

    def _watch(self) -> None:
        """The watchdog: a call inside the library longer than ``CALL_LIMIT`` fails the
        connection (the stream cannot: it is the one inside). Wall time, as the call's."""
        while not self._watch_stop.wait(WATCH_PERIOD):
            in_call = self.sdk.in_call
            if in_call is None or self._error is not None:
                continue
            name, started = in_call
            age = time.monotonic() - started
            if age > CALL_LIMIT and self.sdk.in_call is in_call:
                self._fail(KinovaCallHung(
                    f"Kinova's {name} has not returned for {age * 1e3:.0f} ms (at most "
                    f"{CALL_LIMIT * 1e3:.0f} ms): the USB link or the library hangs; the stream was "
                    "stopped and the base stops the arm when its points run out.",
                    name,
                ))

    # The stream.

    def _take(self, name: str) -> None:
        """One reading through the SDK, checked and stored with the time it returned [s].

        A call that took longer than the feedback timeout (the USB hung) fails the
        connection: the arm went that long without a reading. Angles that cannot be true
        are never stored: they raise :class:`UntrustedReading`.
        """
        started = self._call_started = self.clock.now()
        try:
            if name == "GetGlobalTrajectoryInfo":
                self.fifo_count = int(self.sdk.fifo().TrajectoryCount)
                return
            values = _six(self.sdk.angular(name))
        finally:
            now = self.clock.now()
            self._call_started = np.inf
        if now - started > self.feedback_timeout and self._error is None:
            self._fail(self._stale(now - started, f"{name} took that long"))
        if name == "GetAngularPosition":
            try:
                q = self.guard.check(units.angles_from_kinova(values), now)
            except UntrustedReading as exc:
                raise UntrustedReading(
                    f"Kinova's GetAngularPosition: {str(exc).rstrip('.')}; the arm was stopped.", exc.joint, exc.value
                ) from None
            with self._lock:
                self._position, self._read_at[0] = q, now
            return
        with self._lock:
            if name == "GetAngularVelocity":
                self._velocity_reading, self._read_at[1] = values, now
            elif name == "GetAngularForce":
                self._torque_nm, self._read_at[2] = values, now
            else:
                self._current_a = values

    def _velocity(self) -> np.ndarray:
        """The velocity [rad/s] that drives the joints to the target: within the speed and
        acceleration limits, never faster than the joint can brake from before the target
        or the end of its range, and one cycle of it keeps every joint inside its range."""
        with self._lock:
            q = self._position.copy()
            q_target = self._q_target
        if self._drained():
            self.limiter.reset()  # the base stands: accelerate again from rest, not from the last point
        v = np.clip((q_target - q) / RESPONSE_TIME, -VELOCITY_LIMIT, VELOCITY_LIMIT)
        v = np.clip(v, *braking_limit(q, q_target, q_target, ACCELERATION_LIMIT, STREAM_PERIOD))
        v = np.clip(v, *braking_limit(q, JOINT_LOWER, JOINT_UPPER, ACCELERATION_LIMIT, STREAM_PERIOD))
        v = self.limiter.limit(v, STREAM_PERIOD)
        lower = np.minimum((JOINT_LOWER - q) / STREAM_PERIOD, 0.0)
        upper = np.maximum((JOINT_UPPER - q) / STREAM_PERIOD, 0.0)
        inside = np.clip(v, lower, upper)
        if not np.array_equal(inside, v):
            self.limiter.reset(inside)
        return inside

    def _send(self, v: np.ndarray) -> None:
        self.sdk.send_velocity([*units.velocities_to_kinova(v), 0.0])
        self._v_sent = np.asarray(v, dtype=float)
        now = self.clock.now()
        if self.points_sent:
            self._intervals[(self.points_sent - 1) % INTERVALS_KEPT] = now - self._last_point
        self._last_point = now
        self.points_sent += 1

    def _stopping(self) -> bool:
        """No more commands: a stop was asked for (done or not), or the stream is ending."""
        return bool(self._stop_requests) or not self._running

    def _cycle(self, cycle: int) -> None:
        """One 10 ms cycle: a ramp point while stopping; else read, check, command."""
        if self._stops_done != self._stop_requests:
            if self._ramp is None:
                self._ramp = self._ramp_from()
            requests = self._stop_requests
            if len(self._ramp) > 1:
                self._send(self._ramp.pop(0))
            else:
                self._finish_stop(requests)
            return
        if self._error is not None:
            return  # stopped after an error: nothing more goes through the library
        self._take("GetAngularPosition")
        if self._stops_done != self._stop_requests or not self._running:
            return
        self._take(_ROTATION[cycle % len(_ROTATION)])
        if self.fifo_count > BACKLOG_LIMIT and self._error is None:
            self._fail(TrajectoryBacklog(
                f"the base's trajectory FIFO holds {self.fifo_count} points (at most "
                f"{BACKLOG_LIMIT}): points arrive faster than its 100 Hz takes them; "
                "the arm was stopped."
            ))
        if self._stopping():
            return
        v = self._velocity()
        self.tracking.update(self._v_sent, self._position, float(self._read_at[0]))
        if not self._stopping():
            self._send(v)

    def _stream(self) -> None:
        pacer = Pacer(STREAM_PERIOD, self.clock)
        cycle = 0
        while self._running:
            try:
                self._cycle(cycle)
            except KinovaCallFailed as exc:
                self._fail(exc.stopped())
                if exc.link_lost:
                    return  # nothing more goes through; the next call raises the error
            except MicoError as exc:
                self._fail(exc)
            cycle += 1
            pacer.wait()
