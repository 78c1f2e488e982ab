"""The robot's learning: what it learns, how it acts, and the study that measures it.

* :mod:`learning.evl`: Evolutionary Value Learning, the robot's evolving reward over the board;
* :mod:`learning.agent`: the policy (PPO, Table I's profiles), the goal frame, the reward
  map as an environment wrapper, the rehearsal with a partner model;
* :mod:`learning.study`: Algorithm 1 (:class:`learning.study.learner.Learner`, the session
  folder, the drivers: a study's session, a live one, the arm's), the experiment, sweeps,
  participant studies, metrics and figures.

This package re-exports EVL's pieces, one per module: :class:`StateGrid` (the grid over the ball's state space),
:class:`KroneckerKernel` (the prior covariance, Eq. 3), :class:`Smbi` (the goal
posterior, Eq. 1-5), :class:`GuidanceFeatures` (H1-H4, Eq. 6-9), :class:`RewardMap` and
:func:`evolving_reward` (Eq. 10) and :class:`EvlModel` (the per-episode update of
Algorithm 1), which is the entry point::

    from learning import EvlModel, StateGrid

    model = EvlModel(StateGrid.from_extent(meta["board_extent"]), method="evl")
    reward = model.update(trajectory, dt)   # trajectory (N, 2) [m], dt [s]
    rewards = reward(states)                # (M, 2) [m] -> (M,)
"""

from learning.errors import (
    ConvergenceError,
    InvalidGridError,
    InvalidParameterError,
    InvalidTrajectoryError,
    LearningError,
    UnknownNameError,
)
from learning.evl.model import EvlModel
from learning.evl.features import FEATURE_NAMES, GuidanceFeatures, spectral_entropy
from learning.evl.grid import StateGrid
from learning.evl.kernel import KroneckerKernel
from learning.evl.reward import METHODS, RewardMap, RewardWeights, evolving_reward
from learning.evl.smbi import GoalPosterior, Smbi

__all__ = [
    "ConvergenceError",
    "EvlModel",
    "FEATURE_NAMES",
    "GoalPosterior",
    "GuidanceFeatures",
    "InvalidGridError",
    "InvalidParameterError",
    "InvalidTrajectoryError",
    "KroneckerKernel",
    "LearningError",
    "METHODS",
    "RewardMap",
    "RewardWeights",
    "Smbi",
    "StateGrid",
    "UnknownNameError",
    "evolving_reward",
    "spectral_entropy",
]
