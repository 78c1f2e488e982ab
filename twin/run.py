"""The run loop: episodes of the board task, with recording and observers."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Callable, Sequence

from dm_control.rl import control

from twin.observers import StepObserver
from twin.policies import Policy
from twin.recording import EpisodeRecording, RecordingFolder, open_recording_folder


@dataclasses.dataclass(frozen=True)
class EpisodeSummary:
    """What one episode did.

    Attributes:
        steps: Control steps taken.
        sim_seconds: Simulated time [s].
        wall_seconds: Wall-clock time of the loop [s].
        fell: Whether the ball left the board.
        stopped: Whether the human ended the cooperation.
        recording: Path of the recording, if one was written.
    """

    episode: int
    steps: int
    sim_seconds: float
    wall_seconds: float
    fell: bool
    stopped: bool
    recording: Path | None = None

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    def line(self) -> str:
        return (
            f"episode {self.episode}: {self.steps} steps, {self.sim_seconds:.2f} s simulated, "
            f"{self.wall_seconds:.2f} s wall, real-time factor {self.realtime_factor:.1f}, "
            f"ball {'fell' if self.fell else 'stayed on the board'}"
            + (", human stopped" if self.stopped else "")
            + (f", recorded to {self.recording}" if self.recording else "")
        )


def run_episode(
    env: control.Environment,
    policy: Policy,
    *,
    episode: int = 0,
    recording: EpisodeRecording | None = None,
    observers: Sequence[StepObserver] = (),
) -> EpisodeSummary:
    """Runs one episode; the recording (if any) is saved even when interrupted.

    Args:
        env: An environment from :func:`twin.load`.
        policy: The robot's policy (observation -> action).
        episode: Episode index, for the summary and the recording's meta.
        recording: Records the episode's steps and saves it as it ends; it sees each
            step before the other observers (which may add series to it).
        observers: Viewers and probes called after reset and each step.
    """
    start = time.perf_counter()
    steps = 0
    ts = env.reset()
    chain = ([recording] if recording is not None else []) + list(observers)
    for obs in chain:
        obs.on_reset(env.physics)
    if recording is not None:
        recording.reserve()
    try:
        while not ts.last():
            ts = env.step(policy(ts.observation))
            steps += 1
            for obs in chain:
                obs.on_step(env.physics)
    finally:
        wall = time.perf_counter() - start
        fell, stopped = bool(env.task.fell), bool(env.task.human.wants_to_stop)
        saved = recording.end(episode) if recording is not None else None
    return EpisodeSummary(
        episode=episode,
        steps=steps,
        sim_seconds=steps * env.control_timestep(),
        wall_seconds=wall,
        fell=fell,
        stopped=stopped,
        recording=saved,
    )


def run(
    env: control.Environment,
    policy: Policy,
    episodes: int = 1,
    record_dir: RecordingFolder | str | os.PathLike[str] | None = None,
    meta: dict | None = None,
    observers: Sequence[StepObserver] = (),
    on_episode: Callable[[EpisodeSummary], None] | None = None,
) -> list[EpisodeSummary]:
    """Runs ``episodes`` episodes, recording each to ``record_dir`` if given.

    Args:
        record_dir: A recording folder (numbering goes on after the episodes already
            there; see :class:`twin.recording.RecordingFolder`), or one already open.
        on_episode: Called with each episode's summary as it ends, so that a run
            interrupted later has reported the episodes it finished.
    """
    folder = record_dir if isinstance(record_dir, RecordingFolder) else open_recording_folder(record_dir)
    summaries = []
    for i in range(episodes):
        recording = EpisodeRecording(env, folder, meta) if folder is not None else None
        summary = run_episode(env, policy, episode=i, recording=recording, observers=observers)
        summaries.append(summary)
        if on_episode is not None:
            on_episode(summary)
    return summaries
