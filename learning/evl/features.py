"""The human guidance features H1-H4 of EVL (Eq. 6-9) as distributions over the grid.

Each feature ``H_m`` is a non-negative array of shape ``grid.shape`` that sums to 1
over the grid, built from the trajectory history (the current episode and the
remembered ones) in the same way::

    H_m(c) = sum_t w_m(t) K(c - s_t) / sum_c' sum_t w_m(t) K(c' - s_t),

a uniform-kernel density of the visited states ``s_t`` weighted by a per-state
statistic ``w_m(t)``, evaluated at the cell centres ``c``. ``K`` is the box of
half-width ``state_half_width`` rounded to whole cells plus a half
(:meth:`StateGrid.box_sum`), so each feature is a box filter of a weighted histogram.
A feature with no evidence (every weight 0) is the uniform distribution. Readings of
the paper's equations:

* H1, spectral entropy (Eq. 6): a window of ``window`` states slides over each episode
  by ``hop`` states. For each window and component ``d_i`` (x, y): remove the mean,
  taper with a Hann window (so a pure tone does not leak over the spectrum), take the
  power spectrum ``|X_k|^2`` by the real FFT without the DC bin, normalise it to a
  distribution ``P_k`` and take ``-sum_k P_k log2 P_k / log2(number of bins)`` in [0, 1]
  (0 for a still window, standard deviation at most ``still_std``). The window's value
  is the product over components (Eq. 10's ``H_m(s) = prod_i H_m(d_i)``); ``w_1(t)`` is
  the mean over the windows that hold state ``t``.
* H2, visiting frequency (Eq. 7): ``w_2(t) = 1``: the uniform-kernel density of the
  visited states; with half a cell as half-width, the normalised histogram.
* H3, pace (Eq. 8): ``v_t = (s_t - s_{t-1}) / tau``. The pace distribution is the
  uniform-kernel density of the history's ``v`` (half-width ``pace_half_width``) per
  component, multiplied over components (Eq. 10); ``w_3(t)`` is that density at the
  state's own ``v_t`` (a binned estimate, ``density_resolution`` bins per half-width).
  States visited at the human's usual (most frequent) pace weigh most; with a ball that
  rests near the goal that is the slow pace the paper asks for.
* H4, reaction (Eq. 9): the same with ``a_t = (s_{t+1} - 2 s_t + s_{t-1}) / tau^2``,
  placed at the middle state ``s_t`` of the second difference, half-width
  ``reaction_half_width``.

Derivatives and windows never span two episodes. The product kernel of the state
density (``K(s) = prod_i K(d_i)``) keeps a joint distribution: a product of marginals
would put mass on combinations of x and y never visited.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping, Sequence

import numpy as np

from learning.errors import InvalidParameterError
from learning.evl.grid import StateGrid, as_states

FEATURE_NAMES: tuple[str, ...] = ("H1", "H2", "H3", "H4")
FEATURE_LABELS: Mapping[str, str] = {
    "H1": "H1 spectral entropy",
    "H2": "H2 visiting frequency",
    "H3": "H3 pace",
    "H4": "H4 reaction",
}


def to_distribution(values: np.ndarray) -> np.ndarray:
    """Non-negative ``values`` scaled to sum to 1; the uniform distribution if all are 0."""
    total = float(values.sum())
    if total <= 0:
        return np.full(values.shape, 1.0 / values.size)
    return values / total


def spectral_entropy(signal: np.ndarray, still_std: float = 1e-6) -> np.ndarray:
    """Normalised spectral entropy [0, 1] along the last axis (Eq. 6 for one window).

    Args:
        signal: Samples along the last axis, at least 4 of them.
        still_std: A window whose standard deviation is at most this (in the
            signal's unit) is still: it has no spectrum, and entropy 0.

    Returns:
        One value per leading index: 1 for a flat (white) power spectrum, near 0 for
        a pure tone; 0 for a still window.
    """
    n = signal.shape[-1]
    if n < 4:
        raise InvalidParameterError(f"Spectral entropy needs at least 4 samples; got {n}.")
    centred = signal - signal.mean(axis=-1, keepdims=True)
    power = np.abs(np.fft.rfft(centred * np.hanning(n), axis=-1)[..., 1:]) ** 2
    total = power.sum(axis=-1, keepdims=True)
    # Removing the mean of a constant leaves round-off, not motion.
    moving = centred.std(axis=-1) > still_std
    p = np.divide(power, total, out=np.zeros_like(power), where=total > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log2(p), 0.0)
    entropy = -terms.sum(axis=-1) / np.log2(power.shape[-1])
    return np.where(moving, entropy, 0.0)


def windowed_spectral_entropy(
    trajectory: np.ndarray, window: int, hop: int, still_std: float = 1e-6
) -> np.ndarray:
    """Per-state H1 weight: the mean, over the windows holding the state, of the
    product over components of each window's spectral entropy.

    Args:
        trajectory: States of one episode, shape (N, 2).
        window: Samples per window; a shorter episode is one window.
        hop: Samples between the starts of successive windows.
        still_std: Standard deviation [m] at or below which a window is still.

    Returns:
        Shape (N,); zeros for an episode shorter than 4 states.
    """
    n = trajectory.shape[0]
    if n < 4:
        return np.zeros(n)
    window = min(window, n)
    starts = np.arange(0, n - window + 1, hop)
    if starts[-1] != n - window:
        starts = np.append(starts, n - window)  # The tail gets a window of its own.
    segments = trajectory[starts[:, None] + np.arange(window)]  # (n_windows, window, 2)
    per_window = np.prod(spectral_entropy(np.swapaxes(segments, 1, 2), still_std), axis=-1)
    total = np.zeros(n + 1)
    count = np.zeros(n + 1)
    np.add.at(total, starts, per_window)
    np.add.at(total, starts + window, -per_window)
    np.add.at(count, starts, 1.0)
    np.add.at(count, starts + window, -1.0)
    return np.cumsum(total)[:n] / np.cumsum(count)[:n]


def uniform_density_at_samples(
    samples: np.ndarray, half_width: float, resolution: int | None = 8
) -> np.ndarray:
    """Eq. 8/9's uniform-kernel density of the samples, evaluated at each sample.

    Per component ``c``: ``#{k : |x_kc - x_tc| <= h} / (N 2h)``; the result is the
    product over components.

    Args:
        samples: Shape (N, d).
        half_width: Kernel half-width ``h``, in the samples' unit.
        resolution: Count on bins of width ``h / resolution`` and evaluate at the
            sample's bin centre (a binned kernel density: the box is exact to within
            half a bin, at O(N) cost); None counts exactly, by sorting. Samples too
            spread out for a binning of at most ``4 N`` bins are counted exactly too.

    Returns:
        Shape (N,), in the samples' unit to the power -d.
    """
    n, dims = samples.shape
    density = np.ones(n)
    if resolution is not None:
        # The box seen from a bin centre: 2 R - 1 whole bins and half of each edge bin.
        taps = np.ones(2 * resolution + 1)
        taps[[0, -1]] = 0.5
    for c in range(dims):
        x = samples[:, c]
        span = float(x.max() - x.min()) if n else 0.0
        if resolution is not None and span * resolution / half_width < 4 * n:
            # Truncation is floor here: the offsets from the minimum are >= 0.
            bins = ((x - x.min()) * (resolution / half_width)).astype(np.intp)
            in_box = np.convolve(np.bincount(bins), taps)[resolution:]
            inside = in_box[bins]
        else:
            order = np.argsort(x)
            ranked = x[order]
            inside = np.empty(n, dtype=np.intp)
            inside[order] = np.searchsorted(ranked, ranked + half_width, side="right") - (
                np.searchsorted(ranked, ranked - half_width, side="left")
            )
        density *= inside / (n * 2.0 * half_width)
    return density


@dataclasses.dataclass(frozen=True)
class EpisodeEvidence:
    """What one episode contributes to the features; computed once per episode.

    Attributes:
        visits: Box-kernel sums of the episode's states, shape ``grid.shape`` (H2).
        entropy: Box-kernel sums weighted by the windowed spectral entropy (H1).
        velocities: First differences over the sample time, (N-1, 2) [m/s].
        velocity_cells: Cells (:meth:`StateGrid.cell_indices`) of the states the
            velocities belong to, (N-1,).
        accelerations: Second differences over the sample time squared, (N-2, 2) [m/s^2].
        acceleration_cells: Cells of the states the accelerations belong to, (N-2,).
    """

    visits: np.ndarray
    entropy: np.ndarray
    velocities: np.ndarray
    velocity_cells: np.ndarray
    accelerations: np.ndarray
    acceleration_cells: np.ndarray


@dataclasses.dataclass(frozen=True)
class GuidanceFeatures:
    """Computes H1-H4 over a grid from trajectories.

    Attributes:
        grid: The state grid the features live on.
        state_half_width: Half-width of the box kernel over states [m], rounded to
            whole cells plus a half; None is half a cell (a histogram).
        window: Samples per spectral-entropy window (H1).
        hop: Samples between successive spectral-entropy windows (H1).
        pace_half_width: Half-width of the uniform kernel over velocities [m/s] (H3).
        reaction_half_width: Half-width of the uniform kernel over accelerations
            [m/s^2] (H4).
        density_resolution: Bins per half-width of the binned pace and reaction
            densities; None counts exactly (slower).
        still_std: A spectral window whose standard deviation is at most this [m]
            is still, with entropy 0 (H1).
    """

    grid: StateGrid
    state_half_width: float | None = 0.015
    window: int = 64
    hop: int = 16
    pace_half_width: float = 0.02
    reaction_half_width: float = 0.2
    density_resolution: int | None = 8
    still_std: float = 1e-6

    def __post_init__(self) -> None:
        if self.window < 4 or self.hop < 1:
            raise InvalidParameterError(
                f"window must be >= 4 samples and hop >= 1; "
                f"got window={self.window}, hop={self.hop}."
            )
        for name in ("pace_half_width", "reaction_half_width"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InvalidParameterError(f"{name} must be finite and > 0; got {value!r}.")
        if not (np.isfinite(self.still_std) and self.still_std >= 0):
            raise InvalidParameterError(
                f"still_std must be finite and >= 0 [m]; got {self.still_std!r}."
            )
        if self.density_resolution is not None and self.density_resolution < 1:
            raise InvalidParameterError(
                f"density_resolution must be >= 1 bins per half-width or None (exact); "
                f"got {self.density_resolution!r}."
            )
        # Fails early, with the valid range, if the state half-width is below half a cell.
        self.grid.box_cells(self.state_half_width)

    def evidence(self, trajectory: np.ndarray, dt: float) -> EpisodeEvidence:
        """Summarises one episode (N, 2) [m] sampled every ``dt`` [s]."""
        states = as_states(trajectory)
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidParameterError(f"Sample time dt must be finite and > 0 [s]; got {dt!r}.")
        cells = self.grid.cell_indices(states)
        entropy = windowed_spectral_entropy(states, self.window, self.hop, self.still_std)
        # H1 and H2 of an episode are fixed once it is over: keep them as histograms.
        return EpisodeEvidence(
            visits=self.grid.cell_sums(cells),
            entropy=self.grid.cell_sums(cells, entropy),
            velocities=np.diff(states, axis=0) / dt,
            velocity_cells=cells[1:],
            accelerations=np.diff(states, n=2, axis=0) / dt**2,
            acceleration_cells=cells[1:-1],
        )

    def _box_distribution(self, histogram: np.ndarray) -> np.ndarray:
        box = self.grid.box_cells(self.state_half_width)
        return to_distribution(self.grid.box_filter(histogram, box))

    def _derivative_feature(
        self, derivatives: list[np.ndarray], cells: list[np.ndarray], half_width: float
    ) -> np.ndarray:
        pooled = np.concatenate(derivatives)
        if pooled.shape[0] == 0:
            return to_distribution(np.zeros(self.grid.shape))
        weights = uniform_density_at_samples(pooled, half_width, self.density_resolution)
        return self._box_distribution(self.grid.cell_sums(np.concatenate(cells), weights))

    def distributions(self, history: Sequence[EpisodeEvidence]) -> dict[str, np.ndarray]:
        """H1-H4 from the evidence of the remembered episodes, each summing to 1."""
        if not history:
            uniform = to_distribution(np.zeros(self.grid.shape))
            return {name: uniform.copy() for name in FEATURE_NAMES}
        return {
            "H1": self._box_distribution(sum(e.entropy for e in history)),
            "H2": self._box_distribution(sum(e.visits for e in history)),
            "H3": self._derivative_feature(
                [e.velocities for e in history],
                [e.velocity_cells for e in history],
                self.pace_half_width,
            ),
            "H4": self._derivative_feature(
                [e.accelerations for e in history],
                [e.acceleration_cells for e in history],
                self.reaction_half_width,
            ),
        }

    def compute(self, trajectories: Sequence[np.ndarray], dt: float) -> dict[str, np.ndarray]:
        """H1-H4 from trajectories, each (N, 2) [m] sampled every ``dt`` [s]."""
        return self.distributions([self.evidence(t, dt) for t in trajectories])
