"""State-based Multivariate Bayesian Inference (SMBI, Eq. 1-5): the goal posterior.

The latent goal function ``g`` (the paper's ``F``) lives on the cells of a
:class:`~learning.evl.grid.StateGrid`. Readings of the paper's equations:

* Prior (Eq. 2, 3): ``g ~ N(m, K)`` with the Kronecker Gaussian kernel of
  :mod:`learning.evl.kernel` (Eq. 3's ``Gamma`` read as the precision ``1 / l^2``). The
  mean ``m(s) = -|s - c|^2 / (2 w^2)`` makes the prior goal distribution ``P(F)`` the
  2-D Gaussian of section IV-A, centred on the start position ``c`` with width ``w``
  (``w = inf`` gives a flat prior).
* Likelihood (Eq. 4): the visited states are a log-Gaussian Cox process. Cell ``i``
  holds ``n_i`` events, Poisson with intensity ``lambda_i = E exp(g_i) / sum_k exp(m_k)``,
  where ``E = sum_i n_i``; so ``g = m`` predicts all ``E`` events and ``g - m`` is the
  log ratio of the observed to the prior visiting intensity. Successive states of a
  trajectory are not independent, so each recorded state counts as
  ``min(1, dt / correlation_time)`` events: a trajectory adds one event per
  correlation time, whatever its sample time.
* Posterior (Eq. 5): the Laplace approximation ``N(g_hat, (K^-1 + W)^-1)`` at the mode
  ``g_hat`` of ``Psi(g) = log p(n | g) - 1/2 (g - m)^T K^-1 (g - m)``, found by Newton's
  method in the whitened coordinates ``u`` of ``g = m + L u`` (``L L^T = K``, from the
  1-D eigendecompositions), where ``Psi(u) = log p(n | m + L u) - |u|^2 / 2`` and the
  Hessian is ``I + L^T W L`` with ``W = diag(lambda)`` (``log p`` drops the constant
  ``-sum_i log n_i!``). Each Newton system is solved by Jacobi-preconditioned conjugate
  gradients with Kronecker matrix-vector products (never a dense ``n^2 x n^2`` matrix)
  to a relative residual ``cg_tol`` only: truncated Newton, whose every CG iterate is an
  ascent direction. A step-halving line search makes ``Psi`` increase at every step;
  Newton stops when a step changes ``g`` by at most ``tol * (1 + max|g|)``. (The
  ``B = I + W^1/2 K W^1/2`` form of Rasmussen & Williams, Alg. 3.1, solves for the new
  point rather than the step, so an inexact solve there is not an ascent direction.)
* ``P(F | s)`` as a distribution over states: the posterior-mode intensity
  ``exp(g_hat)`` normalised to sum to 1 over the grid; :attr:`GoalPosterior.distribution`.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from learning.errors import ConvergenceError, InvalidParameterError
from learning.evl.grid import StateGrid, as_states
from learning.evl.kernel import KroneckerKernel


def normalized_exp(log_values: np.ndarray) -> np.ndarray:
    """``exp(log_values)`` scaled to sum to 1, computed without overflow."""
    p = np.exp(log_values - np.max(log_values))
    return p / p.sum()


@dataclasses.dataclass(frozen=True)
class GoalPosterior:
    """The Laplace posterior of the goal function (or the prior, before any data).

    Attributes:
        mode: Latent goal function at the posterior mode ``g_hat``, shape (nx, ny) [-].
        prior_mean: The prior mean ``m``, shape (nx, ny) [-].
        whitened: ``u`` with ``g_hat = m + L u`` (``L L^T = K``), shape
            ``kernel.whitened_shape``; it warm-starts the next fit.
        log_posterior: ``Psi`` at the start and after each Newton step.
        events: Total number of events ``E`` the posterior saw.
    """

    mode: np.ndarray
    prior_mean: np.ndarray
    whitened: np.ndarray
    log_posterior: tuple[float, ...]
    events: float

    @property
    def iterations(self) -> int:
        """Number of Newton steps taken."""
        return len(self.log_posterior) - 1

    @property
    def distribution(self) -> np.ndarray:
        """``P(F | s)``: ``exp(g_hat)`` normalised to sum to 1 over the grid."""
        return normalized_exp(self.mode)

    @property
    def prior_distribution(self) -> np.ndarray:
        """``P(F)``: ``exp(m)`` normalised to sum to 1 over the grid."""
        return normalized_exp(self.prior_mean)


def conjugate_gradients(
    apply: Callable[[np.ndarray], np.ndarray],
    rhs: np.ndarray,
    inverse_diagonal: np.ndarray,
    tol: float,
    max_iter: int,
) -> np.ndarray:
    """Solves ``A x = rhs`` for symmetric positive definite ``A`` with Jacobi-preconditioned CG.

    Args:
        apply: ``x -> A x`` on arrays shaped like ``rhs``.
        rhs: Right-hand side.
        inverse_diagonal: ``1 / diag(A)``, shaped like ``rhs``.
        tol: Relative residual ``|r| / |rhs|`` to reach.
        max_iter: Iterations allowed.

    Raises:
        ConvergenceError: If the residual is above ``tol`` after ``max_iter`` iterations.
    """
    x = np.zeros_like(rhs)
    r = rhs.copy()
    target = tol * np.linalg.norm(rhs)
    z = inverse_diagonal * r
    p = z.copy()
    rz = np.vdot(r, z)
    for _ in range(max_iter):
        if np.linalg.norm(r) <= target:
            return x
        ap = apply(p)
        step = rz / np.vdot(p, ap)
        x += step * p
        r -= step * ap
        z = inverse_diagonal * r
        rz_next = np.vdot(r, z)
        p = z + (rz_next / rz) * p
        rz = rz_next
    residual = np.linalg.norm(r) / max(np.linalg.norm(rhs), np.finfo(float).tiny)
    if residual <= tol:
        return x
    raise ConvergenceError(
        f"Conjugate gradients reached relative residual {residual:.3g} after {max_iter} "
        f"iterations; the tolerance is {tol:.3g}. Raise cg_max_iter or cg_tol."
    )


def intensity_offset(prior_mean: np.ndarray, events: float) -> float:
    """``log E - log sum_k exp(m_k)``: the Poisson intensity is ``exp(g + offset)`` (Eq. 4),
    so that ``g = m`` predicts all ``E`` events."""
    return float(np.log(events) - (np.max(prior_mean) + np.log(np.sum(np.exp(prior_mean - np.max(prior_mean))))))


def whitened_hessian(
    kernel: KroneckerKernel, intensity: np.ndarray
) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray]:
    """``x -> (I + L^T W L) x`` with ``W = diag(intensity)``, the negative Hessian of ``Psi`` in
    the whitened coordinates, and the inverse of its diagonal (the CG preconditioner)."""

    def apply(x: np.ndarray) -> np.ndarray:
        return x + kernel.sqrt_rmatvec(intensity * kernel.sqrt_matvec(x))

    return apply, 1.0 / (1.0 + kernel.sqrt_gram_diagonal(intensity))


class Smbi:
    """The SMBI goal model on a grid: prior, event binning and Laplace posterior.

    Args:
        grid: The state grid.
        length_scale: Kernel length scale ``l`` [m] (Eq. 3 with ``Gamma = 1 / l^2``).
        variance: Prior variance ``sigma^2`` of the latent goal function [-].
        jitter: Added to each 1-D kernel's diagonal [-]; SMBI never inverts ``K``, so
            it needs none.
        rank_tol: Eigenmodes of ``K`` with a variance below ``rank_tol`` times the
            largest are left out (see :class:`~learning.evl.kernel.KroneckerKernel`).
        prior_center: Centre ``c`` (x, y) of the prior goal distribution [m]; None is
            the grid centre.
        prior_width: Width ``w`` of the prior goal distribution [m]; None is a quarter
            of the grid's shorter side, ``inf`` a flat prior.
        correlation_time: Time over which successive states count as one event [s];
            0 makes every state one event.
        tol: Newton stops when a step changes ``g`` by at most ``tol * (1 + max|g|)``.
        max_iter: Newton steps allowed before :class:`ConvergenceError`.
        cg_tol: Relative residual of each Newton system's conjugate-gradient solve.
        cg_max_iter: Conjugate-gradient iterations allowed per Newton step.
    """

    def __init__(
        self,
        grid: StateGrid,
        length_scale: float = 0.03,
        variance: float = 1.0,
        jitter: float = 0.0,
        rank_tol: float = 1e-12,
        prior_center: tuple[float, float] | None = None,
        prior_width: float | None = None,
        correlation_time: float = 1.0,
        tol: float = 1e-4,
        max_iter: int = 50,
        cg_tol: float = 0.1,
        cg_max_iter: int = 2000,
    ) -> None:
        self.grid = grid
        self.kernel = KroneckerKernel.on_grid(grid, length_scale, variance, jitter, rank_tol)
        center = grid.center if prior_center is None else tuple(float(c) for c in prior_center)
        width = 0.25 * min(
            grid.x_range[1] - grid.x_range[0], grid.y_range[1] - grid.y_range[0]
        ) if prior_width is None else float(prior_width)
        if len(center) != 2 or not np.all(np.isfinite(center)):
            raise InvalidParameterError(
                f"prior_center must be a finite (x, y) [m]; got {prior_center!r}."
            )
        if not width > 0:
            raise InvalidParameterError(
                f"prior_width must be > 0 [m] (inf: flat prior); got {prior_width!r}."
            )
        if not (np.isfinite(correlation_time) and correlation_time >= 0):
            raise InvalidParameterError(
                f"correlation_time must be finite and >= 0 [s]; got {correlation_time!r}."
            )
        for name, value in (("tol", tol), ("cg_tol", cg_tol)):
            if not value > 0:
                raise InvalidParameterError(f"{name} must be > 0; got {value!r}.")
        for name, value in (("max_iter", max_iter), ("cg_max_iter", cg_max_iter)):
            if int(value) < 1:
                raise InvalidParameterError(f"{name} must be at least 1; got {value!r}.")
        self.prior_center = center
        self.prior_width = width
        self.correlation_time = float(correlation_time)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.cg_tol = float(cg_tol)
        self.cg_max_iter = int(cg_max_iter)
        dx = grid.x_centers[:, None] - center[0]
        dy = grid.y_centers[None, :] - center[1]
        self.prior_mean = -0.5 * (dx**2 + dy**2) / width**2

    def prior(self) -> GoalPosterior:
        """The prior as a posterior that has seen no events (the reward before episode 1)."""
        zeros = np.zeros(self.kernel.whitened_shape)
        return GoalPosterior(self.prior_mean, self.prior_mean, zeros, (0.0,), 0.0)

    def variance(self, posterior: GoalPosterior, cell: tuple[int, int]) -> float:
        """The Laplace posterior's variance of the goal function at ``cell`` (i, j) [-].

        ``e^T L (I + L^T W L)^-1 L^T e`` with ``W`` the posterior-mode intensity: how much
        uncertainty about ``g`` at that cell the events left; ``K_ii`` (the prior's) before
        any event. Solved by conjugate gradients to a relative residual of 1e-8.
        """
        i, j = (int(c) for c in cell)
        if not (0 <= i < self.grid.shape[0] and 0 <= j < self.grid.shape[1]):
            raise InvalidParameterError(f"The cell must lie in the grid {self.grid.shape}; got {cell!r}.")
        unit = np.zeros(self.grid.shape)
        unit[i, j] = 1.0
        row = self.kernel.sqrt_rmatvec(unit)
        if posterior.events == 0:
            return float(np.vdot(row, row))
        w = np.exp(posterior.mode + intensity_offset(posterior.prior_mean, posterior.events))
        apply, inverse_diagonal = whitened_hessian(self.kernel, w)
        solved = conjugate_gradients(apply, row, inverse_diagonal, 1e-8, self.cg_max_iter)
        return float(np.vdot(row, solved))

    def events_per_state(self, dt: float) -> float:
        """How many Poisson events one recorded state counts as, for sample time ``dt`` [s]."""
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidParameterError(f"Sample time dt must be finite and > 0 [s]; got {dt!r}.")
        if self.correlation_time == 0:
            return 1.0
        return min(1.0, dt / self.correlation_time)

    def events(self, states: np.ndarray, dt: float) -> np.ndarray:
        """Event counts per cell of one trajectory (N, 2) [m] sampled every ``dt`` [s]."""
        states = as_states(states)
        return self.grid.histogram(states) * self.events_per_state(dt)

    def posterior(
        self, states: np.ndarray, dt: float, warm_start: GoalPosterior | None = None
    ) -> GoalPosterior:
        """The posterior given one trajectory (N, 2) [m] sampled every ``dt`` [s]."""
        return self.fit(self.events(states, dt), warm_start)

    def fit(self, counts: np.ndarray, warm_start: GoalPosterior | None = None) -> GoalPosterior:
        """The Laplace posterior given event counts per cell.

        Args:
            counts: Non-negative (weighted) event counts, shape ``grid.shape``.
            warm_start: A previous posterior on the same grid to start Newton from.

        Raises:
            ConvergenceError: If Newton (or a conjugate-gradient solve) does not
                converge within its iteration limit.
        """
        counts = np.asarray(counts, dtype=float)
        if counts.shape != self.grid.shape or not np.all(np.isfinite(counts)) or counts.min() < 0:
            raise InvalidParameterError(
                f"Event counts must be finite, >= 0 and of the grid's shape {self.grid.shape}; "
                f"got shape {counts.shape}."
            )
        total = float(counts.sum())
        if total == 0:
            return self.prior()
        m = self.prior_mean
        offset = intensity_offset(m, total)
        kernel = self.kernel

        def log_posterior(u: np.ndarray, f: np.ndarray) -> float:
            eta = m + f + offset
            return float(np.vdot(counts, eta) - np.exp(eta).sum() - 0.5 * np.vdot(u, u))

        if warm_start is not None and warm_start.whitened.shape == kernel.whitened_shape:
            u = warm_start.whitened.copy()
            f = kernel.sqrt_matvec(u)
        else:
            u = np.zeros(kernel.whitened_shape)
            f = np.zeros(self.grid.shape)
        psi = log_posterior(u, f)
        trace = [psi]
        change = np.inf
        for _ in range(self.max_iter):
            w = np.exp(m + f + offset)
            grad = kernel.sqrt_rmatvec(counts - w) - u
            # Truncated Newton: every CG iterate is an ascent direction of the quadratic
            # model, and the tolerance is relative to the gradient, so loose solves
            # still converge (linearly, at about cg_tol per step) at a fraction of the cost.
            apply, inverse_diagonal = whitened_hessian(kernel, w)
            u_step = conjugate_gradients(apply, grad, inverse_diagonal, self.cg_tol, self.cg_max_iter)
            f_step = kernel.sqrt_matvec(u_step)
            step = 1.0
            # Halve the Newton step until Psi increases; Psi is concave, so a small
            # enough step along an ascent direction succeeds unless the mode is reached.
            while True:
                psi_next = log_posterior(u + step * u_step, f + step * f_step)
                if psi_next > psi:
                    break
                step *= 0.5
                if step < 2.0**-30:
                    step = 0.0
                    break
            largest = float(np.max(np.abs(f_step)))
            change = step * largest
            scale = 1.0 + float(np.max(np.abs(m + f)))
            if step == 0.0:
                if largest <= np.sqrt(self.tol) * scale:
                    break  # No ascent left above round-off: the mode is reached.
                raise ConvergenceError(
                    f"The Newton line search found no ascent although the step changes g by "
                    f"{largest:.3g}; the tolerance is {self.tol:.3g}. Lower cg_tol "
                    f"(now {self.cg_tol:.3g})."
                )
            u = u + step * u_step
            f = f + step * f_step
            psi = psi_next
            trace.append(psi)
            if change <= self.tol * scale:
                break
        else:
            raise ConvergenceError(
                f"Newton did not converge in {self.max_iter} steps: the last step changed g by "
                f"{change:.3g}, the tolerance is {self.tol:.3g} (relative). Raise max_iter."
            )
        return GoalPosterior(m + f, m, u, tuple(trace), total)
