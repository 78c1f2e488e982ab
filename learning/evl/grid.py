"""A regular grid over the board's 2-D state space (the ball position).

Every distribution of the learning package (the SMBI prior and posterior, the guidance
features H1-H4, the reward) is an array of shape ``grid.shape`` whose element ``[i, j]``
belongs to the cell centred at ``(grid.x_centers[i], grid.y_centers[j])``. Flattened
arrays are in C order: cell ``(i, j)`` is element ``i * ny + j``.

States outside the grid's ranges are off the board: binning and densities leave them
out; a state on the upper edge of a range belongs to the last cell, as in
:func:`numpy.histogram2d`.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from learning.errors import (
    InvalidGridError,
    InvalidParameterError,
    InvalidTrajectoryError,
)


def as_states(
    states: object,
    name: str = "trajectory",
    allow_empty: bool = False,
    columns: str = "ball x, y [m]",
) -> np.ndarray:
    """Checks and converts a two-column series (ball states by default) to floats (N, 2).

    Args:
        states: One row per control step, e.g. ball positions (x, y) [m].
        name: What the series is, for the error message.
        allow_empty: Whether zero rows are acceptable.
        columns: What the two columns are, for the error message.

    Returns:
        The series as a C-contiguous float64 array of shape (N, 2).

    Raises:
        InvalidTrajectoryError: If the shape is not (N, 2), N is 0 (unless allowed), or
            a value is NaN or infinite.
    """
    array = np.ascontiguousarray(states, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        raise InvalidTrajectoryError(
            f"The {name} must have shape (N, 2) ({columns} per step); got shape {array.shape}."
        )
    if not allow_empty and array.shape[0] == 0:
        raise InvalidTrajectoryError(f"The {name} is empty; it needs at least one step.")
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        raise InvalidTrajectoryError(
            f"The {name} holds {int(bad.sum())} step(s) with NaN or inf, the first at step "
            f"{int(np.flatnonzero(bad)[0])}; every value must be finite."
        )
    return array


@dataclasses.dataclass(frozen=True)
class StateGrid:
    """A regular grid of cells over ``x_range`` x ``y_range``.

    Attributes:
        x_range: (min, max) of the ball's x coordinate [m].
        y_range: (min, max) of the ball's y coordinate [m].
        shape: Number of cells (nx, ny) along x and y.
    """

    x_range: tuple[float, float]
    y_range: tuple[float, float]
    shape: tuple[int, int] = (64, 64)

    def __post_init__(self) -> None:
        shape = tuple(self.shape)
        if len(shape) != 2 or not all(isinstance(n, (int, np.integer)) for n in shape):
            raise InvalidGridError(f"Grid shape must be two integers (nx, ny); got {self.shape!r}.")
        if min(shape) < 1:
            raise InvalidGridError(f"Grid shape must be at least (1, 1) cells; got {shape}.")
        object.__setattr__(self, "shape", (int(shape[0]), int(shape[1])))
        for axis, bounds in (("x", self.x_range), ("y", self.y_range)):
            lo, hi = (float(b) for b in bounds)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise InvalidGridError(
                    f"Grid {axis}_range must be finite (min, max) with min < max [m]; "
                    f"got {bounds!r}."
                )
            object.__setattr__(self, f"{axis}_range", (lo, hi))

    @classmethod
    def from_extent(
        cls, extent: Sequence[Sequence[float]], shape: tuple[int, int] = (64, 64)
    ) -> StateGrid:
        """A grid over a recording's ``board_extent`` ``[[x_min, x_max], [y_min, y_max]]`` [m]."""
        try:
            (x_lo, x_hi), (y_lo, y_hi) = extent
        except (TypeError, ValueError):
            raise InvalidGridError(
                f"A board extent must be [[x_min, x_max], [y_min, y_max]] [m]; got {extent!r}."
            ) from None
        return cls((x_lo, x_hi), (y_lo, y_hi), shape)

    @property
    def n_cells(self) -> int:
        """Number of cells, nx * ny."""
        return self.shape[0] * self.shape[1]

    @property
    def cell_size(self) -> tuple[float, float]:
        """Cell edge lengths (hx, hy) [m]."""
        return (
            (self.x_range[1] - self.x_range[0]) / self.shape[0],
            (self.y_range[1] - self.y_range[0]) / self.shape[1],
        )

    @property
    def cell_area(self) -> float:
        """Area of one cell [m^2]."""
        hx, hy = self.cell_size
        return hx * hy

    @property
    def x_centers(self) -> np.ndarray:
        """Cell centres along x, shape (nx,) [m]."""
        return self.x_range[0] + (np.arange(self.shape[0]) + 0.5) * self.cell_size[0]

    @property
    def y_centers(self) -> np.ndarray:
        """Cell centres along y, shape (ny,) [m]."""
        return self.y_range[0] + (np.arange(self.shape[1]) + 0.5) * self.cell_size[1]

    @property
    def center(self) -> tuple[float, float]:
        """The middle of the grid (x, y) [m]."""
        return (sum(self.x_range) / 2.0, sum(self.y_range) / 2.0)

    def contains(self, states: np.ndarray) -> np.ndarray:
        """Which states (N, 2) lie inside the grid's ranges, edges included; shape (N,)."""
        x, y = states[:, 0], states[:, 1]
        return (
            (x >= self.x_range[0]) & (x <= self.x_range[1])
            & (y >= self.y_range[0]) & (y <= self.y_range[1])
        )

    def _cell_coordinates(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Position in units of cells from the lower edge; the upper edge is nudged inside
        # so it falls in the last cell, as numpy.histogram2d does.
        hx, hy = self.cell_size
        u = np.minimum((states[:, 0] - self.x_range[0]) / hx, np.nextafter(self.shape[0], 0))
        v = np.minimum((states[:, 1] - self.y_range[0]) / hy, np.nextafter(self.shape[1], 0))
        return u, v

    def cell_indices(self, states: np.ndarray) -> np.ndarray:
        """The flat (C-order) index of the cell holding each state (N, 2) [m]; ``n_cells``
        for a state off the grid."""
        u, v = self._cell_coordinates(states)
        flat = u.astype(np.intp) * self.shape[1] + v.astype(np.intp)
        return np.where(self.contains(states), flat, self.n_cells)

    def cell_sums(self, cells: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Sums of ``weights`` (default 1) per cell, for flat indices from :meth:`cell_indices`.

        Returns:
            Array of shape ``grid.shape``; indices ``n_cells`` (off the grid) are left out.
        """
        sums = np.bincount(cells, weights=weights, minlength=self.n_cells + 1)
        return sums[: self.n_cells].astype(float).reshape(self.shape)

    def histogram(self, states: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Sums of ``weights`` (default 1 per state) of the states (N, 2) [m] in each cell.

        States off the grid are left out. Returns an array of shape ``grid.shape``.
        """
        return self.cell_sums(self.cell_indices(states), weights)

    def box_cells(self, half_width: float | tuple[float, float] | None) -> tuple[int, int]:
        """The box half-width in whole cells ``(k_x, k_y)`` that stands for ``half_width``.

        A box of half-width ``k + 1/2`` cells holds the centres of cells ``j - k .. j + k``
        for every state in cell ``j``, wherever in the cell it lies; so the half-width
        [m] is rounded to the nearest ``k + 1/2`` cells (ties up).

        Args:
            half_width: [m], one for both axes or (h_x, h_y), at least half a cell;
                None is half a cell.

        Raises:
            InvalidParameterError: If a half-width is below half a cell or not finite.
        """
        if half_width is None:
            return (0, 0)
        cell = np.array(self.cell_size)
        h = np.broadcast_to(np.asarray(half_width, dtype=float), (2,))
        if not np.all(np.isfinite(h)) or np.any(h < 0.5 * cell * (1 - 1e-9)):
            raise InvalidParameterError(
                f"Box half-width must be at least half a cell "
                f"({0.5 * cell[0]:.4g}, {0.5 * cell[1]:.4g}) [m] so every state reaches a "
                f"cell centre; got ({h[0]:.4g}, {h[1]:.4g})."
            )
        k = np.floor(h / cell + 1e-9).astype(int)
        return (int(k[0]), int(k[1]))

    def box_filter(self, values: np.ndarray, cells: tuple[int, int]) -> np.ndarray:
        """Sums of ``values`` (nx, ny) over the box of ``(k_x, k_y)`` cells around each cell,
        clipped to the grid."""
        out = values
        for axis, k in enumerate(cells):
            if k == 0:
                continue
            n = self.shape[axis]
            padding = [(0, 0), (0, 0)]
            padding[axis] = (1, 0)
            running = np.cumsum(np.pad(out, padding), axis=axis)
            hi = np.minimum(np.arange(n) + k + 1, n)
            lo = np.maximum(np.arange(n) - k, 0)
            out = np.take(running, hi, axis=axis) - np.take(running, lo, axis=axis)
        return out

    def box_sum(
        self,
        states: np.ndarray,
        weights: np.ndarray | None = None,
        half_width: float | tuple[float, float] | None = None,
    ) -> np.ndarray:
        """Uniform-kernel sums at the cell centres: sum_t w_t K(c - s_t).

        ``K`` is the box ``|c_x - x_t| < h_x`` and ``|c_y - y_t| < h_y`` with the
        half-widths rounded to whole cells plus a half (:meth:`box_cells`), so each
        sum is a box filter of the weighted histogram; half a cell gives the histogram.

        Args:
            states: Ball positions, shape (N, 2) [m]; states off the grid are left out.
            weights: One weight per state, shape (N,); default 1.
            half_width: Box half-width [m], one for both axes or (h_x, h_y); at least
                half a cell. None means half a cell: the plain histogram.

        Returns:
            Array of shape ``grid.shape``.
        """
        return self.box_filter(self.histogram(states, weights), self.box_cells(half_width))

    def interpolate(self, values: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of cell-centre ``values`` at ``states``.

        Args:
            values: Array of shape ``grid.shape``.
            states: Query positions, shape (..., 2) [m]; beyond the outermost cell
                centres the edge values continue.

        Returns:
            Array of shape ``states.shape[:-1]``.
        """
        states = np.asarray(states, dtype=float)
        lead = states.shape[:-1]
        flat = states.reshape(-1, 2)
        if len(flat) == 1:  # a step's reward: one state, on Python floats
            return np.array([self._interpolate_one(values, *flat[0].tolist())]).reshape(lead)
        hx, hy = self.cell_size
        nx, ny = self.shape
        u = np.clip((flat[:, 0] - self.x_range[0]) / hx - 0.5, 0.0, nx - 1)
        v = np.clip((flat[:, 1] - self.y_range[0]) / hy - 0.5, 0.0, ny - 1)
        i0 = np.minimum(u.astype(np.intp), max(nx - 2, 0))
        j0 = np.minimum(v.astype(np.intp), max(ny - 2, 0))
        i1 = np.minimum(i0 + 1, nx - 1)
        j1 = np.minimum(j0 + 1, ny - 1)
        tu = u - i0
        tv = v - j0
        out = (
            (1 - tu) * ((1 - tv) * values[i0, j0] + tv * values[i0, j1])
            + tu * ((1 - tv) * values[i1, j0] + tv * values[i1, j1])
        )
        return out.reshape(lead)

    def _interpolate_one(self, values: np.ndarray, x: float, y: float) -> float:
        """:meth:`interpolate` of one state, operation for operation on floats (the same
        IEEE operations; ``_clip`` keeps ``np.clip``'s choice, signed zeros included),
        without the twenty array calls that cost a step's reward on 1-element arrays."""
        hx, hy = self.cell_size
        nx, ny = self.shape
        u = _clip((x - self.x_range[0]) / hx - 0.5, 0.0, float(nx - 1))
        v = _clip((y - self.y_range[0]) / hy - 0.5, 0.0, float(ny - 1))
        i0 = min(int(u), max(nx - 2, 0))  # u >= 0: int() truncates as astype(intp) does
        j0 = min(int(v), max(ny - 2, 0))
        i1 = min(i0 + 1, nx - 1)
        j1 = min(j0 + 1, ny - 1)
        tu = u - i0
        tv = v - j0
        return (1 - tu) * ((1 - tv) * values[i0, j0] + tv * values[i0, j1]) + tu * (
            (1 - tv) * values[i1, j0] + tv * values[i1, j1]
        )


def _clip(a: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float, as NumPy decides it: ``lo`` where ``a`` is below it, then
    ``hi`` where that is above it (so -0.0 stays -0.0 at a bound of 0.0); NaN stays NaN."""
    a = lo if a < lo else a
    return hi if a > hi else a
