"""The run loop: episodes of the board task, with recording and observers."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from dm_control.rl import control

from twin.observers import StepObserver
from twin.policies import Policy
from twin.recording import (
    EpisodeRecorder,
    RecordingFolder,
    open_recording_folder,
    save_recording,
)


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


def record_row(
    recorder: EpisodeRecorder, env: control.Environment, observation, **measured: object
) -> None:
    """Appends one step of ``env`` to ``recorder``; ``measured`` series replace the twin's own
    (the hardware run records the arm's measured joints) or add extra ones."""
    task, physics = env.task, env.physics
    d = physics.data.ptr
    row = dict(
        t=d.time,
        ball_position=observation["ball_position"],
        ball_velocity=observation["ball_velocity"],
        board_angles=observation["board_angles"],
        joint_positions=physics.joint_positions(),
        action=task.action,
        human_action=task.human_action,
        grip_force=observation["grip_force"],
        robot_target=task.robot_target,
        human_target=task.human_target,
        joint_targets=task.joint_targets,
        qpos=d.qpos,
        mocap_pose=np.concatenate([d.mocap_pos[0], d.mocap_quat[0]]),
    )
    row.update(measured)
    recorder.append(**row)


def new_recorder(env: control.Environment, meta: dict) -> EpisodeRecorder:
    """A recorder whose header describes this environment's series."""
    info = env.task.info
    recorder = EpisodeRecorder(
        meta={
            "board": info.name,
            "control_timestep": env.control_timestep(),
            "board_extent": info.ball_extent.tolist(),
            "plate_extent": info.plate_extent.tolist(),
            "ball_start": info.p_board_ball_start[:2].tolist(),
            "rate_limit": env.task.rate_limit,
            "max_tilt": env.task.max_tilt,
            **meta,
        }
    )
    recorder.describe("robot_target", "rad", "world", ("roll", "pitch"))
    recorder.describe("human_target", "rad", "world", ("roll", "pitch"))
    recorder.describe("joint_targets", "rad", "joint", tuple(f"joint_{i}" for i in range(1, 7)))
    model = env.physics.model.ptr
    recorder.describe("qpos", "mixed", "mujoco", tuple(f"qpos_{i}" for i in range(model.nq)))
    recorder.describe("mocap_pose", "m, quat", "world", ("x", "y", "z", "qw", "qx", "qy", "qz"))
    return recorder


def run_episode(
    env: control.Environment,
    policy: Policy,
    *,
    episode: int = 0,
    recorder: EpisodeRecorder | None = None,
    record_path: RecordingFolder | str | os.PathLike[str] | None = None,
    observers: Sequence[StepObserver] = (),
) -> EpisodeSummary:
    """Runs one episode; the recording (if any) is saved even when interrupted.

    Args:
        env: An environment from :func:`twin.load`.
        policy: The robot's policy (observation -> action).
        episode: Episode index, for the summary.
        recorder: Collects the episode's series; saved to ``record_path``.
        record_path: Where the recording goes: a file, or the next episode of a
            :class:`twin.recording.RecordingFolder`.
        observers: Viewers and probes called after reset and each step.
    """
    start = time.perf_counter()
    steps = 0
    ts = env.reset()
    for obs in observers:
        obs.on_reset(env.physics)
    if recorder is not None:
        record_row(recorder, env, ts.observation)
        if isinstance(record_path, RecordingFolder):
            # dm_control keeps the episode's length private; the first row and the rest.
            record_path.reserve_episode(recorder, 1 + getattr(env, "_step_limit", float("inf")))
    try:
        while not ts.last():
            ts = env.step(policy(ts.observation))
            steps += 1
            if recorder is not None:
                record_row(recorder, env, ts.observation)
            for obs in observers:
                obs.on_step(env.physics)
    finally:
        wall = time.perf_counter() - start
        fell, stopped = bool(env.task.fell), bool(env.task.human.wants_to_stop)
        saved = None
        if recorder is not None and record_path is not None:
            recorder.meta.update(fell=fell, stopped=stopped, steps_run=steps, episode=episode)
            saved = save_recording(recorder, record_path)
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
        recorder = new_recorder(env, dict(meta or {})) if folder is not None else None
        summary = run_episode(env, policy, episode=i, recorder=recorder, record_path=folder, observers=observers)
        summaries.append(summary)
        if on_episode is not None:
            on_episode(summary)
    return summaries
