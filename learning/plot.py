"""The picture of an EVL update (the paper's Fig. 5): prior, posterior, feature masks, reward.

Uses matplotlib's object API (no pyplot), so it changes no global backend state.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from learning.features import FEATURE_LABELS, FEATURE_NAMES
from learning.reward import RewardMap
from twin.outputs import atomic_path, check_output_file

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
    """Writes ``fig`` to ``path`` whole or not at all (a temporary file, then a rename)."""
    path = check_figure_path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix[1:].lower())
    return path


def _draw_map(fig: Figure, ax, reward: RewardMap, values: np.ndarray, title: str, **style) -> None:
    grid = reward.grid
    extent = (*grid.x_range, *grid.y_range)
    # values[i, j] is x_i, y_j; imshow wants rows along y.
    image = ax.imshow(values.T, origin="lower", extent=extent, interpolation="nearest", **style)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.colorbar(image, ax=ax, shrink=0.8).ax.tick_params(labelsize=7)


def plot_reward_map(
    reward: RewardMap,
    trajectories: Sequence[np.ndarray],
    path: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """Draws prior, posterior, each feature mask and the reward into a PNG.

    Args:
        reward: The reward map after the last update.
        trajectories: The ball trajectories (N, 2) [m] it learned from, oldest first;
            drawn over the reward, the last one highlighted.
        path: Where to write the image.
        title: Figure title; default names the method and the episode count.

    Returns:
        The path written.
    """
    panels: list[tuple[str, np.ndarray, dict]] = [
        ("P(F): prior", reward.prior, {"cmap": "viridis"}),
        ("P(F|s): SMBI posterior", reward.posterior, {"cmap": "viridis"}),
    ]
    panels += [
        (FEATURE_LABELS[name], reward.features[name], {"cmap": "magma"})
        for name in FEATURE_NAMES
        if name in reward.features
    ]
    low, high = float(reward.values.min()), float(reward.values.max())
    norm = TwoSlopeNorm(vcenter=0.0, vmin=min(low, -1e-9), vmax=max(high, 1e-9))
    panels.append((f"V: {reward.method} reward", reward.values, {"cmap": "RdBu_r", "norm": norm}))
    columns = 4 if len(panels) > 4 else 2
    rows = -(-(len(panels) + 1) // columns)
    grid = reward.grid
    aspect = (grid.y_range[1] - grid.y_range[0]) / (grid.x_range[1] - grid.x_range[0])
    fig = Figure(figsize=(3.4 * columns, (2.9 * aspect + 0.9) * rows), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax, (name, values, style) in zip(axes, panels):
        _draw_map(fig, ax, reward, values, name, **style)
    ax = axes[len(panels)]
    _draw_map(
        fig, ax, reward, reward.values, "V with trajectories", cmap="RdBu_r", norm=norm, alpha=0.6
    )
    for k, trajectory in enumerate(trajectories):
        last = k == len(trajectories) - 1
        ax.plot(
            trajectory[:, 0], trajectory[:, 1],
            color="black" if last else "0.35", linewidth=0.9 if last else 0.4,
            alpha=1.0 if last else 0.4,
        )
    for ax in axes[len(panels) + 1:]:
        ax.set_visible(False)
    fig.suptitle(
        title or f"EVL update ({reward.method}) after {reward.episodes} episode(s)", fontsize=11
    )
    return save_figure(fig, path)
