"""The hardware episode: the same cooperation loop on a MICO over CAN, with the twin mirroring it.

Each control step (wall-clock):

1. read the arm's joint state and the ball on the board in the newest camera frame
   (:class:`~robots.mico.arm.Arm`; :class:`~twin.camera.tracker_process.TrackerProcess`
   reads and tracks the camera in a process of its own);
2. :class:`~twin.hardware.mirror.Mirror`: the twin takes the measurement as its state and
   is compared with the prediction it made one step earlier;
3. the robot's policy sees the mirrored observation; its command goes through the same
   mink IK as in simulation and out through ``arm.send_targets``;
4. the twin steps one control period ahead with those targets: the next prediction.

On the hardware the human's own command is not measured: the observation's
``human_action`` reads zeros and ``grip_force`` is the twin's predicted force.

Between episodes the run brings the board level (:func:`level_board`) and then sends
nothing: the arm's own command watchdog holds it there, its heartbeat and feedback kept
by the CAN link, so a learner that holds the interpreter for seconds cannot move it. The
next episode waits for the ball at its start (:attr:`Rig.ball_ready`).

Without hardware the real setup is stood in for by a world (:mod:`twin.hardware.world`).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from robots.mico.arm import Arm
from robots.mico.limits import JOINT_NAMES
from robots.pacing import Clock, Pacer
from twin.camera.tracker_process import TrackerProcess
from twin.hardware.errors import HardwareError
from twin.hardware.mirror import Mirror
from twin.hardware.summary import EpisodeStats, HardwareSummary
from twin.hardware.world import World
from twin.observers import StepObserver
from twin.policies import Policy, level_command
from twin.recording import EpisodeRecording, RecordingFolder
from twin.run import EpisodeSummary

# The extra series of a hardware recording (a run's and a session's): the twin-vs-measured
# gaps, and the arm's own readings per joint. Currents are NaN for an arm that reports none
# (the CAN bus), so every hardware recording has the same series.
HARDWARE_SERIES = {
    "ball_gap": "m", "joint_gap": "rad", "ball_seen": "1",
    "joint_torques": ("Nm", "joint", JOINT_NAMES), "joint_currents": ("A", "joint", JOINT_NAMES),
}
_NO_CURRENTS = np.full(len(JOINT_NAMES), np.nan)


def no_wait() -> None:
    """A ball that needs no waiting for: already set (a run of one episode), or placed
    before a ready press the caller asks for itself (a live session)."""


@dataclasses.dataclass
class Rig:
    """The open parts of a hardware run.

    Attributes:
        arm: The arm, connected.
        camera: The ball camera and its tracker, delivering the newest frame's ball.
        mirror: The twin following the arm.
        world: The stand-in world without hardware (ground truth, the fall), or None.
        ball_ready: Returns once a ball rests at its start (the person placed it).
        clock: The loop's clock; the wall clock by default.
    """

    arm: Arm
    camera: TrackerProcess
    mirror: Mirror
    world: World | None = None
    ball_ready: Callable[[], None] = no_wait
    clock: Clock | None = None

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return self.mirror.env.control_timestep()

    def check_world(self) -> None:
        """Raises the stand-in world's error, if it stopped."""
        if self.world is not None and self.world.error is not None:
            raise HardwareError(f"the stand-in world stopped: {self.world.error!r}") from self.world.error


@dataclasses.dataclass(frozen=True)
class StepResult:
    """One control step's observation (before acting), targets and gap series."""

    observation: dict
    joint_positions: np.ndarray
    joint_targets: np.ndarray
    extra: dict[str, float | np.ndarray]


@dataclasses.dataclass(frozen=True)
class Measurement:
    """What one control step measured, mirrored into the twin (steps 1-2)."""

    observation: dict
    joint_positions: np.ndarray
    extra: dict[str, float | np.ndarray]


def measure(rig: Rig, stats: EpisodeStats | None = None) -> Measurement:
    """Steps 1-2: reads the arm and the newest frame's ball, mirrors both into the
    twin; the twin's observation is the policy's."""
    rig.check_world()
    state = rig.arm.read_state()
    result = rig.camera.take()
    ball = result.position_board if result is not None and result.seen else None
    gap = rig.mirror.update(state.position, state.velocity, ball, rig.dt)
    if stats is not None:
        stats.ball_gaps.append(gap.ball)
        stats.joint_gaps.append(gap.joints)
        stats.frames += result is not None
        stats.seen.append(ball is not None)
        if rig.world is not None and ball is not None:
            stats.tracking_errors.append(float(np.linalg.norm(ball - rig.world.ball_position())))
    extra = {
        "ball_gap": gap.ball, "joint_gap": gap.joints, "ball_seen": float(ball is not None),
        "joint_torques": state.torque,
        "joint_currents": state.current if state.current is not None else _NO_CURRENTS,
    }
    return Measurement(rig.mirror.observation, state.position, extra)


def act(rig: Rig, action: np.ndarray) -> np.ndarray:
    """Steps 3-4: the robot's command through the twin's IK to the arm, and the twin's
    prediction with the targets sent; returns them [rad]."""
    sent = rig.arm.send_targets(rig.mirror.task.command_robot(action))
    rig.mirror.predict(sent)
    return sent


def control_step(rig: Rig, policy: Policy, stats: EpisodeStats | None = None) -> StepResult:
    """Measures, mirrors, acts: one control step on the arm (see the module's steps 1-4)."""
    measured = measure(rig, stats)
    sent = act(rig, policy(measured.observation))
    return StepResult(measured.observation, measured.joint_positions, sent, measured.extra)


def run_hardware_episode(
    rig: Rig,
    policy: Policy,
    steps: int,
    *,
    episode: int = 0,
    record_path: RecordingFolder | str | Path | None = None,
    meta: dict | None = None,
    observers: Sequence[StepObserver] = (),
    on_step: Callable[[StepResult], None] | None = None,
) -> HardwareSummary:
    """One episode on the rig's arm, once a ball rests at its start; the recording goes to
    a file or the next episode of a :class:`twin.recording.RecordingFolder` (also when the
    episode ends in an error), one row per step as measured before acting, with the
    targets sent. ``on_step`` sees each step (a learner's rollout)."""
    rig.ball_ready()
    recording = None
    if record_path is not None:
        recording = EpisodeRecording(rig.mirror.env, record_path, {**rig.arm.recording_meta(), **(meta or {})}, HARDWARE_SERIES)
    rig.mirror.reset(rig.arm.read_state().position)
    if recording is not None:
        recording.start()
        recording.reserve()
    for obs in observers:
        obs.on_reset(rig.mirror.physics)
    stats, pacer, fell = EpisodeStats(), Pacer(rig.dt, rig.clock), False
    start = time.perf_counter()
    done = 0  # counted once the step went out: a step that raised is not run
    try:
        while done < steps:
            step = control_step(rig, policy, stats)
            done += 1
            if recording is not None:
                recording.record_step(step.observation, t=done * rig.dt, joint_positions=step.joint_positions,
                                      joint_targets=step.joint_targets, **step.extra)
            if on_step is not None:
                on_step(step)
            for obs in observers:
                obs.on_step(rig.mirror.physics)
            fell = rig.world is not None and rig.world.fell
            if fell:
                break
            pacer.wait()
    finally:
        wall = time.perf_counter() - start
        saved = recording.end(episode, fell=fell) if recording is not None else None
    summary = EpisodeSummary(episode, done, done * rig.dt, wall, fell, False, saved)
    return stats.summary(summary, rig.arm.link_report(), ground_truth=rig.world is not None)


def level_board(rig: Rig, seconds: float) -> None:
    """Brings the board level for ``seconds`` [s], then leaves the arm to its own hold.

    Nothing is recorded. The last targets sent are the level pose's; with no command
    after them the arm's watchdog holds it there.
    """
    pacer = Pacer(rig.dt, rig.clock)
    for _ in range(max(1, round(seconds / rig.dt))):
        control_step(rig, level_command)
        pacer.wait()
