"""The safe start: from wherever the arm is to the twin's grip pose, announced, confirmed,
slow and inside the joint ranges. Shared by every backend (it uses only the Arm interface).

1. :func:`plan_approach` reads where the arm is and plans a straight joint-space move to the
   grip pose on one time-scaled trapezoid: every joint starts and arrives together, no joint
   faster than ``speed_fraction`` of its speed limit nor faster-accelerating than that
   fraction of its acceleration limit. A start or a goal outside a joint's range (after
   whole turns are taken off the range-limited joints) is refused: the straight travel
   between two in-range angles stays in the range, any other would cross a limit.
2. :func:`confirm_approach` prints each joint's travel and the move's time, and returns only
   once the person pressed Enter (or ``ask`` is off: ``--approach``). The end of the input
   (no terminal, a closed pipe) is not a confirmation: it refuses.
3. :func:`run_approach` sends the plan's targets at the control period, then waits for the
   arm to settle at the goal.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Callable, TextIO

import numpy as np

from robots.mico.arm import Arm
from robots.mico.limits import ACCELERATION_LIMIT, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, VELOCITY_LIMIT
from robots.mico.safety import ReadingGuard
from robots.pacing import Clock, Pacer
from twin.hardware.errors import HardwareError

# The default share of the joints' speed and acceleration limits the start may use.
DEFAULT_SPEED_FRACTION = 0.2
# A travel this small on every joint [rad] is no move: the arm is at the grip pose already.
AT_GOAL = np.deg2rad(1.0)
# How close every joint must settle to the goal [rad], and how long that may take [s].
SETTLED = np.deg2rad(1.0)
SETTLE_TIME = 3.0


class ApproachRefused(HardwareError):
    """The start move was not made: not confirmed, or it would leave a joint's range."""


@dataclasses.dataclass(frozen=True)
class StartConfig:
    """How the run brings the arm to the grip pose.

    Attributes:
        ask: Ask the person to confirm the move (Enter); False moves without asking.
        speed_fraction: Share of each joint's speed and acceleration limits, in (0, 1].
    """

    ask: bool = True
    speed_fraction: float = DEFAULT_SPEED_FRACTION

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_fraction <= 1.0:
            raise HardwareError(f"speed_fraction must be in (0, 1], got {self.speed_fraction}.")


@dataclasses.dataclass(frozen=True)
class Approach:
    """A straight joint-space move on one time-scaled trapezoid.

    Attributes:
        q_start: Where the arm is [rad] (range-limited joints normalised).
        q_goal: The grip pose [rad].
        ramp: Time to speed up (and to slow down) [s].
        duration: Time of the whole move [s].
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    ramp: float
    duration: float

    @property
    def travel(self) -> np.ndarray:
        """Each joint's travel [rad], signed."""
        return self.q_goal - self.q_start

    @property
    def is_needed(self) -> bool:
        return bool(np.any(np.abs(self.travel) > AT_GOAL))

    def progress(self, t: float) -> float:
        """The share of the travel done at ``t`` [s] after the start, in [0, 1]."""
        t = min(max(t, 0.0), self.duration)
        cruise = self.duration - self.ramp  # the peak speed is 1 / cruise
        speed = 1.0 / cruise
        if t < self.ramp:
            return 0.5 * speed / self.ramp * t**2
        if t <= cruise:
            return speed * (t - 0.5 * self.ramp)
        return 1.0 - 0.5 * speed / self.ramp * (self.duration - t) ** 2

    def position(self, t: float) -> np.ndarray:
        """The target at ``t`` [s] after the start [rad]."""
        return self.q_start + self.progress(t) * self.travel


def _outside(q: np.ndarray) -> np.ndarray:
    return (q < JOINT_LOWER) | (q > JOINT_UPPER)


def plan_approach(q_start: np.ndarray, q_goal: np.ndarray, speed_fraction: float = DEFAULT_SPEED_FRACTION) -> Approach:
    """Plans the start move from ``q_start`` [rad] (as read) to ``q_goal`` [rad].

    Raises:
        ApproachRefused: A joint's start or goal is outside its range: one line naming it.
    """
    q_read = np.asarray(q_start, dtype=float)
    q_start = ReadingGuard().normalise(q_read)
    q_goal = np.asarray(q_goal, dtype=float)
    for name, q, shown in (("is at", q_start, q_read), ("would go to", q_goal, q_goal)):
        bad = np.flatnonzero(_outside(q))
        if bad.size:
            i = int(bad[0])
            raise ApproachRefused(
                f"{JOINT_NAMES[i]} {name} {np.rad2deg(shown[i]):.1f} deg, outside its range "
                f"{np.rad2deg(JOINT_LOWER[i]):.0f} to {np.rad2deg(JOINT_UPPER[i]):.0f} deg: the move to the "
                "grip pose would cross the limit; the arm was not moved. Bring it into the range by hand "
                "(the arm's own controls), then start again."
            )
    velocity = speed_fraction * VELOCITY_LIMIT
    acceleration = speed_fraction * ACCELERATION_LIMIT
    # One ramp time for all joints, long enough for the slowest-accelerating one: then the
    # cruise time that keeps every joint under its speed keeps it under its acceleration.
    ramp = float(np.max(velocity / acceleration))
    cruise = max(float(np.max(np.abs(q_goal - q_start) / velocity)), ramp)
    return Approach(q_start, q_goal, ramp, cruise + ramp)


def describe(plan: Approach, speed_fraction: float) -> list[str]:
    """The lines that announce the move: each joint's travel, then its time."""
    lines = ["the arm moves to the twin's grip pose:"]
    for name, start, goal, travel in zip(JOINT_NAMES, plan.q_start, plan.q_goal, plan.travel):
        lines.append(
            f"  {name}: {np.rad2deg(start):8.1f} -> {np.rad2deg(goal):8.1f} deg (travel {np.rad2deg(travel):+7.1f} deg)"
        )
    lines.append(f"in {plan.duration:.1f} s, at most {speed_fraction * 100:.0f} % of the joints' speed and acceleration limits")
    return lines


def confirm_approach(plan: Approach, config: StartConfig, stdin: TextIO | None = None, stderr: TextIO | None = None) -> None:
    """Announces the move on ``stderr`` and, if ``config.ask``, waits for Enter on ``stdin``.

    Raises:
        ApproachRefused: The input ended (no one to confirm) or the answer was not Enter.
    """
    stdin = stdin if stdin is not None else sys.stdin
    stderr = stderr if stderr is not None else sys.stderr
    for line in describe(plan, config.speed_fraction):
        print(line, file=stderr)
    if not config.ask:
        print("moving without asking (--approach)", file=stderr, flush=True)
        return
    print("press Enter to move the arm (Ctrl-C to stop)", file=stderr, flush=True)
    answer = stdin.readline()
    if not answer:
        raise ApproachRefused(
            "the input ended before anyone pressed Enter, which is not a confirmation: the arm was not "
            "moved; press Enter on a terminal, or give --approach to move without asking."
        )
    if answer.strip().lower() not in ("", "y", "yes"):
        raise ApproachRefused(f"the answer {answer.strip()!r} is not Enter: the arm was not moved.")


def run_approach(arm: Arm, plan: Approach, dt: float, clock: Clock | None = None) -> None:
    """Sends the plan's targets every ``dt`` [s], then the goal until the arm settles.

    Raises:
        ApproachRefused: The arm did not settle at the goal within :data:`SETTLE_TIME`.
    """
    pacer = Pacer(dt, clock)
    steps = int(np.ceil(plan.duration / dt))
    for k in range(1, steps + 1):
        arm.send_targets(plan.position(k * dt))
        pacer.wait()
    for _ in range(max(1, round(SETTLE_TIME / dt))):
        off = np.abs(arm.read_state().position - plan.q_goal)
        if np.all(off <= SETTLED):
            return
        arm.send_targets(plan.q_goal)
        pacer.wait()
    i = int(np.argmax(off))
    raise ApproachRefused(
        f"the arm did not reach the grip pose within {SETTLE_TIME:g} s: {JOINT_NAMES[i]} is "
        f"{np.rad2deg(off[i]):.1f} deg off; it was stopped."
    )


def approach_grip_pose(
    arm: Arm,
    q_goal: np.ndarray,
    config: StartConfig,
    dt: float,
    confirm: Callable[[Approach, StartConfig], None] = confirm_approach,
    clock: Clock | None = None,
) -> Approach:
    """The safe start: plans from the arm's reading, confirms, moves; returns the plan.

    An arm already at the grip pose (every joint within :data:`AT_GOAL`) is not moved and
    nothing is asked.

    Raises:
        ApproachRefused: Refused by the plan or the person, or not settled.
    """
    plan = plan_approach(arm.read_state().position, q_goal, config.speed_fraction)
    if plan.is_needed:
        confirm(plan, config)
        run_approach(arm, plan, dt, clock)
    return plan
