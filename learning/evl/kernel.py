"""The Gaussian-process prior covariance of SMBI on the grid (Eq. 3), in Kronecker form.

The paper's kernel (Eq. 3) is ``K(d_x, d_y) = exp(-Gamma/2 * sum_c (d_x^c - d_y^c)^2)``
with ``Gamma`` the trajectory length, which ties a squared distance [m^2] to a step
count. We read ``Gamma`` as the kernel's precision ``1 / l^2`` with a length scale
``l`` [m] that is a parameter of its own, and add a signal variance ``sigma^2`` and a
jitter ``epsilon`` on each 1-D factor::

    K = sigma^2 * (K_x + epsilon I) kron (K_y + epsilon I),
    K_x[i, k] = exp(-(x_i - x_k)^2 / (2 l^2)),   K_y likewise.

The 2-D squared-exponential kernel on a regular grid is exactly the Kronecker product
of the 1-D ones, so ``K @ vec(G) = vec(K_x G K_y)`` for a grid array ``G`` in C order:
two (n x n) matrix products instead of one (n^2 x n^2) product. With the 1-D
eigendecompositions ``K_x = Q_x diag(l_x) Q_x^T`` (likewise y), a square root of ``K``
is ``L = (Q_x kron Q_y) diag(sigma sqrt(l_x kron l_y))``, applied as
``L @ vec(U) = vec(Q_x (S * U) Q_y^T)``: SMBI's Newton steps work in the whitened
coordinates ``u`` of ``g = m + L u``, where the prior is ``N(0, I)``. Eigenmodes with a
negligible variance (``rank_tol``) are left out of ``L``, which shrinks the matrix
products: the smooth kernel has few modes above round-off.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from learning.errors import InvalidParameterError
from learning.evl.grid import StateGrid


def gaussian_kernel_1d(points: np.ndarray, length_scale: float) -> np.ndarray:
    """The squared-exponential kernel matrix exp(-(p_i - p_k)^2 / (2 l^2)).

    Args:
        points: 1-D coordinates, shape (n,) [m].
        length_scale: Kernel length scale ``l`` [m].

    Returns:
        Symmetric matrix of shape (n, n) with ones on the diagonal.
    """
    diff = points[:, None] - points[None, :]
    return np.exp(-0.5 * (diff / length_scale) ** 2)


@dataclasses.dataclass(frozen=True)
class KroneckerKernel:
    """``sigma^2 (K_x + eps I) kron (K_y + eps I)`` acting on grid arrays.

    Attributes:
        kx: The jittered 1-D kernel along x, shape (nx, nx).
        ky: The jittered 1-D kernel along y, shape (ny, ny).
        variance: Signal variance ``sigma^2`` of the latent goal function [-].
        rank_tol: The square root ``L`` keeps the eigenmodes of ``K`` whose variance is
            at least ``rank_tol`` times the largest; the rest (prior standard deviation
            below ``sqrt(rank_tol)`` of the largest) are round-off. 0 keeps all.
    """

    kx: np.ndarray
    ky: np.ndarray
    variance: float
    rank_tol: float = 1e-12
    _eigen: tuple[np.ndarray, np.ndarray, np.ndarray] = dataclasses.field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        lx, qx = np.linalg.eigh(self.kx)
        ly, qy = np.linalg.eigh(self.ky)
        # Round-off can leave the smallest eigenvalues of a PSD kernel a hair below 0.
        variances = self.variance * np.outer(np.maximum(lx, 0.0), np.maximum(ly, 0.0))
        keep = variances >= self.rank_tol * variances.max()
        rows = np.flatnonzero(keep.any(axis=1))
        cols = np.flatnonzero(keep.any(axis=0))
        scale = np.where(keep, np.sqrt(variances), 0.0)[np.ix_(rows, cols)]
        object.__setattr__(self, "_eigen", (qx[:, rows], qy[:, cols], scale))

    @classmethod
    def on_grid(
        cls,
        grid: StateGrid,
        length_scale: float,
        variance: float = 1.0,
        jitter: float = 0.0,
        rank_tol: float = 1e-12,
    ) -> KroneckerKernel:
        """The kernel over a grid's cell centres.

        Args:
            grid: The state grid.
            length_scale: Length scale ``l`` [m]; the paper's ``Gamma`` is ``1 / l^2``.
            variance: Signal variance ``sigma^2`` [-].
            jitter: ``epsilon`` added to each 1-D kernel's diagonal [-]. SMBI never
                inverts ``K``, so it needs none; a dense reference solve may.
            rank_tol: See the class attribute.
        """
        for name, value in (("length_scale", length_scale), ("variance", variance)):
            if not (np.isfinite(value) and value > 0):
                raise InvalidParameterError(f"Kernel {name} must be finite and > 0; got {value!r}.")
        for name, value in (("jitter", jitter), ("rank_tol", rank_tol)):
            if not (np.isfinite(value) and 0 <= value < 1):
                raise InvalidParameterError(f"Kernel {name} must be in [0, 1); got {value!r}.")
        kx = gaussian_kernel_1d(grid.x_centers, length_scale) + jitter * np.eye(grid.shape[0])
        ky = gaussian_kernel_1d(grid.y_centers, length_scale) + jitter * np.eye(grid.shape[1])
        return cls(kx=kx, ky=ky, variance=float(variance), rank_tol=float(rank_tol))

    @property
    def shape(self) -> tuple[int, int]:
        """The grid shape (nx, ny) the kernel acts on."""
        return (self.kx.shape[0], self.ky.shape[0])

    def matvec(self, values: np.ndarray) -> np.ndarray:
        """``K @ vec(values)`` for a grid array of shape (nx, ny), returned as (nx, ny)."""
        return self.variance * (self.kx @ values @ self.ky)

    @property
    def whitened_shape(self) -> tuple[int, int]:
        """Shape (rx, ry) of the whitened coordinates: the kept eigenmodes along x and y."""
        return self._eigen[2].shape

    def sqrt_matvec(self, whitened: np.ndarray) -> np.ndarray:
        """``L @ vec(whitened)`` with ``L L^T = K``: (rx, ry) in, (nx, ny) out."""
        qx, qy, scale = self._eigen
        return qx @ (scale * whitened) @ qy.T

    def sqrt_rmatvec(self, values: np.ndarray) -> np.ndarray:
        """``L^T @ vec(values)``: (nx, ny) in, (rx, ry) out."""
        qx, qy, scale = self._eigen
        return scale * (qx.T @ values @ qy)

    def sqrt_gram_diagonal(self, weights: np.ndarray) -> np.ndarray:
        """The diagonal of ``L^T diag(vec(weights)) L`` for (nx, ny) weights, as (rx, ry)."""
        qx, qy, scale = self._eigen
        return scale**2 * ((qx**2).T @ weights @ qy**2)

    def diagonal(self) -> np.ndarray:
        """The diagonal of ``K`` as a grid array of shape (nx, ny)."""
        return self.variance * np.outer(np.diag(self.kx), np.diag(self.ky))

    def dense(self) -> np.ndarray:
        """The full (nx*ny, nx*ny) matrix in C order; for small grids and tests only."""
        return self.variance * np.kron(self.kx, self.ky)
