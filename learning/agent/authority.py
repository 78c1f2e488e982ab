"""How sure the learner is of the goal, as the robot's authority to lead (arbitration).

The confidence is read off the SMBI posterior of the latest map (Eq. 5, the same for ``evl``
and ``bayes``, so both get the same arbitration and only their reward differs): at the
posterior's peak, the cell the robot would lead the ball to, the share of the prior's
variance of the goal function that the evidence has taken away,
``1 - var(g_peak | s) / var(g_peak)`` of the Laplace posterior. Before any episode it is 0,
so the robot follows and the partner leads; it rises as the ball dwells where the posterior
peaks (about 0.8 after 10 s within a centimetre, 0.95 after 40 s) and stays low while the
ball wanders. No constant is chosen: the prior's own variance is the scale.
"""

from __future__ import annotations

import numpy as np

from learning.errors import UnknownNameError
from learning.evl.smbi import GoalPosterior, Smbi

# What --arbitration takes: off (the robot always leads: the paper's and today's) or
# confidence (the follower blended in by the learner's confidence and the partner's push).
ARBITRATION_MODES: tuple[str, ...] = ("off", "confidence")


def check_arbitration(mode: str) -> str:
    """Returns ``mode`` if it is one of :data:`ARBITRATION_MODES`, else raises UnknownNameError."""
    if mode not in ARBITRATION_MODES:
        raise UnknownNameError("arbitration", mode, ARBITRATION_MODES)
    return mode


def goal_confidence(smbi: Smbi, posterior: GoalPosterior) -> float:
    """The learner's confidence in [0, 1]: ``1 - var(g | s) / var(g)`` at the posterior's peak."""
    peak = np.unravel_index(int(np.argmax(posterior.mode)), posterior.mode.shape)
    ratio = smbi.variance(posterior, peak) / smbi.variance(smbi.prior(), peak)  # the kernel's variance is > 0
    return float(np.clip(1.0 - ratio, 0.0, 1.0))
