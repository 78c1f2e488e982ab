"""SMBI: the Kronecker kernel and the Laplace posterior of the goal function."""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import (
    ConvergenceError,
    InvalidGridError,
    InvalidParameterError,
    InvalidTrajectoryError,
)
from learning.evl.grid import StateGrid
from learning.evl.kernel import KroneckerKernel
from learning.evl.smbi import Smbi

WALLED = StateGrid((-0.28, 0.28), (-0.18, 0.18), (32, 24))
DT = 0.05


def dwelling_trajectory(
    rng: np.random.Generator, place: tuple[float, float], steps: int = 800
) -> np.ndarray:
    """Mostly near ``place``, with a fifth of the steps spread over the board."""
    near = rng.normal(place, 0.015, size=(steps - steps // 5, 2))
    far = rng.uniform((-0.28, -0.18), (0.28, 0.18), size=(steps // 5, 2))
    return np.concatenate([far[: steps // 10], near, far[steps // 10:]])


def dense_laplace_mode(kernel: np.ndarray, mean: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Rasmussen & Williams Alg. 3.1 with dense matrices, for the same Poisson likelihood."""
    offset = np.log(counts.sum()) - np.log(np.exp(mean).sum())
    f = np.zeros_like(mean)
    for _ in range(100):
        w = np.exp(mean + f + offset)
        sqrt_w = np.sqrt(w)
        b = w * f + (counts - w)
        B = np.eye(f.size) + sqrt_w[:, None] * kernel * sqrt_w[None, :]
        a = b - sqrt_w * np.linalg.solve(B, sqrt_w * (kernel @ b))
        f_next = kernel @ a
        if np.max(np.abs(f_next - f)) < 1e-13:
            return mean + f_next
        f = f_next
    raise AssertionError("the dense reference did not converge")


def test_kronecker_matvec_equals_the_dense_kernel_product():
    grid = StateGrid((-0.1, 0.1), (-0.05, 0.05), (7, 5))
    kernel = KroneckerKernel.on_grid(grid, length_scale=0.03, variance=2.0, jitter=1e-3)
    values = np.random.default_rng(0).standard_normal(grid.shape)
    dense_product = kernel.dense() @ values.ravel()
    np.testing.assert_allclose(kernel.matvec(values).ravel(), dense_product, atol=1e-12)


def test_kernel_square_root_reproduces_the_kernel():
    grid = StateGrid((-0.1, 0.1), (-0.05, 0.05), (7, 5))
    kernel = KroneckerKernel.on_grid(grid, length_scale=0.03, variance=2.0, rank_tol=0.0)
    units = np.eye(np.prod(kernel.whitened_shape)).reshape(-1, *kernel.whitened_shape)
    root = np.stack([kernel.sqrt_matvec(u).ravel() for u in units], axis=1)
    np.testing.assert_allclose(root @ root.T, kernel.dense(), atol=1e-12)


def test_fast_posterior_matches_a_dense_laplace_solve():
    grid = StateGrid((-0.28, 0.28), (-0.18, 0.18), (12, 12))
    smbi = Smbi(grid, correlation_time=0.0, tol=1e-12, cg_tol=1e-12)
    states = dwelling_trajectory(np.random.default_rng(1), (0.1, -0.05), steps=300)
    counts = smbi.events(states, DT)
    dx = grid.x_centers[:, None] - grid.x_centers[None, :]
    dy = grid.y_centers[:, None] - grid.y_centers[None, :]
    dense_kernel = np.kron(np.exp(-0.5 * (dx / 0.03) ** 2), np.exp(-0.5 * (dy / 0.03) ** 2))
    width = 0.25 * 0.36
    mean = -0.5 * (grid.x_centers[:, None] ** 2 + grid.y_centers[None, :] ** 2) / width**2
    expected = dense_laplace_mode(dense_kernel, mean.ravel(), counts.ravel())
    np.testing.assert_allclose(smbi.fit(counts).mode.ravel(), expected, atol=1e-6)


def test_newton_increases_the_log_posterior_at_every_step_and_converges():
    smbi = Smbi(WALLED, tol=1e-8)
    posterior = smbi.posterior(dwelling_trajectory(np.random.default_rng(2), (0.1, 0.05)), DT)
    assert np.all(np.diff(posterior.log_posterior) > 0)
    assert 1 <= posterior.iterations < 30


def test_newton_that_runs_out_of_steps_says_how_far_it_got():
    smbi = Smbi(WALLED, max_iter=1, tol=1e-10)
    with pytest.raises(ConvergenceError, match=r"did not converge in 1 steps.*changed g by"):
        smbi.posterior(dwelling_trajectory(np.random.default_rng(3), (0.1, 0.05)), DT)


def test_warm_start_from_the_last_episode_reaches_the_same_mode_in_fewer_steps():
    rng = np.random.default_rng(4)
    smbi = Smbi(WALLED, tol=1e-8)
    memory = sum(smbi.events(dwelling_trajectory(rng, (0.1, 0.05)), DT) for _ in range(10))
    with_one_more = memory + smbi.events(dwelling_trajectory(rng, (0.12, 0.04)), DT)
    cold = smbi.fit(with_one_more)
    warm = smbi.fit(with_one_more, warm_start=smbi.fit(memory))
    np.testing.assert_allclose(warm.mode, cold.mode, atol=1e-5)
    assert warm.iterations < cold.iterations


def test_symmetric_trajectory_gives_a_symmetric_posterior():
    half = dwelling_trajectory(np.random.default_rng(5), (0.12, -0.05), steps=400)
    mirrored = np.concatenate([half, half * (-1.0, 1.0)])
    mode = Smbi(WALLED, tol=1e-10, cg_tol=1e-10).posterior(mirrored, DT).mode
    np.testing.assert_allclose(mode, mode[::-1, :], atol=1e-6)


def test_posterior_mode_lies_where_the_trajectory_dwelt():
    place = (0.15, -0.08)
    posterior = Smbi(WALLED).posterior(dwelling_trajectory(np.random.default_rng(6), place), DT)
    i, j = np.unravel_index(np.argmax(posterior.distribution), WALLED.shape)
    assert abs(WALLED.x_centers[i] - place[0]) < 0.02
    assert abs(WALLED.y_centers[j] - place[1]) < 0.02


def test_posterior_distribution_sums_to_one():
    posterior = Smbi(WALLED).posterior(dwelling_trajectory(np.random.default_rng(7), (0, 0)), DT)
    assert posterior.distribution.sum() == pytest.approx(1.0)
    assert posterior.distribution.min() > 0


def test_prior_is_a_gaussian_around_the_start_position():
    smbi = Smbi(WALLED, prior_center=(0.1, 0.0))
    prior = smbi.fit(np.zeros(WALLED.shape))
    assert prior.iterations == 0
    i, j = np.unravel_index(np.argmax(prior.distribution), WALLED.shape)
    assert abs(WALLED.x_centers[i] - 0.1) <= WALLED.cell_size[0]
    assert abs(WALLED.y_centers[j]) <= WALLED.cell_size[1]


def test_flat_prior_is_uniform():
    prior = Smbi(WALLED, prior_width=np.inf).prior()
    np.testing.assert_allclose(prior.distribution, 1.0 / WALLED.n_cells)


def test_each_state_counts_one_event_per_correlation_time():
    smbi = Smbi(WALLED, correlation_time=0.5)
    states = np.zeros((200, 2))
    assert smbi.events(states, DT).sum() == pytest.approx(200 * DT / 0.5)
    assert smbi.events(states, dt=2.0).sum() == pytest.approx(200)


def test_states_with_nan_are_refused_with_the_step_that_has_them():
    states = np.zeros((10, 2))
    states[3, 1] = np.nan
    with pytest.raises(InvalidTrajectoryError, match="the first at step 3"):
        Smbi(WALLED).posterior(states, DT)


def test_an_empty_trajectory_is_refused():
    with pytest.raises(InvalidTrajectoryError, match="empty"):
        Smbi(WALLED).posterior(np.zeros((0, 2)), DT)


def test_a_trajectory_of_the_wrong_shape_is_refused():
    with pytest.raises(InvalidTrajectoryError, match=r"shape \(N, 2\)"):
        Smbi(WALLED).posterior(np.zeros((10, 3)), DT)


@pytest.mark.parametrize("shape", [(0, 64), (64, 0), (0, 0)])
def test_a_grid_of_size_zero_is_refused(shape):
    with pytest.raises(InvalidGridError, match=r"at least \(1, 1\) cells"):
        StateGrid((-0.25, 0.25), (-0.25, 0.25), shape)


def test_a_grid_with_an_empty_range_is_refused():
    with pytest.raises(InvalidGridError, match="min < max"):
        StateGrid((0.25, -0.25), (-0.25, 0.25))


@pytest.mark.parametrize(
    "kwargs",
    [{"length_scale": 0.0}, {"variance": -1.0}, {"correlation_time": -1.0}, {"max_iter": 0}],
)
def test_invalid_smbi_parameters_are_refused(kwargs):
    with pytest.raises(InvalidParameterError):
        Smbi(WALLED, **kwargs)
