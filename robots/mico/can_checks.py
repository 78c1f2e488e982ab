"""The shared safety checks (:mod:`robots.mico.safety`) as the CAN link applies them.

The CAN link reads each joint in a frame of its own, at its own time, commands position
targets, and learns a frame's age only from an answer to something it sent. So:

* :class:`JointReadingGuard`: :class:`~robots.mico.safety.ReadingGuard` per joint, each
  judging a joint's reading against that joint's own last one and the time between them;
* :class:`FrozenReadingWatch`: a reading that does not change at all while the commanded
  path is away from it (the clip of each target to one speed step of the reading keeps the
  targets next to a frozen reading, so the targets' own motion cannot show it);
* :class:`LatencyWatch`: the round trip of a position command to its reply (0x11 carries
  the command's seq), the link's latency; steadily beyond a bound it is an error;
* :func:`braking_target`: a target no farther than a joint can still stop at it from, so
  the acceleration limit does not overshoot a goal;
* :func:`ramp_targets`: the position targets of a stop, a bounded-deceleration ramp
  (:func:`~robots.mico.safety.stopping_ramp`) from the last commanded motion, computed from
  the commands alone (a reading that cannot be trusted must not steer a stop).
"""

from __future__ import annotations

import collections

import numpy as np

from robots.mico.errors import TrackingError
from robots.mico.limits import ACCELERATION_LIMIT, HOME, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER
from robots.mico.safety import TRACKING_DURATION, ReadingGuard, stopping_ramp

# Round trips judged together [commands]: a link is too slow when even the quickest of the
# last few is, so one late reply behind a busy moment does not stop the arm.
LATENCY_WINDOW = 5
# Round trips kept for the statistics (ten minutes at 100 Hz).
LATENCIES_KEPT = 60_000
# Commands awaiting their reply, by seq (the seq is a byte: 256 at most).
_PENDING_KEPT = 256


class JointReadingGuard:
    """Checks one joint's reading at a time, each joint against its own last reading.

    Each joint has a :class:`~robots.mico.safety.ReadingGuard` of its own, shown that
    joint's reading among the other joints at Kinova's home pose (in every range, never
    moving): its range, finiteness and jump checks then judge that joint alone, the jump
    over the time since that joint's own last reading.
    """

    def __init__(self) -> None:
        self._guards = [ReadingGuard() for _ in range(6)]

    def reset(self) -> None:
        """Forgets the last readings (a new connection)."""
        for guard in self._guards:
            guard.reset()

    def check(self, index: int, position: float, t: float) -> float:
        """Returns joint ``index``'s (0-5) reading [rad] normalised, or raises.

        Args:
            index: The joint, 0-5.
            position: Its angle as read [rad].
            t: Arrival time of the reading [s].

        Raises:
            UntrustedReading: The reading cannot be true (see ``ReadingGuard.check``).
        """
        q = HOME.copy()
        q[index] = position
        return float(self._guards[index].check(q, t)[index])


# How far the commanded path must be from a reading for it to be a command to move [rad]:
# ten times the wire's 0.001 deg grid and the sim's settling, far below a board motion.
FROZEN_OFFSET = np.deg2rad(0.5)


class FrozenReadingWatch:
    """A joint's reading that stays bit for bit the same while the commanded path is away
    from it, for longer than ``duration``: the sensor is frozen, not the joint.

    A moving joint's encoder changes every reading; one commanded at least
    :data:`FROZEN_OFFSET` away moves within one control period.

    Args:
        duration: How long a reading may stay unchanged under such a command [s].
    """

    def __init__(self, duration: float = TRACKING_DURATION) -> None:
        self.duration = float(duration)
        self.reset()

    def reset(self) -> None:
        """Forgets the commands (a motion from rest)."""
        self._away_since = np.full(6, np.inf)

    def check(self, offset: np.ndarray, changed_at: np.ndarray, t: float) -> None:
        """One command: ``offset`` [rad] is the path minus the reading, ``changed_at`` [s]
        when each joint's reading last changed, ``t`` [s] now.

        Raises:
            TrackingError: A joint commanded away whose reading did not change for
                ``duration``.
        """
        away = np.abs(offset) > FROZEN_OFFSET
        self._away_since = np.where(away, np.minimum(self._away_since, t), np.inf)
        frozen = np.flatnonzero(t - np.maximum(self._away_since, changed_at) > self.duration)
        if frozen.size:
            i = int(frozen[0])
            raise TrackingError(
                f"{JOINT_NAMES[i]}'s reading has not changed for "
                f"{(t - max(self._away_since[i], changed_at[i])) * 1e3:.0f} ms while commanded "
                f"{np.rad2deg(abs(offset[i])):.1f} deg away (at most {self.duration * 1e3:.0f} ms): "
                "a frozen reading; the arm was stopped.",
                JOINT_NAMES[i],
            )


class LatencyWatch:
    """The round trip of position commands to their replies, judged against a bound.

    Args:
        bound: Longest round trip tolerated, for the quickest of :data:`LATENCY_WINDOW`
            successive ones [s].
    """

    def __init__(self, bound: float) -> None:
        self.bound = float(bound)
        self._sent: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._window: collections.deque[float] = collections.deque(maxlen=LATENCY_WINDOW)
        self._kept = np.zeros(LATENCIES_KEPT)
        self._count = 0

    def sent(self, seq: int, t: float) -> None:
        """A command cycle with ``seq`` left at ``t`` [s]."""
        self._sent[seq] = t
        self._sent.move_to_end(seq)
        while len(self._sent) > _PENDING_KEPT:
            self._sent.popitem(last=False)

    def replied(self, seq: int, t: float) -> float | None:
        """The first reply to ``seq`` came at ``t`` [s]; returns the quickest round trip
        of the window [s] when even it exceeds the bound, else None. Later replies of the
        same cycle (one per joint) and replies to unknown seqs are not counted."""
        start = self._sent.pop(seq, None)
        if start is None:
            return None
        latency = t - start
        self._window.append(latency)
        self._kept[self._count % LATENCIES_KEPT] = latency
        self._count += 1
        quickest = min(self._window)
        if len(self._window) == LATENCY_WINDOW and quickest > self.bound:
            return quickest
        return None

    def latencies(self) -> np.ndarray:
        """The round trips measured [s] (the last :data:`LATENCIES_KEPT`)."""
        return self._kept[: min(self._count, LATENCIES_KEPT)].copy()


def ramp_targets(q_last: np.ndarray, v_last: np.ndarray, dt: float) -> np.ndarray:
    """The targets [rad], shape (n, 6), that bring a motion at ``v_last`` [rad/s] from the
    target ``q_last`` [rad] to rest at the acceleration limits, one per ``dt`` [s], inside
    the joint ranges; the last one is where the motion stops."""
    v = stopping_ramp(v_last, ACCELERATION_LIMIT, dt)
    q = np.asarray(q_last, dtype=float) + np.cumsum(v * dt, axis=0)
    return q.clip(JOINT_LOWER, JOINT_UPPER)


def braking_target(q_target: np.ndarray, q_from: np.ndarray, dt: float) -> np.ndarray:
    """The target [rad] one ``dt`` [s] from ``q_from`` [rad] towards ``q_target`` [rad],
    at no more than the speed from which each joint still stops at ``q_target``,
    decelerating at the acceleration limits in steps of ``dt``.

    The :class:`~robots.mico.safety.AccelerationLimiter` bounds the change of speed but does
    not look ahead; given this target it slows down in time instead of overshooting.
    """
    q_target = np.asarray(q_target, dtype=float)
    error = q_target - np.asarray(q_from, dtype=float)
    step = ACCELERATION_LIMIT * dt  # the change of speed per step [rad/s]
    # Braking from k steps of speed change covers step * dt * k (k + 1) / 2.
    k = (np.sqrt(1.0 + 8.0 * np.abs(error) / (step * dt)) - 1.0) / 2.0
    speed = np.minimum(np.abs(error) / dt, k * step)
    return q_from + np.sign(error) * speed * dt
