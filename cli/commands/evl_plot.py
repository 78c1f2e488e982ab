"""``twin evl-plot``: learn the EVL reward from recorded episodes and draw Fig. 5.

    twin evl-plot RECORDING_DIR --out PNG [--method evl|bayes] [--grid 64] [--run RUN]

The model is built as a session builds it (:func:`learning.study.session.run_session`): the
board's ball region from each recording's ``board_extent`` meta entry, the SMBI prior
centred on its ``ball_start``, the sample time from ``control_timestep``; the episodes
are learned from in order. A folder that holds the recordings of several runs
(``meta["run"]``, docs/recordings.md) is refused unless ``--run`` names the one to learn from.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from cli.commands.common import description, int_in_range
from learning.errors import InvalidGridError, InvalidParameterError, InvalidTrajectoryError, LearningError
from learning.evl.model import EvlModel
from learning.evl.grid import StateGrid
from learning.evl.reward import REWARD_METHODS, RewardMap
from learning.evl.smbi import Smbi

# Grid cells per axis at most: the EVL update's memory and time grow with the cells
# (512 x 512: about 5 s an episode; 100000 would need hundreds of GB).
MAX_GRID = 512


def _sample_time(episode) -> float:
    dt = episode.meta.get("control_timestep")
    if dt is not None:
        return float(dt)
    t = np.asarray(episode.arrays.get("t", ()), dtype=float)
    if t.size < 2:
        raise InvalidTrajectoryError(
            f"{episode.path} has neither a 'control_timestep' meta entry nor a 't' series of "
            f"two or more steps to take the sample time from."
        )
    return float(np.median(np.diff(t)))


def _ball_start(episode, grid: StateGrid) -> tuple[float, float]:
    """The prior's centre: the recording's ``ball_start`` (x, y) [m], as a session's; the
    grid's middle for recordings made before the header had it."""
    start = episode.meta.get("ball_start")
    if start is None:
        return tuple(float(np.mean(r)) for r in (grid.x_range, grid.y_range))
    return float(start[0]), float(start[1])


def _model(grid: StateGrid, method: str, center, extent, shape: tuple[int, int]) -> EvlModel:
    """The EVL model on ``grid``; a grid too coarse for the features' state box is refused
    with the smallest ``--grid`` the board allows."""
    try:
        return EvlModel(grid, method=method, smbi=Smbi(grid, prior_center=center))
    except InvalidParameterError as exc:
        def builds(n: int) -> bool:
            try:
                EvlModel(StateGrid.from_extent(extent, (n, n)), method=method)
            except InvalidParameterError:
                return False
            return True

        coarse, fine = shape[0], MAX_GRID  # the features only need smaller cells: bisect
        if not builds(fine):
            raise
        while fine - coarse > 1:
            middle = (coarse + fine) // 2
            coarse, fine = (coarse, middle) if builds(middle) else (middle, fine)
        raise InvalidGridError(
            f"--grid {shape[0]} is too coarse for this board ({str(exc).rstrip('.')}); give --grid {fine}..{MAX_GRID}."
        ) from exc


def reward_from_recordings(
    directory: str | os.PathLike[str],
    method: str = "evl",
    shape: tuple[int, int] = (64, 64),
    run: str | None = None,
) -> tuple[RewardMap, list[np.ndarray]]:
    """Runs the EVL update over a recording folder's episodes of one run, in order.

    Args:
        directory: A folder of ``episode_*.npz`` recordings.
        method: "evl" or "bayes".
        shape: Grid cells (nx, ny).
        run: The run to learn from (``meta["run"]``); needed if the folder holds several.

    Returns:
        The final reward map and the ball trajectories (N, 2) [m] it learned from.
    """
    from twin.recording import episode_paths, one_run, read_episode

    model: EvlModel | None = None
    trajectories: list[np.ndarray] = []
    for episode in one_run([read_episode(p, required=("ball_position",)) for p in episode_paths(directory)], run):
        path = episode.path
        extent = episode.meta.get("board_extent")
        if extent is None:
            raise InvalidGridError(
                f"{path} has no 'board_extent' meta entry; it must give the ball region "
                f"[[x_min, x_max], [y_min, y_max]] [m]."
            )
        try:
            grid = StateGrid.from_extent(extent, shape)
            center = _ball_start(episode, grid)
        except (LearningError, ValueError, TypeError, IndexError) as exc:
            raise InvalidGridError(f"{path}: board_extent {extent!r} or ball_start: {exc}") from exc
        if model is None:
            model = _model(grid, method, center, extent, shape)
        elif grid != model.grid:
            raise InvalidGridError(
                f"{path} has board_extent {extent}, unlike the folder's first episode "
                f"({[list(model.grid.x_range), list(model.grid.y_range)]}); "
                f"one folder is one board."
            )
        trajectory = np.asarray(episode["ball_position"], dtype=float)
        try:
            model.update(trajectory, _sample_time(episode))
        except LearningError as exc:  # the one bad episode of a folder, named
            raise InvalidTrajectoryError(f"{path}: {exc}") from exc
        trajectories.append(trajectory)
    assert model is not None  # episode_paths raises on an empty folder
    return model.reward, trajectories


def run(args: argparse.Namespace) -> int:
    from learning.study.update_figure import check_figure_path, plot_reward_map  # matplotlib only when drawing

    check_figure_path(args.out)  # before the work
    shape = (args.grid, args.grid)
    from twin.recording import episode_paths, read_episode

    reward, trajectories = reward_from_recordings(args.recording_dir, args.method, shape, args.run)
    start = _ball_start(read_episode(episode_paths(args.recording_dir)[0]), reward.grid)
    path = plot_reward_map(reward, trajectories, args.out, ball_start=start)
    print(f"wrote {path} ({reward.method}, {reward.episodes} episodes, grid {shape[0]}x{shape[1]})")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evl-plot",
        help="Draw prior, posterior, feature masks and EVL reward of recorded episodes (Fig. 5).",
        description=description(__doc__),
    )
    parser.add_argument(
        "recording_dir", metavar="RECORDING_DIR", help="folder of episode_*.npz files"
    )
    parser.add_argument(
        "--out", required=True, metavar="PNG", help="image file to write (.png, .pdf, .svg, ...)"
    )
    parser.add_argument(
        "--method", choices=REWARD_METHODS, default="evl", help="reward method (default evl)"
    )
    parser.add_argument(
        "--grid", type=int_in_range(2, MAX_GRID), default=64,
        help=f"grid cells per axis, at most {MAX_GRID}; at least as many as keep a cell within "
        "twice the features' state box (16 on the open board, 18 on the walled one) (default 64)",
    )
    parser.add_argument(
        "--run", metavar="RUN",
        help="learn from the recordings of this run only (meta 'run'); needed when the folder holds several",
    )
    parser.set_defaults(func=run)
