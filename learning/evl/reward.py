"""The evolving reward of EVL (Eq. 10) and the reward map the policy learns from.

``V(s) = alpha P(F | s) - eta + sum_m beta_m H_m(s)`` (method ``"evl"``), or
``V(s) = alpha P(F | s) - eta`` (method ``"bayes"``, the SMBI-only baseline).

Normalisation: ``P(F | s)`` (:attr:`GoalPosterior.distribution`) and every ``H_m``
(:mod:`learning.evl.features`) sum to 1 over the grid; in Eq. 10 each enters as its
probability per reference cell, ``n_cells / reference_cells`` times the cell's mass,
with ``reference_cells = 64 * 64``. So the reward does not change with the grid's
resolution, and with the paper's Table I weights a uniform distribution is worth
``(alpha + sum beta) / 4096 = 10.01``, just above ``eta = 10``: the "evl" reward is
about 0 where the goal evidence is at its board average, positive where it is
concentrated (up to a few hundred at a goal held for a whole episode) and ``-eta``
where there is none. The "bayes" reward is positive where ``P(F | s)`` is more than
``eta / alpha * 4096 = 4.1`` times its board average.

Looking a reward up interpolates the cell-centre values bilinearly.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from learning.errors import InvalidParameterError, UnknownNameError
from learning.evl.features import FEATURE_NAMES
from learning.evl.grid import StateGrid, as_states

# The study's methods and whether each learns a reward: "evl" (Eq. 10), "bayes" (Eq. 10
# without H1-H4, the SMBI-only baseline), "fixed" (the pretrained policy, learning nothing)
# and "oracle" (the pretrained policy held at the partner's intended goal, which only a
# simulated subject can tell: the ceiling, as fixed is the floor).
LEARNS_REWARD: dict[str, bool] = {"evl": True, "bayes": True, "fixed": False, "oracle": False}
# What a study runs unless told: the paper's three (the oracle is a bound asked for by name).
METHODS: tuple[str, ...] = ("evl", "bayes", "fixed")
ALL_METHODS: tuple[str, ...] = tuple(LEARNS_REWARD)
REWARD_METHODS: tuple[str, ...] = tuple(m for m, learns in LEARNS_REWARD.items() if learns)


def check_method(method: str, *, learning: bool = False) -> str:
    """Returns ``method`` if it is one of :data:`ALL_METHODS` (with ``learning``, of
    :data:`REWARD_METHODS`, those that learn a reward), else raises UnknownNameError."""
    valid = REWARD_METHODS if learning else ALL_METHODS
    if method not in valid:
        raise UnknownNameError("reward method" if learning else "method", method, valid)
    return method


def learns_reward(method: str) -> bool:
    """Whether ``method`` (one of :data:`ALL_METHODS`) learns a reward."""
    return LEARNS_REWARD[check_method(method)]


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The weights of Eq. 10; the defaults are the paper's Table I.

    Attributes:
        alpha: Weight of the SMBI posterior ``P(F | s)`` [-].
        betas: Weights of H1, H2, H3, H4 [-].
        eta: Offset that sets the size of the positive reward region [-].
        reference_cells: Number of cells at which a distribution's cell mass is used
            as is; other grids scale it by ``n_cells / reference_cells``.
    """

    alpha: float = 1e4
    betas: tuple[float, float, float, float] = (1e3, 1e4, 1e4, 1e4)
    eta: float = 10.0
    reference_cells: int = 64 * 64

    def __post_init__(self) -> None:
        if len(self.betas) != len(FEATURE_NAMES):
            raise InvalidParameterError(
                f"betas needs one weight per feature {FEATURE_NAMES}; got {self.betas!r}."
            )
        values = (self.alpha, self.eta, *self.betas)
        if not all(np.isfinite(v) for v in values) or self.reference_cells < 1:
            raise InvalidParameterError(
                f"Reward weights must be finite and reference_cells >= 1; got {self!r}."
            )


def evolving_reward(
    posterior: np.ndarray,
    features: Mapping[str, np.ndarray],
    weights: RewardWeights = RewardWeights(),
    method: str = "evl",
) -> np.ndarray:
    """Eq. 10 on the grid.

    Args:
        posterior: ``P(F | s)``, shape (nx, ny), summing to 1.
        features: H1-H4 by name, each (nx, ny) summing to 1; ignored by "bayes".
        weights: The weights of Eq. 10.
        method: "evl" or "bayes".

    Returns:
        The reward at each cell centre, shape (nx, ny).
    """
    check_method(method, learning=True)
    scale = posterior.size / weights.reference_cells
    values = weights.alpha * scale * posterior - weights.eta
    if method == "evl":
        missing = [name for name in FEATURE_NAMES if name not in features]
        if missing:
            raise InvalidParameterError(
                f"The evl reward needs features {FEATURE_NAMES}; missing {missing}."
            )
        for beta, name in zip(weights.betas, FEATURE_NAMES):
            values = values + beta * scale * features[name]
    return values


@dataclasses.dataclass(frozen=True)
class RewardMap:
    """A reward over the board, with the distributions it was built from.

    Call it with ball states (N, 2) [m] to get the rewards (N,).

    Attributes:
        grid: The state grid.
        values: The reward at each cell centre, shape ``grid.shape``.
        method: "evl" or "bayes".
        prior: ``P(F)``, shape ``grid.shape``, summing to 1.
        posterior: ``P(F | s)``, shape ``grid.shape``, summing to 1.
        features: H1-H4 by name, each summing to 1; empty for "bayes".
        episodes: Number of episodes the reward has learned from (0: the prior).
    """

    grid: StateGrid
    values: np.ndarray
    method: str
    prior: np.ndarray
    posterior: np.ndarray
    features: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    episodes: int = 0

    def __post_init__(self) -> None:
        check_method(self.method, learning=True)
        maps = (("values", self.values), ("prior", self.prior), ("posterior", self.posterior))
        for name, array in maps:
            if np.shape(array) != self.grid.shape:
                raise InvalidParameterError(
                    f"RewardMap {name} must have the grid's shape {self.grid.shape}; "
                    f"got {np.shape(array)}."
                )

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """Rewards at ball states of shape (N, 2) [m], by bilinear interpolation; shape (N,)."""
        return self.grid.interpolate(self.values, as_states(states, "states", allow_empty=True))
