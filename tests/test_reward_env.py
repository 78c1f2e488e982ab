"""The reward PPO sees keeps the EVL map's order and its slope."""

from __future__ import annotations

import numpy as np

from learning.evl.grid import StateGrid
from learning.evl.reward import RewardMap
from learning.agent.reward_env import unit_range


def reward_map(values: np.ndarray) -> RewardMap:
    grid = StateGrid((-0.25, 0.25), (-0.25, 0.25), shape=values.shape)
    flat = np.full(values.shape, 1.0 / values.size)
    return RewardMap(grid=grid, values=values, method="evl", prior=flat, posterior=flat)


def test_the_rescaled_reward_spans_zero_to_one_and_keeps_the_order_of_places():
    values = np.array([[-10.0, 0.0], [50.0, 500.0]])
    scaled = unit_range(reward_map(values)).values
    assert scaled.min() == 0.0 and scaled.max() == 1.0
    assert np.array_equal(np.argsort(scaled, axis=None), np.argsort(values, axis=None))


def test_places_of_average_evidence_keep_a_slope_toward_the_goal():
    # An EVL map: -eta without evidence, ~0 at average evidence, hundreds at the goal.
    scaled = unit_range(reward_map(np.array([[-10.0, 0.0], [0.0, 500.0]]))).values
    assert 0.3 < scaled[0, 1] < 0.5  # a linear rescale would leave 0.02 here


def test_a_flat_map_gives_no_reward_anywhere():
    assert not unit_range(reward_map(np.full((3, 3), 7.0))).values.any()
