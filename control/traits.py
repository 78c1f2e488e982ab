"""What makes one simulated subject differ from another.

Each trait is drawn uniformly from its range in :data:`TRAIT_RANGES`, the ranges the
behaviour tests of ``tests/test_subject.py`` calibrated (docs/subject.md records what
they produce).
"""

from __future__ import annotations

import dataclasses

import numpy as np

_DEG = np.pi / 180.0

# name: (low, high), in the unit of the attribute (see Traits).
TRAIT_RANGES: dict[str, tuple[float, float]] = {
    "reaction_delay": (0.10, 0.30),
    "natural_frequency": (0.9, 1.3),
    "damping_ratio": (0.8, 1.1),
    "hand_gain": (6.0, 10.0),
    "push_time": (0.5, 1.0),
    "max_tilt": (5.0 * _DEG, 8.0 * _DEG),
    "effort_limit": (0.6, 0.9),
    "noise_std": (0.02, 0.05),
    "alarm_horizon": (0.4, 0.7),
    "correction_gain": (2.0, 3.0),
    "yield_strain": (5.0 * _DEG, 8.0 * _DEG),
    "patience": (0.8, 1.6),
    "yield_share": (0.2, 0.4),
    "stop_dwell": (2.5, 4.0),
    "stop_radius": (0.02, 0.035),
    "try_time": (1.5, 3.0),
    "reaim_period": (6.0, 10.0),
    "preference_x": (0.2, 0.8),
    "preference_y": (0.2, 0.8),
    "preference_width": (0.05, 0.09),
    "wall_margin": (0.025, 0.05),
    "edge_margin": (0.05, 0.09),
    "familiarity_weight": (0.1, 0.2),
    "temperature_half": (20.0, 40.0),
    # The general goal's candidate places, the detours that can mislead, costly yielding.
    "candidate_count": (2.0, 4.0),
    "rival_appeal": (0.6, 0.85),
    "trial_share": (0.2, 0.4),
    "trial_time": (12.0, 24.0),
    "retreat_share": (0.3, 0.7),
    "retreat_time": (8.0, 16.0),
    "yield_hold": (2.0, 4.0),
}


@dataclasses.dataclass(frozen=True)
class Traits:
    """One subject's traits; :meth:`draw` draws them from :data:`TRAIT_RANGES`.

    Attributes:
        reaction_delay: Perception-to-action delay [s].
        natural_frequency: Of the subject's PD law on the ball [rad/s].
        damping_ratio: Of that PD law.
        hand_gain: Rate command per radian between the wanted and the felt hand angle
            [1/rad] (proprioception: no delay).
        push_time: How fast the subject learns to push harder when the board lags its
            hand, as it does when a partner resists [s].
        max_tilt: Largest tilt the subject asks for in normal steering [rad].
        effort_limit: Largest |command| per axis in normal steering (saturation).
        noise_std: Motor noise, stationary std per axis [command units].
        alarm_horizon: Time-to-wall below which the subject corrects fast [s]; doubled
            for an open edge.
        correction_gain: Factor on the hand gain during a fast correction.
        yield_strain: Mismatch between its hand and the board that the subject tolerates
            [rad]; the mismatch is what a person feels of a partner who holds the board
            elsewhere.
        patience: How long it tolerates more than that before yielding [s].
        yield_share: Share of its own drive it keeps while yielding.
        stop_dwell: How long the ball must stay near a place for the subject to stop [s].
        stop_radius: How near is near, for stopping [m].
        try_time: How long the ball must stay at a target before the subject tries the
            next one drawn from its belief [s].
        reaim_period: Longest time the subject keeps a target it does not reach [s].
        preference_x: The favourite place's x as a fraction of the region's width.
        preference_y: Its y as a fraction of the region's depth.
        preference_width: Reach of the preference [m].
        wall_margin: Comfort margin from walls [m].
        edge_margin: Comfort margin from open edges [m].
        familiarity_weight: See :class:`control.belief.BeliefParameters`.
        temperature_half: See :class:`control.belief.BeliefParameters` [s].
        candidate_count: The general goal holds ``int(candidate_count)`` (2 or 3)
            candidate places: the favourite and the rivals (see
            :class:`control.goal.Comfort`).
        rival_appeal: How much a rival place appeals, a share of the favourite's.
        trial_share: Chance that an episode starts by trying a candidate place the
            subject's belief does not point at.
        trial_time: How long such a trial keeps the subject at that place [s].
        retreat_share: Chance that a scare (a fast correction at a wall or an open edge)
            sends the subject to its refuge, a safe but unpreferred candidate place.
        retreat_time: How long it stays there after the scare [s].
        yield_hold: How long a yield lasts before the subject pushes for its own goal
            again [s]: holding the ball where it does not want it keeps costing effort.
    """

    reaction_delay: float
    natural_frequency: float
    damping_ratio: float
    hand_gain: float
    push_time: float
    max_tilt: float
    effort_limit: float
    noise_std: float
    alarm_horizon: float
    correction_gain: float
    yield_strain: float
    patience: float
    yield_share: float
    stop_dwell: float
    stop_radius: float
    try_time: float
    reaim_period: float
    preference_x: float
    preference_y: float
    preference_width: float
    wall_margin: float
    edge_margin: float
    familiarity_weight: float
    temperature_half: float
    candidate_count: float
    rival_appeal: float
    trial_share: float
    trial_time: float
    retreat_share: float
    retreat_time: float
    yield_hold: float

    @classmethod
    def draw(cls, random: np.random.Generator) -> Traits:
        """One subject's traits, each uniform in its range, in the order of the table."""
        return cls(**{name: float(random.uniform(lo, hi)) for name, (lo, hi) in TRAIT_RANGES.items()})
