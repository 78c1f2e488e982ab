"""The experiment's figures as PNG: the paper's Fig. 3c-d, Fig. 3e-f and Fig. 6.

Uses matplotlib's object API (no pyplot), so it changes no global backend state. Each
function reads the experiment report (``results.json``) and, for Fig. 6, the session
folders' reward maps and validation recordings.
"""

from __future__ import annotations

import warnings

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from learning.study.update_figure import save_figure
from twin.recording import read_episode
from twin.viewer import load_reward_map

METHOD_COLORS = {"evl": "tab:blue", "bayes": "tab:orange", "fixed": "tab:gray"}


def _by_cell(report: dict[str, Any]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for s in report["sessions"]:
        cells.setdefault((s["config"]["board"], s["config"]["method"]), []).append(s)
    return cells


def _boards_methods(report: dict[str, Any]) -> tuple[list[str], list[str]]:
    return list(report["config"]["boards"]), list(report["config"]["methods"])


def _board_box(ax, session_root: Path) -> None:
    """Draws the ball's reachable extent and its start, from a session's files."""
    _, ((x0, x1), (y0, y1)) = load_reward_map(str(session_root / "reward_maps" / "map_0000.npz"))
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.6", linewidth=0.8)
    start = read_episode(next((session_root / "recordings").glob("episode_*.npz"))).meta["ball_start"]
    ax.plot(*start, "*", color="black", markersize=9, label="start")
    ax.set_xlim(x0 - 0.01, x1 + 0.01)
    ax.set_ylim(y0 - 0.01, y1 + 0.01)
    ax.set_aspect("equal")


def _session_root(out: Path, session: dict[str, Any]) -> Path:
    c = session["config"]
    return out / "sessions" / c["board"] / c["method"] / f"subject_{c['subject']:02d}"


def goal_traces(report: dict[str, Any], out: Path, path: Path) -> Path:
    """Fig. 3c-d: the goal position (mu_x, mu_y) of each iteration, one line per subject.

    The crosses are where each subject meant the ball to go at the end of its session.
    """
    boards, methods = _boards_methods(report)
    cells = _by_cell(report)
    fig = Figure(figsize=(4.6 * len(boards), 3.8), layout="constrained")
    axes = fig.subplots(1, len(boards), squeeze=False)[0]
    for ax, board in zip(axes, boards):
        first = cells[(board, methods[0])][0]
        _board_box(ax, _session_root(out, first))
        for method in methods:
            for k, s in enumerate(cells.get((board, method), [])):
                mu = np.array([[i["mu_x"], i["mu_y"]] for i in s["iterations"]])
                color = METHOD_COLORS.get(method, "black")
                ax.plot(mu[:, 0], mu[:, 1], color=color, linewidth=0.8, alpha=0.6,
                        marker=".", markersize=3, label=method if k == 0 else None)
                ax.plot(mu[-1, 0], mu[-1, 1], "o", color=color, markersize=4)
        goals = np.array([
            s["validation"]["intended_goal"] for s in cells.get((board, methods[0]), [])
            if s["validation"].get("intended_goal") is not None
        ]).reshape(-1, 2)
        ax.plot(goals[:, 0], goals[:, 1], "x", color="black", markersize=5, label="intended goal (end)")
        ax.set_title(f"{board}: goal position per iteration", fontsize=10)
        ax.set_xlabel("mu_x [m]")
        ax.set_ylabel("mu_y [m]")
        ax.legend(fontsize=8)
    return _save(fig, path)


def specificity(report: dict[str, Any], path: Path) -> Path:
    """Fig. 3e-f: U per iteration, mean and standard deviation over subjects.

    A subject who stopped keeps the U of its last episode for the remaining iterations.
    """
    boards, methods = _boards_methods(report)
    cells = _by_cell(report)
    n = int(report["config"]["iterations"])
    fig = Figure(figsize=(4.6 * len(boards), 3.4), layout="constrained")
    axes = fig.subplots(1, len(boards), squeeze=False)[0]
    for ax, board in zip(axes, boards):
        for method in methods:
            sessions = cells.get((board, method), [])
            if not sessions:
                continue
            u = np.array([
                [s["iterations"][min(k, len(s["iterations"]) - 1)]["U"] for k in range(n)]
                for s in sessions
            ], dtype=float)  # a fallen episode's U is failed (None -> NaN), left out
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # an iteration where all fell
                mean, std = np.nanmean(u, axis=0), np.nanstd(u, axis=0)
            x = np.arange(1, n + 1)
            color = METHOD_COLORS.get(method, "black")
            ax.plot(x, mean, color=color, label=method)
            ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.2)
        ax.set_title(f"{board}: goal specificity", fontsize=10)
        ax.set_xlabel("iteration")
        ax.set_ylabel("U [m]")
        ax.legend(fontsize=8)
    return _save(fig, path)


def validation_maps(report: dict[str, Any], out: Path, path: Path) -> Path:
    """Fig. 6: the validation trajectories of every subject over the first subject's final reward.

    The reward is drawn rescaled to [0, 1], as the policy learned it.
    """
    boards, methods = _boards_methods(report)
    cells = _by_cell(report)
    fig = Figure(figsize=(3.6 * len(methods), 3.2 * len(boards)), layout="constrained")
    axes = fig.subplots(len(boards), len(methods), squeeze=False)
    for r, board in enumerate(boards):
        for c, method in enumerate(methods):
            ax = axes[r, c]
            sessions = cells.get((board, method), [])
            if not sessions:
                ax.set_visible(False)
                continue
            root = _session_root(out, sessions[0])
            last = sorted((root / "reward_maps").glob("map_*.npz"))[-1]
            values, ((x0, x1), (y0, y1)) = load_reward_map(str(last))  # checked: a flipped byte is one line
            span = float(values.max() - values.min())
            scaled = (values - values.min()) / span if span > 0 else np.zeros_like(values)
            image = ax.imshow(scaled.T, origin="lower", extent=(x0, x1, y0, y1), cmap="RdBu_r",
                              vmin=0, vmax=1, interpolation="nearest", alpha=0.7)
            for k, s in enumerate(sessions):
                # The session names its validation recording (older results: the first one).
                name = s["validation"].get("recording", "validation/episode_0000.npz")
                xy = read_episode(_session_root(out, s) / name)["ball_position"]
                ax.plot(xy[:, 0], xy[:, 1], color="black" if k == 0 else "0.3",
                        linewidth=0.9 if k == 0 else 0.4, alpha=1.0 if k == 0 else 0.5)
            ax.set_title(f"{board} / {method}", fontsize=10)
            ax.set_xlabel("x [m]", fontsize=8)
            ax.set_ylabel("y [m]", fontsize=8)
            ax.tick_params(labelsize=7)
        fig.colorbar(image, ax=axes[r, -1], shrink=0.8, label="reward (rescaled)")
    return _save(fig, path)


def _save(fig: Figure, path: Path) -> Path:
    return save_figure(fig, path)


def draw_figures(report: dict[str, Any], out: Path, figures_dir: Path) -> list[Path]:
    """All three figures; returns their paths."""
    return [
        goal_traces(report, out, figures_dir / "goal_traces.png"),
        specificity(report, figures_dir / "specificity.png"),
        validation_maps(report, out, figures_dir / "validation.png"),
    ]
