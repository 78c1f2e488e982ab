"""The reward the robot learns from: a map over ball positions, swapped between episodes.

:class:`RewardMapEnv` wraps a :class:`twin.BoardEnv`; the reward of a step is the
current map at the ball's position in the board frame. EVL's maps (Eq. 10) span several
hundred units and change range from one update to the next, so :func:`unit_range`
rescales each to [0, 1] (0 at its minimum, 1 at its peak, logarithmically in between) before PPO sees it: the
ordering of states, and so the goal, is the map's, and the step size PPO needs stays
the same as the map evolves. :func:`eq10_range` is the alternative that keeps Eq. 10's
shape (a linear rescale); :data:`REWARD_SHAPES` names both.

Falling off the board (open board) gives :data:`FALL_PENALTY` for that step and ends
the episode, forfeiting all later rewards, each >= 0: falling is never worth it.

The ``fixed`` method's pretraining reward, :func:`start_reward`, is a Gaussian of the
distance to the ball's start (the pivots' midpoint), also in (0, 1].
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from learning.errors import InvalidParameterError, UnknownNameError
from learning.evl.reward import RewardMap

StateReward = Callable[[np.ndarray], np.ndarray]  # (N, 2) [m] -> (N,)

FALL_PENALTY = -1.0  # Reward of the step the ball leaves the board; every other is in [0, 1].
START_REWARD_WIDTH = 0.05  # [m] standard deviation of the pretraining reward's Gaussian.
UNIT_RANGE_SCALE = 1.0  # [reward units] where unit_range's log compression sets in.

# The ball position (x, y) [m] leads the flat observation (twin.gym_env.OBS_KEYS).
_BALL = slice(0, 2)


def eq10_range(reward: RewardMap) -> RewardMap:
    """``reward`` as Eq. 10 shapes it, moved and scaled to [0, 1]: ``(V - V_min) / (V_max - V_min)``.

    One constant offset and scale per map, so the shape is Eq. 10's: flat at the floor
    (``-eta``, 0 here) where there is no evidence and rising only where there is, so the
    size of the positive region (EVL's larger than the posterior's) is what a climbing
    learner meets. The floor is moved to 0 so that every on-board step stays >= 0 and
    falling is never worth it. A flat map becomes all zeros.
    """
    low, high = float(reward.values.min()), float(reward.values.max())
    if not high - low > 0:
        return dataclasses.replace(reward, values=np.zeros_like(reward.values))
    return dataclasses.replace(reward, values=(reward.values - low) / (high - low))


def unit_range(reward: RewardMap, scale: float = UNIT_RANGE_SCALE) -> RewardMap:
    """``reward`` rescaled to [0, 1], logarithmically; a flat map becomes all zeros.

    ``log1p((V - V_min) / scale) / log1p((V_max - V_min) / scale)``: the order of the states
    (so the goal) is the map's, but its slope survives. A linear min-max rescale of an EVL
    map, which is a few hundred units high over a few cm and near -eta elsewhere, left
    99 % of the board below 0.1 on the open board: almost no gradient toward the goal.
    With ``scale`` = 1 (reward units), places without evidence map to 0, places of
    average evidence (V ~ 0) to about 0.4, the goal to 1.
    """
    low, high = float(reward.values.min()), float(reward.values.max())
    span = high - low
    if not span > 0:
        return dataclasses.replace(reward, values=np.zeros_like(reward.values))
    values = np.log1p((reward.values - low) / scale) / np.log1p(span / scale)
    return dataclasses.replace(reward, values=values)


# How the learner sees a reward map: today's log rescale, or Eq. 10's own shape.
REWARD_SHAPES: dict[str, Callable[[RewardMap], RewardMap]] = {"log": unit_range, "eq10": eq10_range}


def shape_reward(reward: RewardMap, shape: str) -> RewardMap:
    """``reward`` rescaled to [0, 1] the way ``shape`` (one of :data:`REWARD_SHAPES`) says."""
    return REWARD_SHAPES[check_reward_shape(shape)](reward)


def check_reward_shape(shape: str) -> str:
    """Returns ``shape`` if it is one of :data:`REWARD_SHAPES`, else raises UnknownNameError."""
    if shape not in REWARD_SHAPES:
        raise UnknownNameError("reward shape", shape, REWARD_SHAPES)
    return shape


@dataclasses.dataclass(frozen=True)
class StartReward:
    """``exp(-|s - start|^2 / (2 width^2))``: closeness of the ball to where it starts.

    Attributes:
        start: The ball's start (x, y) [m] in the board frame.
        width: Standard deviation of the Gaussian [m].
    """

    start: tuple[float, float]
    width: float = START_REWARD_WIDTH

    def __post_init__(self) -> None:
        if not (np.isfinite(self.width) and self.width > 0):
            raise InvalidParameterError(f"width must be finite and > 0 [m]; got {self.width!r}.")

    def __call__(self, states: np.ndarray) -> np.ndarray:
        d2 = np.sum((np.asarray(states, dtype=float) - self.start) ** 2, axis=-1)
        return np.exp(-0.5 * d2 / self.width**2)


def start_reward(env: gym.Env, width: float = START_REWARD_WIDTH) -> StartReward:
    """The pretraining reward of the ``fixed`` method on ``env``'s board."""
    start = env.unwrapped.task.info.p_board_ball_start[:2]
    return StartReward((float(start[0]), float(start[1])), width)


class RewardMapEnv(gym.Wrapper):
    """Rewards each step with ``reward(ball position)``; :meth:`set_reward` swaps the map.

    Args:
        env: A :class:`twin.BoardEnv` (possibly wrapped).
        reward: Maps ball positions (N, 2) [m] to rewards (N,), each in [0, 1].
        fall_penalty: Reward of the step the ball falls off the board.
    """

    def __init__(self, env: gym.Env, reward: StateReward, fall_penalty: float = FALL_PENALTY) -> None:
        super().__init__(env)
        self.reward = reward
        self.fall_penalty = float(fall_penalty)

    def set_reward(self, reward: StateReward) -> None:
        """Uses ``reward`` from the next step on."""
        self.reward = reward

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, _, terminated, truncated, info = self.env.step(action)
        if info.get("fell", False):
            reward = self.fall_penalty
        else:
            reward = float(self.reward(obs[None, _BALL].astype(float))[0])
        return obs, reward, terminated, truncated, info
