"""Where EVL's reward map and its SMBI posterior peak, on the same evidence.

An ``evl`` session saves, after each episode, the EVL reward map (Eq. 10) together with
the SMBI posterior it was built from; the ``bayes`` reward ``alpha P(F | s) - eta`` of
that same evidence peaks where the posterior peaks. The goal frame holds the ball at a
map's peak, so this says whether the guidance features H1-H4 move the place the robot
holds the ball to, or only reshape the map around it::

    python scripts/map_peaks.py EXPERIMENT_DIR

prints per board the distance between the two peaks (median and mean over every map of
every subject) and each peak's distance to where the subject meant the ball to go.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from learning.agent.goal_frame import grid_peak
from learning.evl.grid import StateGrid


def board_peaks(sessions: list[Path]) -> dict[str, float]:
    """Peak distances [cm] over the maps after each episode of ``sessions`` (evl folders)."""
    apart, evl_goal, posterior_goal, first_nearer = [], [], [], 0
    for folder in sessions:
        goal = np.asarray(json.loads((folder / "session.json").read_text())["validation"]["intended_goal"])
        for k, path in enumerate(sorted((folder / "reward_maps").glob("map_*.npz"))[1:]):
            with np.load(path) as saved:
                grid = StateGrid.from_extent([saved["x_range"], saved["y_range"]], saved["values"].shape)
                p_evl, p_posterior = grid_peak(grid, saved["values"]), grid_peak(grid, saved["posterior"])
            apart.append(np.linalg.norm(p_evl - p_posterior))
            evl_goal.append(np.linalg.norm(p_evl - goal))
            posterior_goal.append(np.linalg.norm(p_posterior - goal))
            if k == 0:
                first_nearer += int(evl_goal[-1] < posterior_goal[-1])
    cm = lambda values, f: round(100 * float(f(values)), 1)  # noqa: E731
    return {
        "subjects": len(sessions), "maps": len(apart),
        "peaks_apart_median_cm": cm(apart, np.median), "peaks_apart_mean_cm": cm(apart, np.mean),
        "evl_peak_to_goal_median_cm": cm(evl_goal, np.median),
        "posterior_peak_to_goal_median_cm": cm(posterior_goal, np.median),
        "first_map_evl_nearer_subjects": first_nearer,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", type=Path, metavar="EXPERIMENT_DIR", help="a `twin experiment --out` folder")
    args = parser.parse_args(argv)
    boards = sorted(p.parent.name for p in (args.experiment / "sessions").glob("*/evl"))
    if not boards:
        parser.error(f"{args.experiment} has no sessions/BOARD/evl/ folders; give a `twin experiment --out` folder that ran evl.")
    for board in boards:
        sessions = sorted((args.experiment / "sessions" / board / "evl").glob("subject_*"))
        print(board, json.dumps(board_peaks(sessions)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
