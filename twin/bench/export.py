"""Speed figures of ``twin export``: ``export_frames_per_s_lerobot`` and ``export_frames_per_s_mcap``.

The input has the shape of a 15-episode session folder of the simulation profile: 15
training episodes and one validation episode of 800 steps (801 rows each), and a reward
map per episode (the MCAP reward topic and the dataset's ``next.reward`` read them). One
real twin episode is recorded and written under each episode's name, since the export's
cost depends on the rows, not on what the ball did. Each format is exported once; the
figure is the frames exported per second of wall time, reading included.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from twin.export import export
from twin.policies import level_command
from twin.recording import EpisodeRecording, episode_filename, read_episode, write_episode
from twin.run import run_episode


def make_session_folder(folder: Path, episodes: int = 15, steps: int = 800) -> int:
    """Writes a session folder's recordings, validation and reward maps; returns its rows."""
    import twin

    env = twin.load("walled", seed=0, steps=steps)
    recording = EpisodeRecording(env, None, {"seed": 0, "method": "evl", "robot": "ppo-evl"})
    run_episode(env, level_command, recording=recording)
    arrays, meta = recording.recorder.arrays(), dict(recording.recorder.meta)
    fields = dict(recording.recorder.fields)
    (x0, x1), (y0, y1) = meta["board_extent"]
    gx, gy = np.meshgrid(np.linspace(x0, x1, 40), np.linspace(y0, y1, 30), indexing="ij")
    (folder / "reward_maps").mkdir(parents=True)
    for index in range(episodes + 1):
        np.savez(folder / "reward_maps" / f"map_{index:04d}.npz", values=np.exp(-(gx**2 + gy**2) / 0.01),
                 x_range=np.array([x0, x1]), y_range=np.array([y0, y1]))
    for index in range(episodes):
        write_episode(folder / "recordings" / episode_filename(index), arrays, {**meta, "episode": index}, fields)
    write_episode(folder / "validation" / episode_filename(0), arrays, {**meta, "episode": 0}, fields)
    return (episodes + 1) * len(read_episode(folder / "validation" / episode_filename(0))["t"])


def bench_export(episodes: int = 15, steps: int = 800) -> dict[str, float]:
    """Frames per second [1/s] of ``twin export`` of a session folder, in each format.

    Args:
        episodes: Training episodes of the session (one validation episode more).
        steps: Control steps per episode.
    """
    results = {}
    with tempfile.TemporaryDirectory(prefix="twin-bench-export-") as tmp:
        session = Path(tmp) / "session"
        make_session_folder(session, episodes, steps)
        for fmt in ("lerobot", "mcap"):
            start = time.perf_counter()
            _, _, frames = export([session], fmt, Path(tmp) / fmt)
            results[f"export_frames_per_s_{fmt}"] = frames / (time.perf_counter() - start)
    return results
