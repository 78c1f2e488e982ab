"""The picture of an EVL update (the paper's Fig. 5): prior, posterior, feature masks, reward.

Every colour bar is labelled in its map's units: the distributions (prior, posterior,
H1-H4) in probability per cell (each sums to 1 over the grid), the reward V of Eq. 10
in its own dimensionless units. Why H1-H4 look alike: each is the same box-filtered histogram of the visited
states, weighted per state by one statistic (H1 the spectral entropy of the window
around it, H2 nothing, H3 how usual its pace is, H4 how usual its reaction is); where
the ball spent its time dominates all four, and they differ only where it moved
unusually. Each feature's title gives its correlation with H2, the plain histogram.

V is drawn in viridis from its minimum to its maximum (an EVL map spans about -10 to
several hundred: a scale centred on 0 left half of its bar unused), and beside it what
the learner trains on, the same map rescaled (:func:`learning.agent.reward_env.unit_range`), in
the same colour map as the live view's board (twin.viewer draws that one).

Uses matplotlib's object API (no pyplot), so it changes no global backend state.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from learning.agent.reward_env import unit_range
from learning.evl.features import FEATURE_LABELS, FEATURE_NAMES
from learning.evl.reward import RewardMap
from twin.outputs import atomic_path, check_output_file, write_failures
from twin.viewer.overlays import REWARD_COLORMAP  # one map for the live view and the figures

# The image formats matplotlib writes, as file suffixes (.png, .pdf, .svg, ...).
FIGURE_SUFFIXES: tuple[str, ...] = tuple(f".{s}" for s in sorted(FigureCanvasBase.get_supported_filetypes()))


def check_figure_path(path: str | os.PathLike[str]) -> Path:
    """Checks before drawing that ``path`` can take a figure: a suffix of
    :data:`FIGURE_SUFFIXES`, not a folder, in a folder that can be written.

    Raises:
        OutputPathError: Naming what is wrong and the valid suffixes.
    """
    return check_output_file(path, "Figure", FIGURE_SUFFIXES)


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Writes ``fig`` to ``path`` whole or not at all (a temporary file, then a rename).

    Raises:
        OutputWriteError: If the disk is full (no file, whole or half, is left).
    """
    path = check_figure_path(path)
    with write_failures(path, "Figure"), atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix[1:].lower())
    return path


PROBABILITY_LABEL = "probability per cell [-]"
REWARD_LABEL = "reward V [-] (Eq. 10)"
LEARNER_LABEL = "reward the learner sees [-]"
TITLE_WIDTH = 34  # [characters] a panel's title wraps at: clear of its colour bar


def _draw_map(fig: Figure, ax, reward: RewardMap, values: np.ndarray, title: str, label: str, **style) -> None:
    grid = reward.grid
    extent = (*grid.x_range, *grid.y_range)
    # values[i, j] is x_i, y_j; imshow wants rows along y.
    image = ax.imshow(values.T, origin="lower", extent=extent, interpolation="nearest", **style)
    ax.set_title(textwrap.fill(title, TITLE_WIDTH), fontsize=9)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    bar = fig.colorbar(image, ax=ax, shrink=0.8)
    bar.set_label(label, fontsize=7)
    bar.ax.tick_params(labelsize=7)


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.ravel() - a.mean(), b.ravel() - b.mean()
    denominator = float(np.sqrt((a @ a) * (b @ b)))
    return float(a @ b) / denominator if denominator > 0 else float("nan")


def _panels(reward: RewardMap) -> tuple[list[tuple[str, np.ndarray, str, dict]], Normalize]:
    """The figure's maps (title, values, colour-bar label, style): prior, posterior, each
    feature mask, the reward and what the learner sees of it; and the reward's colour scale."""
    panels: list[tuple[str, np.ndarray, str, dict]] = [
        ("P(F): prior", reward.prior, PROBABILITY_LABEL, {"cmap": "viridis"}),
        ("P(F|s): SMBI posterior", reward.posterior, PROBABILITY_LABEL, {"cmap": "viridis"}),
    ]
    histogram = reward.features.get("H2")
    for name in FEATURE_NAMES:
        if name not in reward.features:
            continue
        heading = FEATURE_LABELS[name]
        if histogram is not None and name != "H2":
            heading += f" (r={_correlation(reward.features[name], histogram):.2f} vs H2)"
        panels.append((heading, reward.features[name], PROBABILITY_LABEL, {"cmap": "magma"}))
    # The scale fits the data: minimum to maximum (a flat map gets a unit-wide bar).
    low, high = float(reward.values.min()), float(reward.values.max())
    norm = Normalize(vmin=low, vmax=high if high > low else low + 1.0)
    panels.append((f"V: {reward.method} reward", reward.values, REWARD_LABEL, {"cmap": REWARD_COLORMAP, "norm": norm}))
    panels.append((
        "What the learner sees (log rescale)", unit_range(reward).values, LEARNER_LABEL,
        {"cmap": REWARD_COLORMAP, "norm": Normalize(vmin=0.0, vmax=1.0)},
    ))
    return panels, norm


def _draw_trajectories(ax, trajectories: Sequence[np.ndarray], ball_start: Sequence[float] | None) -> None:
    """The ball's trajectories [m] over the reward panel, the last one highlighted, and the
    ball's start."""
    for k, trajectory in enumerate(trajectories):
        last = k == len(trajectories) - 1
        ax.plot(
            trajectory[:, 0], trajectory[:, 1],
            color="black" if last else "0.35", linewidth=0.9 if last else 0.4,
            alpha=1.0 if last else 0.4,
            label="last episode" if last else ("earlier episodes" if k == 0 else None),
        )
    if ball_start is not None:
        ax.plot(*ball_start[:2], "*", color="gold", markeredgecolor="black", markersize=10,
                label="ball start (prior centre)")
    if trajectories or ball_start is not None:
        ax.legend(fontsize=7, loc="upper right")


def plot_reward_map(
    reward: RewardMap,
    trajectories: Sequence[np.ndarray],
    path: str | os.PathLike[str],
    title: str | None = None,
    ball_start: Sequence[float] | None = None,
) -> Path:
    """Draws prior, posterior, each feature mask and the reward into a PNG.

    Args:
        reward: The reward map after the last update.
        trajectories: The ball trajectories (N, 2) [m] it learned from, oldest first;
            drawn over the reward, the last one highlighted.
        path: Where to write the image.
        title: Figure title; default names the method and the episode count.
        ball_start: The ball's start (x, y) [m], where the prior is centred; marked on
            the trajectories' panel.

    Returns:
        The path written.
    """
    panels, norm = _panels(reward)
    columns = 4 if len(panels) > 4 else 2
    rows = -(-(len(panels) + 1) // columns)
    grid = reward.grid
    aspect = (grid.y_range[1] - grid.y_range[0]) / (grid.x_range[1] - grid.x_range[0])
    fig = Figure(figsize=(3.4 * columns, (2.9 * aspect + 0.9) * rows), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax, (name, values, label, style) in zip(axes, panels):
        _draw_map(fig, ax, reward, values, name, label, **style)
    ax = axes[len(panels)]
    _draw_map(
        fig, ax, reward, reward.values, "V with trajectories", REWARD_LABEL, cmap=REWARD_COLORMAP, norm=norm, alpha=0.6
    )
    _draw_trajectories(ax, trajectories, ball_start)
    for ax in axes[len(panels) + 1:]:
        ax.set_visible(False)
    fig.suptitle(
        title or f"EVL update ({reward.method}) after {reward.episodes} episode(s)", fontsize=11
    )
    fig.text(
        0.5, 0.002,
        "H1-H4: one histogram of the visited states, weighted per state by spectral entropy, 1, "
        "usual pace, usual reaction; they differ only where the ball moved unusually.",
        ha="center", va="bottom", fontsize=7, color="0.3",
    )
    return save_figure(fig, path)
