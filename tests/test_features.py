"""The guidance features H1-H4: distributions over the grid built from trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import InvalidParameterError, InvalidTrajectoryError
from learning.evl.features import (
    FEATURE_NAMES,
    GuidanceFeatures,
    spectral_entropy,
    uniform_density_at_samples,
    windowed_spectral_entropy,
)
from learning.evl.grid import StateGrid

OPEN = StateGrid((-0.25, 0.25), (-0.25, 0.25), (40, 40))
DT = 0.05


def random_walk(
    rng: np.random.Generator, start: tuple[float, float], steps: int, step: float
) -> np.ndarray:
    walk = np.asarray(start) + np.cumsum(rng.normal(0.0, step, (steps, 2)), axis=0)
    return np.clip(walk, -0.25, 0.25)


def mass_near(distribution: np.ndarray, place: tuple[float, float], radius: float = 0.04) -> float:
    dx = OPEN.x_centers[:, None] - place[0]
    dy = OPEN.y_centers[None, :] - place[1]
    return float(distribution[dx**2 + dy**2 <= radius**2].sum())


def test_every_feature_is_a_distribution_over_the_grid():
    rng = np.random.default_rng(0)
    history = [random_walk(rng, (0.05 * k, -0.1), 400, 0.004) for k in range(3)]
    features = GuidanceFeatures(OPEN).compute(history, DT)
    assert sorted(features) == sorted(FEATURE_NAMES)
    for name, values in features.items():
        assert values.shape == OPEN.shape, name
        assert values.min() >= 0, name
        assert values.sum() == pytest.approx(1.0), name


def test_spectral_entropy_is_high_for_white_noise_and_low_for_a_pure_sine():
    t = np.arange(256)
    noise = np.random.default_rng(1).standard_normal((50, 256))
    assert spectral_entropy(noise).mean() > 0.85
    assert spectral_entropy(np.sin(2 * np.pi * 0.0731 * t)) < 0.3


def test_spectral_entropy_of_a_still_window_is_zero():
    assert spectral_entropy(np.full(64, 0.1)) == 0.0


def test_h1_puts_more_mass_where_the_motion_was_irregular():
    rng = np.random.default_rng(2)
    t = np.arange(400) * DT
    # Same place spread, same number of states: a regular sweep versus jitter.
    phase = 2 * np.pi * 0.4 * t
    regular = np.stack([0.12 + 0.02 * np.sin(phase), 0.12 + 0.02 * np.cos(phase)], axis=1)
    irregular = rng.uniform(-0.14, -0.10, (400, 2))
    h1 = GuidanceFeatures(OPEN).compute([np.concatenate([regular, irregular])], DT)["H1"]
    assert mass_near(h1, (-0.12, -0.12)) > 3 * mass_near(h1, (0.12, 0.12))


def test_windowed_entropy_gives_every_state_the_windows_that_hold_it():
    trajectory = np.random.default_rng(3).standard_normal((100, 2))
    per_state = windowed_spectral_entropy(trajectory, window=64, hop=16)
    assert per_state.shape == (100,)
    assert np.all((per_state > 0) & (per_state <= 1))


def test_h2_with_half_a_cell_is_the_plain_histogram():
    states = np.random.default_rng(4).uniform(-0.3, 0.3, (2000, 2))
    expected, _, _ = np.histogram2d(
        states[:, 0], states[:, 1], bins=OPEN.shape, range=(OPEN.x_range, OPEN.y_range)
    )
    for half_width in (None, 0.5 * OPEN.cell_size[0]):
        h2 = GuidanceFeatures(OPEN, state_half_width=half_width).compute([states], DT)["H2"]
        np.testing.assert_allclose(h2, expected / expected.sum(), atol=1e-15)


@pytest.mark.parametrize("offset", [0.0, 0.45, -0.45])
def test_a_wider_box_covers_the_cells_around_the_states_cell_wherever_it_lies(offset):
    hx, hy = OPEN.cell_size
    state = np.array([[OPEN.x_centers[10] + offset * hx, OPEN.y_centers[20] - offset * hy]])
    spread = OPEN.box_sum(state, half_width=1.5 * hx)
    assert spread.sum() == 9
    assert spread[9:12, 19:22].min() == 1


@pytest.mark.parametrize("name", ["H3", "H4"])
def test_pace_and_reaction_favour_the_states_of_calm_usual_motion(name):
    rng = np.random.default_rng(5)
    # As many states each: a slow, soft drift at one place and fast, jerky moves at another.
    calm = random_walk(rng, (-0.12, 0.1), 300, 0.0005)
    jerky = np.clip(rng.normal((0.12, -0.1), 0.05, (300, 2)), -0.25, 0.25)
    feature = GuidanceFeatures(OPEN).compute([calm, jerky], DT)[name]
    assert mass_near(feature, (-0.12, 0.1)) > 3 * mass_near(feature, (0.12, -0.1), radius=0.12)


def test_derivatives_never_span_two_episodes():
    still_here = np.full((50, 2), -0.1)
    still_there = np.full((50, 2), 0.1)
    features = GuidanceFeatures(OPEN).compute([still_here, still_there], DT)
    # Every velocity is 0 (no jump between the episodes), so every state weighs the same.
    np.testing.assert_allclose(features["H3"], features["H2"], atol=1e-15)


def test_binned_derivative_density_is_close_to_the_exact_one():
    samples = np.random.default_rng(7).normal(0, 0.1, (5000, 2))
    exact = uniform_density_at_samples(samples, 0.02, resolution=None)
    binned = uniform_density_at_samples(samples, 0.02, resolution=8)
    assert np.median(np.abs(binned / exact - 1)) < 0.1


def test_a_feature_without_evidence_is_uniform():
    features = GuidanceFeatures(OPEN).compute([np.zeros((1, 2))], DT)
    for name in ("H1", "H3", "H4"):
        np.testing.assert_allclose(features[name], 1.0 / OPEN.n_cells)


def test_states_with_nan_are_refused():
    states = np.zeros((10, 2))
    states[7, 0] = np.inf
    with pytest.raises(InvalidTrajectoryError, match="NaN or inf"):
        GuidanceFeatures(OPEN).compute([states], DT)


def test_an_empty_trajectory_is_refused():
    with pytest.raises(InvalidTrajectoryError, match="empty"):
        GuidanceFeatures(OPEN).compute([np.zeros((0, 2))], DT)


def test_a_box_narrower_than_half_a_cell_is_refused_with_the_minimum():
    with pytest.raises(InvalidParameterError, match="at least half a cell"):
        GuidanceFeatures(OPEN, state_half_width=0.001)


def test_a_sample_time_of_zero_is_refused():
    with pytest.raises(InvalidParameterError, match="dt must be finite and > 0"):
        GuidanceFeatures(OPEN).compute([np.zeros((10, 2))], 0.0)
