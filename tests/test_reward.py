"""The evolving reward (Eq. 10), its lookup, and the per-episode EVL update."""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import (
    InvalidParameterError,
    InvalidTrajectoryError,
    UnknownNameError,
)
from learning.evl.model import EvlModel
from learning.evl.features import FEATURE_NAMES
from learning.evl.grid import StateGrid
from learning.evl.reward import RewardMap, RewardWeights, evolving_reward

WALLED = StateGrid((-0.28, 0.28), (-0.18, 0.18), (32, 24))
DT = 0.05


def uniform(grid: StateGrid) -> np.ndarray:
    return np.full(grid.shape, 1.0 / grid.n_cells)


def dwelling_episode(rng: np.random.Generator, place: tuple[float, float]) -> np.ndarray:
    """800 steps: a random walk that keeps returning to ``place``."""
    states = np.empty((800, 2))
    state = np.zeros(2)
    for t in range(800):
        state = state + 0.1 * (np.asarray(place) - state) + rng.normal(0.0, 0.004, 2)
        states[t] = state
    return states


def test_default_weights_are_the_papers_table_one():
    weights = RewardWeights()
    assert weights.alpha == 1e4
    assert weights.betas == (1e3, 1e4, 1e4, 1e4)
    assert weights.eta == 10


@pytest.mark.parametrize("shape", [(64, 64), (32, 24)])
def test_uniform_distributions_are_worth_the_same_on_any_grid(shape):
    grid = StateGrid((-0.28, 0.28), (-0.18, 0.18), shape)
    features = {name: uniform(grid) for name in FEATURE_NAMES}
    values = evolving_reward(uniform(grid), features)
    np.testing.assert_allclose(values, (1e4 + 1e3 + 3e4) / 4096 - 10)


def test_bayes_reward_leaves_the_features_out():
    peaked = np.zeros(WALLED.shape)
    peaked[3, 4] = 1.0
    features = {name: peaked for name in FEATURE_NAMES}
    bayes = evolving_reward(uniform(WALLED), features, method="bayes")
    np.testing.assert_allclose(bayes, 1e4 * (WALLED.n_cells / 4096) / WALLED.n_cells - 10)


def test_an_unknown_method_is_refused_with_the_valid_ones():
    with pytest.raises(UnknownNameError, match="Valid reward methods: bayes, evl"):
        evolving_reward(uniform(WALLED), {}, method="fixed")
    with pytest.raises(UnknownNameError, match="Valid reward methods: bayes, evl"):
        EvlModel(WALLED, method="Bayes")


def test_reward_lookup_is_exact_at_cell_centres_and_bilinear_between():
    x, y = np.meshgrid(WALLED.x_centers, WALLED.y_centers, indexing="ij")
    plane = 3.0 * x - 2.0 * y + 1.0
    reward = RewardMap(WALLED, plane, "bayes", uniform(WALLED), uniform(WALLED))
    centres = np.stack([x.ravel(), y.ravel()], axis=1)
    np.testing.assert_allclose(reward(centres), plane.ravel(), atol=1e-12)
    first = (WALLED.x_centers[0], WALLED.y_centers[0])
    last = (WALLED.x_centers[-1], WALLED.y_centers[-1])
    inner = np.random.default_rng(0).uniform(first, last, (500, 2))
    expected = 3.0 * inner[:, 0] - 2.0 * inner[:, 1] + 1.0
    np.testing.assert_allclose(reward(inner), expected, atol=1e-12)


def test_a_single_states_reward_is_the_batch_lookups_to_the_bit():
    rng = np.random.default_rng(4)
    values = rng.random(WALLED.shape)
    values[0, :] = -0.0  # signed zeros along an edge, as a rescaled map's minimum can be
    edges = [WALLED.x_centers[0], WALLED.x_centers[-1], WALLED.x_range[0], WALLED.x_range[1]]
    states = np.concatenate([
        rng.uniform(-0.35, 0.35, (2000, 2)),  # inside, beyond the centres and off the grid
        np.stack(np.meshgrid(edges, [WALLED.y_centers[0], WALLED.y_centers[-1], 0.0]), axis=-1).reshape(-1, 2),
        np.stack([WALLED.x_centers[:5], WALLED.y_centers[:5]], axis=1),  # exact cell centres
    ])
    batch = WALLED.interpolate(values, states)
    one = np.array([WALLED.interpolate(values, s[None])[0] for s in states])
    assert one.dtype == batch.dtype and one.tobytes() == batch.tobytes()  # signs of zeros too
    assert WALLED.interpolate(values, states[0]).shape == ()


def test_reward_lookup_beyond_the_last_centre_continues_the_edge():
    x, _ = np.meshgrid(WALLED.x_centers, WALLED.y_centers, indexing="ij")
    reward = RewardMap(WALLED, x, "bayes", uniform(WALLED), uniform(WALLED))
    assert reward(np.array([[5.0, 0.0], [-5.0, 0.0]])) == pytest.approx(
        [WALLED.x_centers[-1], WALLED.x_centers[0]]
    )


def test_reward_lookup_refuses_nan_states():
    reward = EvlModel(WALLED).reward
    with pytest.raises(InvalidTrajectoryError, match="NaN or inf"):
        reward(np.array([[0.0, np.nan]]))


def test_the_initial_reward_is_the_prior_and_is_best_at_the_start_position():
    reward = EvlModel(WALLED).reward
    assert reward.episodes == 0
    np.testing.assert_allclose(reward.posterior, reward.prior)
    at_start, at_corner = reward(np.array([[0.0, 0.0], [0.27, 0.17]]))
    assert at_start > 0 > at_corner


@pytest.mark.parametrize("method", ["evl", "bayes"])
def test_the_positive_reward_region_holds_the_place_the_human_dwelt(method):
    rng = np.random.default_rng(1)
    model = EvlModel(WALLED, method=method)
    place = (0.15, -0.08)
    for _ in range(3):
        reward = model.update(dwelling_episode(rng, place), DT)
    at_place, far_away = reward(np.array([place, (-0.25, 0.15)]))
    assert at_place > 0
    assert far_away < 0
    assert reward(np.array([place])) == pytest.approx(reward.values.max(), rel=0.25)


def test_evl_reward_keeps_the_features_and_bayes_does_not():
    rng = np.random.default_rng(2)
    trajectory = dwelling_episode(rng, (0.1, 0.1))
    evl = EvlModel(WALLED, method="evl").update(trajectory, DT)
    bayes = EvlModel(WALLED, method="bayes").update(trajectory, DT)
    assert sorted(evl.features) == sorted(FEATURE_NAMES)
    assert bayes.features == {}
    np.testing.assert_allclose(evl.posterior, bayes.posterior)


def test_memory_keeps_the_newest_episodes_only():
    rng = np.random.default_rng(3)
    model = EvlModel(WALLED, memory=2)
    for _ in range(5):
        model.update(dwelling_episode(rng, (0.0, 0.0)), DT)
    assert model.remembered == 3
    assert model.reward.episodes == 5


def _four_episodes(seed: int) -> list[np.ndarray]:
    """Three episodes at one place, then one at another: the latest misleads."""
    rng = np.random.default_rng(seed)
    return [dwelling_episode(rng, place) for place in [(-0.15, 0.05)] * 3 + [(0.15, -0.05)]]


def test_bayes_by_default_is_the_latest_episodes_posterior_alone():
    episodes = _four_episodes(5)
    bayes, fresh = EvlModel(WALLED, "bayes"), EvlModel(WALLED, "bayes")
    for episode in episodes:
        bayes.update(episode, DT)
    fresh.update(episodes[-1], DT)
    np.testing.assert_allclose(bayes.posterior.mode, fresh.posterior.mode, atol=1e-3)
    np.testing.assert_allclose(bayes.reward.values, fresh.reward.values, rtol=1e-3, atol=1e-3)
    assert bayes.reward.features == {}


def test_evl_by_default_is_that_same_posterior_plus_h1_to_h4_over_the_remembered_history():
    episodes = _four_episodes(5)
    evl, bayes, latest_only = EvlModel(WALLED, "evl"), EvlModel(WALLED, "bayes"), EvlModel(WALLED, "evl", memory=0)
    for episode in episodes:
        for model in (evl, bayes, latest_only):
            model.update(episode, DT)
    np.testing.assert_allclose(evl.posterior.mode, bayes.posterior.mode, atol=1e-3)
    # The features remember: their mass sits mostly where three of the four episodes dwelt.
    x = WALLED.x_centers
    assert evl.reward.features["H2"][x < 0].sum() > 0.6
    # The latest-only ablation's features see the last episode alone.
    assert latest_only.reward.features["H2"][x < 0].sum() < 0.1
    assert not np.allclose(evl.reward.values, bayes.reward.values)


def test_the_full_memory_ablation_learns_the_posterior_from_every_remembered_episode():
    episodes = _four_episodes(5)
    full, latest = EvlModel(WALLED, "bayes", posterior_memory=None), EvlModel(WALLED, "bayes")
    for episode in episodes:
        full.update(episode, DT)
        latest.update(episode, DT)
    # Three episodes at x = -0.15 outweigh the latest at +0.15 in the full-memory posterior.
    def peak_x(model: EvlModel) -> float:
        return float(WALLED.x_centers[np.unravel_index(np.argmax(model.posterior.distribution), WALLED.shape)[0]])

    assert peak_x(full) < 0 < peak_x(latest)


@pytest.mark.parametrize("posterior_memory", [-1, 51])
def test_a_posterior_memory_outside_the_memory_is_refused(posterior_memory):
    with pytest.raises(InvalidParameterError, match="between 0 and memory"):
        EvlModel(WALLED, posterior_memory=posterior_memory)


def test_the_reward_follows_the_goal_when_it_moves():
    rng = np.random.default_rng(4)
    model = EvlModel(WALLED, memory=3)
    for place in [(-0.15, 0.05)] * 2 + [(0.15, -0.05)] * 6:
        reward = model.update(dwelling_episode(rng, place), DT)
    old, new = reward(np.array([(-0.15, 0.05), (0.15, -0.05)]))
    assert new > old
