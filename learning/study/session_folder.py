"""A session's folder: every file one session writes, and nothing else writes them.

::

    policy.zip                  the policy after the latest update (stable_baselines3.PPO.load)
    recordings/episode_NNNN.npz one recording per training episode (twin.recording)
    validation/episode_NNNN.npz the validation episode
    validation/aside/episode_NNNN.npz  a live session's validation episodes not counted (paused,
                                re-recorded), so a reader of validation/*.npz meets one
    reward_maps/map_NNNN.npz    the reward map after each episode, and map_0000 the first
    progress.json               a live session's progress (learning.study.live)
    session.json                configuration, per-episode metrics (Eq. 11-16), validation;
                                written last and whole: a complete one marks a finished session

Each write is whole or not at all (:func:`twin.outputs.write_atomic`): a full disk refuses
it with OutputWriteError and leaves the previous file.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from learning.study.folder import PROGRESS_FILE
from learning.study.learner import GridMap
from learning.evl.grid import StateGrid
from twin.outputs import check_writable_folder, write_atomic, write_json_atomic
from twin.recording import open_recording_folder


def save_reward_map(
    path: Path, grid: StateGrid, values: np.ndarray, method: str, episodes: int, **distributions: np.ndarray
) -> Path:
    """Writes a reward over the grid (and the distributions it was built from) as ``.npz``,
    whole or not at all (:func:`twin.outputs.write_atomic`; OutputWriteError on a full disk)."""
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        values=values,
        x_range=np.array(grid.x_range),
        y_range=np.array(grid.y_range),
        method=np.array(method),
        episodes=np.array(episodes),
        **distributions,
    )
    return write_atomic(path, buffer.getvalue(), "Reward map")


class SessionFolder:
    """The folder of one session, created and checked writable here.

    Args:
        out: The folder (OutputPathError if it cannot be written).
    """

    def __init__(self, out: str | os.PathLike[str]) -> None:
        self.out = check_writable_folder(out, "Session folder")
        self.recordings = self.out / "recordings"
        self.validation = self.out / "validation"
        self.validation_aside = self.validation / "aside"

    def name(self, path: Path) -> str:
        """``path`` as ``session.json`` names it: relative to the folder (``validation/episode_0000.npz``)."""
        return Path(path).relative_to(self.out).as_posix()

    def set_validation_aside(self, path: Path) -> Path:
        """Moves the validation recording ``path`` to ``validation/aside/`` (the next free
        ``episode_NNNN.npz`` there, never replacing one); returns its new path."""
        return open_recording_folder(self.validation_aside).move_in(path)

    def map_path(self, index: int) -> Path:
        return self.out / "reward_maps" / f"map_{index:04d}.npz"

    def save_map(self, index: int, saved: GridMap) -> Path:
        """Writes ``saved`` as ``map_{index}`` (0: the start; k: after k training episodes)."""
        return save_reward_map(
            self.map_path(index), saved.grid, saved.values, saved.method, saved.episodes, **saved.distributions
        )

    def save_policy(self, model) -> Path:
        """Writes ``model`` as ``policy.zip``, whole or not at all (a full disk leaves the previous one)."""
        buffer = io.BytesIO()
        model.save(buffer)
        return write_atomic(self.out / "policy.zip", buffer.getvalue(), "Policy")

    def write_session(self, record: dict[str, Any]) -> Path:
        """Writes ``session.json``: last and whole, it marks the session finished."""
        return write_json_atomic(self.out / "session.json", record)

    def write_progress(self, progress: dict[str, Any]) -> Path:
        """Writes a live session's ``progress.json``."""
        return write_json_atomic(self.out / PROGRESS_FILE, progress)

    def read_progress(self) -> dict[str, Any]:
        """A paused live session's ``progress.json``, as it wrote it."""
        return json.loads((self.out / PROGRESS_FILE).read_text(encoding="utf-8"))
