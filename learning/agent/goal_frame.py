"""The policy sees the ball relative to the goal the reward map points to.

The pretrained ``fixed`` policy brings a ball from anywhere on the board to its start and
holds it there. Shown the ball's position shifted by ``goal - start``, the same network
brings the ball to ``goal`` instead: the board's dynamics do not depend on where on the
board the ball is (away from walls and edges, which the policy sees no differently).
:class:`GoalFrame` makes that shift; a session moves ``goal`` to the peak of each new
reward map (:func:`map_peak`), and PPO keeps learning on the shifted observation. With
the goal at the start the observation is the twin's own, so ``fixed`` (whose goal never
moves) is the pretrained policy unchanged, and ``evl`` and ``bayes`` start from it.

Why: the human gives 5-15 episodes. At Table I's horizon (512) and clip (0.05) PPO makes
about 1.5 small updates per episode, too few to carry a policy trained to hold the start
over to a goal found only a few episodes ago; the map's peak moves at once.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import gymnasium as gym
import numpy as np

from learning.errors import InvalidParameterError, UnknownNameError
from learning.evl.grid import StateGrid
from learning.evl.reward import RewardMap

# The ball position (x, y) [m] leads the flat observation (twin.gym_env.OBS_KEYS).
BALL_COLUMNS = slice(0, 2)


def map_peak(reward: RewardMap) -> np.ndarray:
    """The ball position (x, y) [m] of the map's highest cell, in the board frame."""
    return grid_peak(reward.grid, reward.values)


def grid_peak(grid: StateGrid, values: np.ndarray) -> np.ndarray:
    """The ball position (x, y) [m] of the highest of ``values`` (shape ``grid.shape``)."""
    i, j = np.unravel_index(int(np.argmax(values)), np.shape(values))
    return np.array([grid.x_centers[i], grid.y_centers[j]])


def climbed_peak(grid: StateGrid, values: np.ndarray, goal: Sequence[float], step: float) -> np.ndarray:
    """The ball position (x, y) [m] of the highest of ``values`` within ``step`` [m] of ``goal``.

    Repeated after each map, the held point climbs the map by at most ``step``: up a smooth
    value gradient to the peak, or to the top of the hill it stands on, so the map's shape,
    not only its argmax, decides where the robot holds the ball. Where no cell's centre lies
    within ``step`` the point stays at ``goal``.
    """
    goal = _point(goal, "goal")
    xx, yy = np.meshgrid(grid.x_centers, grid.y_centers, indexing="ij")
    near = np.hypot(xx - goal[0], yy - goal[1]) <= step
    if not near.any():
        return goal
    return grid_peak(grid, np.where(near, values, -np.inf))


def check_goal_step(goal_step: float | None, goal_frame: bool) -> None:
    """Raises InvalidParameterError unless ``goal_step`` is None or a finite length > 0 [m]
    of a session with the goal frame (the step moves the frame's goal)."""
    if goal_step is None:
        return
    if isinstance(goal_step, bool) or not isinstance(goal_step, (int, float)) or not 0 < goal_step < math.inf:
        raise InvalidParameterError(
            f"goal_step must be None (the goal jumps to the map's peak) or a length > 0 [m]; got {goal_step!r}."
        )
    if not goal_frame:
        raise InvalidParameterError(
            "goal_step moves the goal frame's goal; it needs goal_frame True (drop --no-goal-frame)."
        )


# Where a climbing goal starts from after each map: where the frame's goal was, or where the
# partner left the ball (the latest episode's mean position, Eq. 11).
CLIMB_ORIGINS: tuple[str, ...] = ("goal", "ball")


def check_climb_from(origin: str, goal_step: float | None) -> str:
    """Returns ``origin`` if it is one of :data:`CLIMB_ORIGINS` and, unless ``"goal"``, the
    goal climbs (``goal_step`` given); else raises."""
    if origin not in CLIMB_ORIGINS:
        raise UnknownNameError("climb origin", origin, CLIMB_ORIGINS)
    if origin != "goal" and goal_step is None:
        raise InvalidParameterError(
            f"climb_from {origin!r} says where a climbing goal starts; it needs goal_step (--goal-step M)."
        )
    return origin


class GoalFrame(gym.ObservationWrapper):
    """Shifts the ball position the policy sees so that ``goal`` looks like ``start``.

    Args:
        env: A :class:`twin.BoardEnv` (possibly wrapped) with the flat observation.
        start: Where the policy was trained to hold the ball (x, y) [m], board frame.
        goal: Where it should hold it now (x, y) [m]; default ``start``.
    """

    def __init__(
        self, env: gym.Env, start: Sequence[float], goal: Sequence[float] | None = None
    ) -> None:
        super().__init__(env)
        self.start = _point(start, "start")
        self.goal = self.start.copy()
        if goal is not None:
            self.set_goal(goal)

    def set_goal(self, goal: Sequence[float]) -> None:
        """Holds the ball at ``goal`` (x, y) [m] from the next observation on."""
        self.goal = _point(goal, "goal")

    def observation(self, observation: np.ndarray) -> np.ndarray:
        shifted = np.array(observation, dtype=np.float32, copy=True)
        shifted[BALL_COLUMNS] -= (self.goal - self.start).astype(np.float32)
        return shifted


def _point(value: Sequence[float], name: str) -> np.ndarray:
    message = f"The {name} must be a finite ball position (x, y) [m]; got {value!r}."
    try:
        point = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(message) from exc
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise InvalidParameterError(message)
    return point


class PartnerGoalFrame(GoalFrame):
    """The ``oracle`` bound: the holder's goal is the partner's intended goal at each step.

    A simulated subject can say where it means the ball to go (its ``intended_goal``, which
    grows specific over the session); holding the ball there is what a learner of the goal
    could at best reach, so its U is the ceiling a learner's share of the gap is read against.

    Args:
        env: As :class:`GoalFrame`'s.
        start: As :class:`GoalFrame`'s.
        intended_goal: The partner's intended goal now (x, y) [m], board frame.
    """

    def __init__(
        self, env: gym.Env, start: Sequence[float], intended_goal: Callable[[], Sequence[float]]
    ) -> None:
        super().__init__(env, start)
        self.intended_goal = intended_goal

    def observation(self, observation: np.ndarray) -> np.ndarray:
        self.set_goal(self.intended_goal())
        return super().observation(observation)


def partner_intended_goal(env: gym.Env) -> Callable[[], np.ndarray]:
    """The intended goal of the partner on ``env``'s task, as :class:`PartnerGoalFrame` asks it.

    Raises:
        InvalidParameterError: The partner cannot tell its goal (a person, a scripted partner).
    """
    human = getattr(getattr(env.unwrapped, "task", None), "human", None)
    if getattr(human, "intended_goal", None) is None:
        raise InvalidParameterError(
            f"The oracle holds the ball at the partner's intended goal, and the partner "
            f"({type(human).__name__}) tells none; it needs a simulated subject (twin.humans.make_subject)."
        )
    return lambda: human.intended_goal
