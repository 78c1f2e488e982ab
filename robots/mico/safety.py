"""A reading or a command that cannot be trusted never reaches the arm.

The checks every real backend (Kinova's SDK stream, the CAN link) runs where it reads and
where it commands:

* :class:`ReadingGuard`: each joint reading finite, inside the joint's range once the
  range-limited joints are normalised (a reading 360 deg off, e.g. 440.8 deg, is the same
  angle), within a plausible bound on the continuous joints, and no farther from the last
  one than the speed limit allows in the elapsed time plus a margin;
* :class:`TrackingMonitor`: the measured motion agrees with the commanded one (a frozen
  reading under a commanded motion is caught here, not by the guard: it is finite, in range
  and does not jump);
* :class:`AccelerationLimiter`: each command within the acceleration and speed limits of
  the joint, for velocity commands and for position targets;
* :func:`stopping_ramp`: the bounded-deceleration velocities from a motion to rest, which a
  stop sends instead of a jump to zero.
"""

from __future__ import annotations

import math

import numpy as np

from robots.finite import all_finite
from robots.mico.errors import (
    ConfigError,
    InvalidTargetError,
    TrackingError,
    UntrustedReading,
    check_positive,
)
from robots.mico.limits import ACCELERATION_LIMIT, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, VELOCITY_LIMIT

TURN = 2.0 * np.pi
# Slack on a reading's jump and on the ranges [rad]: encoder quantisation and the arm
# settling a little past a soft limit, far below any motion that matters at the board.
READING_MARGIN = np.deg2rad(2.0)
# Largest magnitude a continuous joint's unwrapped reading may have [rad]: ten turns, which
# no board task winds up; a first reading (no jump can be judged yet) of 1e30 fails here.
CONTINUOUS_BOUND = 10.0 * TURN
# Tracking: a joint whose measured motion is more than this behind or ahead of the
# commanded motion [rad], for longer than TRACKING_DURATION [s], is not following it.
TRACKING_BOUND = np.deg2rad(5.0)
TRACKING_DURATION = 0.2
# Time constant [s] over which the tracking error forgets an old mismatch: the arm's lag
# and a small steady speed error stay bounded, a joint not moving at all does not.
TRACKING_MEMORY = 1.0


def _six(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (6,):
        raise ConfigError(f"{name} must have shape (6,), got {x.shape}.")
    return x


class ReadingGuard:
    """Checks each joint position reading before anything uses it.

    Args:
        velocity_limit: Joint speed limits [rad/s], shape (6,).
        lower: Lower joint limits [rad] (``-inf`` for a continuous joint).
        upper: Upper joint limits [rad] (``inf`` for a continuous joint).
        margin: Slack on the jump and on the ranges [rad].
        continuous_bound: Largest plausible magnitude of a continuous joint's reading [rad].
    """

    def __init__(
        self,
        velocity_limit: np.ndarray = VELOCITY_LIMIT,
        lower: np.ndarray = JOINT_LOWER,
        upper: np.ndarray = JOINT_UPPER,
        margin: float = READING_MARGIN,
        continuous_bound: float = CONTINUOUS_BOUND,
    ) -> None:
        self.velocity_limit = _six("velocity_limit", velocity_limit)
        self.lower = _six("lower", lower)
        self.upper = _six("upper", upper)
        if not margin >= 0:
            raise ConfigError(f"margin must be >= 0 [rad], got {margin}.")
        if not continuous_bound > 0:
            raise ConfigError(f"continuous_bound must be > 0 [rad], got {continuous_bound}.")
        self.margin = float(margin)
        self.continuous_bound = float(continuous_bound)
        self._ranged = np.isfinite(self.lower) & np.isfinite(self.upper)
        self._last: np.ndarray | None = None
        self._last_t = -math.inf

    def reset(self) -> None:
        """Forgets the last reading: the next one is judged without a jump check."""
        self._last = None
        self._last_t = -math.inf

    def normalise(self, position: np.ndarray) -> np.ndarray:
        """The reading [rad] with each range-limited joint moved by whole turns into
        ``[lower, lower + 2 pi)``; continuous joints unchanged."""
        q = np.array(position, dtype=float)
        r = self._ranged
        q[r] = self.lower[r] + np.mod(q[r] - self.lower[r], TURN)
        # A reading just below the lower limit wraps to nearly a turn above it: the closer
        # of the two is the angle the joint is at.
        below = r & (q - TURN >= self.lower - self.margin) & (q > self.upper + self.margin)
        q[below] -= TURN
        return q

    def check(self, position: np.ndarray, t: float) -> np.ndarray:
        """Returns the normalised reading [rad], shape (6,), or raises.

        Args:
            position: Joint angles as read [rad], shape (6,).
            t: Time of the reading [s].

        Raises:
            UntrustedReading: One line naming the joint, the value and what is valid.
        """
        raw = np.asarray(position, dtype=float)
        if raw.shape != (6,):
            raise UntrustedReading(f"a joint reading must have 6 values, got shape {raw.shape}.")
        if not all_finite(raw):
            i = int(np.flatnonzero(~np.isfinite(raw))[0])
            raise UntrustedReading(
                f"{JOINT_NAMES[i]} read {raw[i]}: a joint reading must be a finite angle.",
                JOINT_NAMES[i], float(raw[i]),
            )
        q = self.normalise(raw)
        for i in range(6):
            if self._ranged[i]:
                lo, hi = self.lower[i] - self.margin, self.upper[i] + self.margin
                if not lo <= q[i] <= hi:
                    raise UntrustedReading(
                        f"{JOINT_NAMES[i]} read {np.rad2deg(raw[i]):.2f} deg: outside its range "
                        f"{np.rad2deg(self.lower[i]):.0f} to {np.rad2deg(self.upper[i]):.0f} deg "
                        "even after whole turns are taken off.",
                        JOINT_NAMES[i], float(q[i]),
                    )
            elif abs(q[i]) > self.continuous_bound:
                raise UntrustedReading(
                    f"{JOINT_NAMES[i]} read {np.rad2deg(raw[i]):.4g} deg: a continuous joint's reading "
                    f"must be within +-{np.rad2deg(self.continuous_bound):.0f} deg.",
                    JOINT_NAMES[i], float(q[i]),
                )
        if self._last is not None:
            elapsed = max(0.0, t - self._last_t)
            allowed = self.velocity_limit * elapsed + self.margin
            jump = np.abs(q - self._last)
            over = np.flatnonzero(jump > allowed)
            if over.size:
                i = int(over[0])
                raise UntrustedReading(
                    f"{JOINT_NAMES[i]} read {np.rad2deg(q[i]):.2f} deg, {np.rad2deg(jump[i]):.2f} deg "
                    f"from its reading {elapsed * 1e3:.0f} ms before: at most "
                    f"{np.rad2deg(allowed[i]):.2f} deg is possible at {np.rad2deg(self.velocity_limit[i]):.0f} deg/s.",
                    JOINT_NAMES[i], float(q[i]),
                )
        self._last, self._last_t = q, float(t)
        return q


class TrackingMonitor:
    """Compares the commanded motion with the measured one, joint by joint.

    The commanded velocity, integrated, is the motion expected; the measured position's
    change is the motion seen. Their difference (the tracking error [rad]) forgets old
    mismatch with the time constant ``memory``, so lag and a small steady speed error stay
    small while a joint that does not move under a command grows past ``bound``.

    Args:
        bound: Largest tracking error tolerated for any time [rad].
        duration: How long the error may stay beyond ``bound`` before it is an error [s].
        memory: Time constant of the forgetting [s].
    """

    def __init__(
        self, bound: float = TRACKING_BOUND, duration: float = TRACKING_DURATION, memory: float = TRACKING_MEMORY
    ) -> None:
        check_positive(bound=bound, duration=duration, memory=memory)
        self.bound = float(bound)
        self.duration = float(duration)
        self.memory = float(memory)
        self.reset()

    def reset(self) -> None:
        """Forgets the history: the next update only anchors the measured position."""
        self.error = np.zeros(6)  # tracking error per joint [rad], expected minus measured
        self._q: np.ndarray | None = None
        self._t = -math.inf
        self._v = np.zeros(6)
        self._beyond_since = np.full(6, math.inf)
        self._target: np.ndarray | None = None

    def update(self, v_commanded: np.ndarray, q_measured: np.ndarray, t: float) -> None:
        """One step: ``v_commanded`` [rad/s] is the velocity sent at ``t`` [s] (held until the
        next update); ``q_measured`` [rad] the position read at ``t``.

        Raises:
            TrackingError: A joint's error stayed beyond ``bound`` longer than ``duration``.
        """
        q = np.asarray(q_measured, dtype=float)
        if self._q is not None:
            dt = max(0.0, t - self._t)
            expected = self._v * dt
            self.error = (self.error + expected - (q - self._q)) * math.exp(-dt / self.memory)
            beyond = np.abs(self.error) > self.bound
            self._beyond_since = np.where(beyond, np.minimum(self._beyond_since, t), math.inf)
            late = np.flatnonzero(t - self._beyond_since > self.duration)
            if late.size:
                i = int(late[0])
                raise TrackingError(
                    f"{JOINT_NAMES[i]}'s reading is {np.rad2deg(abs(self.error[i])):.1f} deg off the commanded "
                    f"motion for {(t - self._beyond_since[i]) * 1e3:.0f} ms (at most "
                    f"{np.rad2deg(self.bound):.1f} deg for {self.duration * 1e3:.0f} ms): it does not follow the command.",
                    JOINT_NAMES[i],
                )
        self._q, self._t = q.copy(), float(t)
        self._v = np.array(v_commanded, dtype=float)

    def update_target(self, q_target: np.ndarray, q_measured: np.ndarray, t: float) -> None:
        """One step of a position-controlled link: the command is the target [rad] sent at
        ``t`` [s], expected to be reached by the next update.

        Raises:
            TrackingError: As :meth:`update`.
        """
        q = np.asarray(q_measured, dtype=float)
        target = np.asarray(q_target, dtype=float)
        if self._target is not None and t > self._t:
            # The motion the last target asked for, spread over the time it had.
            self._v = (self._target - self._q) / (t - self._t)
        self.update(self._v, q, t)
        self._target = target.copy()


class AccelerationLimiter:
    """Keeps successive commands within each joint's acceleration and speed limits.

    Args:
        acceleration_limit: Joint acceleration limits [rad/s^2], shape (6,).
        velocity_limit: Joint speed limits [rad/s], shape (6,).

    Attributes:
        velocity: The last velocity let through [rad/s] (zero at rest).
    """

    def __init__(
        self, acceleration_limit: np.ndarray = ACCELERATION_LIMIT, velocity_limit: np.ndarray = VELOCITY_LIMIT
    ) -> None:
        self.acceleration_limit = _six("acceleration_limit", acceleration_limit)
        self.velocity_limit = _six("velocity_limit", velocity_limit)
        if not (self.acceleration_limit > 0).all() or not (self.velocity_limit > 0).all():
            raise ConfigError(
                f"acceleration and velocity limits must be > 0, got {self.acceleration_limit.tolist()} "
                f"and {self.velocity_limit.tolist()}."
            )
        self.reset()

    def reset(self, velocity: np.ndarray | None = None) -> None:
        """Starts again from ``velocity`` [rad/s] (rest by default) and no target."""
        self.velocity = np.zeros(6) if velocity is None else _six("velocity", velocity).copy()
        self._target: np.ndarray | None = None

    def limit(self, v_commanded: np.ndarray, dt: float) -> np.ndarray:
        """The velocity [rad/s] closest to ``v_commanded`` that is at most ``acceleration_limit * dt``
        from the last one and within ``velocity_limit``.

        Raises:
            InvalidTargetError: ``v_commanded`` is not 6 finite numbers (nothing let through).
            ConfigError: ``dt`` is not > 0.
        """
        v = np.asarray(v_commanded, dtype=float)
        if v.shape != (6,) or not all_finite(v):
            raise InvalidTargetError(f"a velocity command must be 6 finite numbers [rad/s], got {v.tolist()}.")
        if not dt > 0:
            raise ConfigError(f"dt must be > 0 [s], got {dt}.")
        step = self.acceleration_limit * dt
        v = v.clip(self.velocity - step, self.velocity + step).clip(-self.velocity_limit, self.velocity_limit)
        self.velocity = v
        return v.copy()

    def limit_target(self, q_target: np.ndarray, q_reference: np.ndarray, dt: float) -> np.ndarray:
        """A position target [rad] whose implied velocity over ``dt`` [s] changes by at most
        ``acceleration_limit * dt`` from the last target's.

        Args:
            q_target: The target asked for [rad], shape (6,).
            q_reference: Where the motion starts when there is no earlier target: the
                measured position [rad] (the previous target after that).
            dt: Time until the next target [s].

        Raises:
            InvalidTargetError: Non-finite target or reference (nothing let through).
        """
        q = np.asarray(q_target, dtype=float)
        start = self._target if self._target is not None else np.asarray(q_reference, dtype=float)
        if q.shape != (6,) or not all_finite(q) or start.shape != (6,) or not all_finite(start):
            raise InvalidTargetError(
                f"a position target and its reference must be 6 finite numbers [rad], got "
                f"{q.tolist()} and {start.tolist()}."
            )
        v = self.limit((q - start) / dt, dt)
        self._target = start + v * dt
        return self._target.copy()


def stopping_ramp(
    v0: np.ndarray, acceleration_limit: np.ndarray = ACCELERATION_LIMIT, dt: float = 0.01
) -> np.ndarray:
    """The velocities [rad/s] that bring ``v0`` to rest at the acceleration limit.

    Args:
        v0: The velocity at the fault [rad/s], shape (6,); a non-finite entry counts as 0
            (nothing non-finite is ever sent, and the last finite command was sent).
        acceleration_limit: Deceleration per joint [rad/s^2].
        dt: Time between points [s].

    Returns:
        Shape (n, 6): one row per point after ``v0``, each at most ``acceleration_limit * dt``
        smaller in magnitude than the one before; the last row is all zero (n >= 1).
    """
    v0 = np.asarray(v0, dtype=float)
    v0 = np.where(np.isfinite(v0), v0, 0.0)
    a = np.asarray(acceleration_limit, dtype=float)
    if not dt > 0 or not (a > 0).all():
        raise ConfigError(f"dt and acceleration_limit must be > 0, got {dt} and {a.tolist()}.")
    step = a * dt
    n = max(1, int(np.ceil(np.max(np.abs(v0) / step) - 1e-9)))
    k = np.arange(1, n + 1)[:, None]
    return np.sign(v0) * np.maximum(np.abs(v0) - k * step, 0.0)


def braking_limit(
    q: np.ndarray,
    lower: np.ndarray = JOINT_LOWER,
    upper: np.ndarray = JOINT_UPPER,
    acceleration_limit: np.ndarray = ACCELERATION_LIMIT,
    dt: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """The velocity bounds [rad/s] from which each joint at ``q`` [rad] can still stop inside
    ``[lower, upper]`` with :func:`stopping_ramp`: (most negative, most positive).

    One point of ``v`` held for ``dt`` [s] and the ramp after it travel at most
    ``v^2 / (2 a) + 1.5 v dt``; the bound solves that for the room left.
    """
    a = np.asarray(acceleration_limit, dtype=float)
    lead = 1.5 * a * dt

    def reach(room: np.ndarray) -> np.ndarray:
        return np.sqrt(lead**2 + 2.0 * a * np.maximum(room, 0.0)) - lead

    q = np.asarray(q, dtype=float)
    return -reach(q - lower), reach(upper - q)
