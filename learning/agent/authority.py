"""How sure the learner is of the goal, as the robot's authority to lead (arbitration).

The confidence is read off the goal posterior of the latest reward map (Eq. 5's ``P(F | s)``,
the same for ``evl`` and ``bayes``, so both get the same arbitration and only their reward
differs): ``1 - spread / spread_prior``, the share of the prior's spread (its RMS distance
from its mean [m]) the evidence has taken away. Before any episode it is 0, so the robot
follows and the partner leads; it rises as the posterior narrows. No constant is chosen:
the prior's own spread is the scale.
"""

from __future__ import annotations

import numpy as np

from learning.errors import UnknownNameError
from learning.evl.grid import StateGrid
from learning.evl.reward import RewardMap

# What --arbitration takes: off (the robot always leads: the paper's and today's) or
# confidence (the follower blended in by the learner's confidence and the partner's push).
ARBITRATION_MODES: tuple[str, ...] = ("off", "confidence")


def check_arbitration(mode: str) -> str:
    """Returns ``mode`` if it is one of :data:`ARBITRATION_MODES`, else raises UnknownNameError."""
    if mode not in ARBITRATION_MODES:
        raise UnknownNameError("arbitration", mode, ARBITRATION_MODES)
    return mode


def distribution_spread(grid: StateGrid, distribution: np.ndarray) -> float:
    """The RMS distance [m] of a distribution over ``grid``'s cells (summing to 1) from its mean."""
    p = np.asarray(distribution, dtype=float)
    p = p / p.sum()
    xx, yy = np.meshgrid(grid.x_centers, grid.y_centers, indexing="ij")
    mx, my = float((p * xx).sum()), float((p * yy).sum())
    return float(np.sqrt((p * ((xx - mx) ** 2 + (yy - my) ** 2)).sum()))


def goal_confidence(reward: RewardMap) -> float:
    """The learner's confidence in [0, 1]: ``1 - spread(posterior) / spread(prior)``."""
    prior = distribution_spread(reward.grid, reward.prior)
    posterior = distribution_spread(reward.grid, reward.posterior)
    return float(np.clip(1.0 - posterior / prior, 0.0, 1.0)) if prior > 0 else 0.0
