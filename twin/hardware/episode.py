"""The hardware run: the same cooperation loop on a MICO over CAN, with the twin mirroring it.

Each control step (20 Hz, wall-clock):

1. read the arm's joint state and a camera frame (:class:`~robots.mico.arm.Arm`, a
   :class:`~twin.camera.sources.FrameSource`), track the ball on the board;
2. :class:`Mirror`: the twin takes the measured joints and the tracked ball as its state
   (the board's pose follows from the arm's grip) and is compared with the prediction it
   made one step earlier: the *gap* between the twin's prediction and the measurement;
3. the robot's policy sees the mirrored observation; its command goes through the same
   mink IK as in simulation and out through ``arm.send_targets``;
4. the twin steps one control period ahead with those targets: the next prediction.

On the hardware the human's own command is not measured: the observation's
``human_action`` reads zeros and ``grip_force`` is the twin's predicted force.

Without hardware the real setup is stood in for by a world (:mod:`twin.hardware.world`): a
second, full twin (arm, board, ball and the human partner) stepped in real time, whose arm
answers the CAN protocol through :class:`~robots.mico.emulator.ArmEmulator` and which the
``sim`` camera renders; in this process (``--emulate-arm``) or in the emulator's
(``twin emulate-arm --world``). That is the end-to-end test of the whole chain.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import mujoco
import numpy as np
from dm_control.rl import control

from control.board_pose import board_angles
from robots.pacing import Clock, Pacer
from twin.env import physics_steps_per_control_step
from twin.errors import TwinError
from twin.hardware.errors import HardwareError
from twin.observers import StepObserver
from twin.policies import Policy
from twin.recording import EpisodeRecorder, RecordingFolder, save_recording
from twin.run import EpisodeSummary, new_recorder, record_row
from twin.scene import ARM_PREFIX

if TYPE_CHECKING:
    from twin.camera.sources import FrameSource
    from twin.hardware.world import World


class LatestFrame:
    """Reads a camera in its own thread and hands the control loop only fresh frames.

    The source is opened in the reader thread. A camera delivers frames at its own pace (a webcam at 30 Hz, the rendered stand-in as
    fast as it renders); the 20 Hz loop must not wait for one. :meth:`take` returns the
    newest frame once, and None when no new frame came since the last take, so the
    loop never tracks the same picture twice (never a stale ball).
    """

    def __init__(self, open_source: "Callable[[], FrameSource]") -> None:
        self._open = open_source
        self.source: FrameSource | None = None
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._fresh = False
        self._running = True
        self.frames = 0
        self.error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="LatestFrame", daemon=True)
        self._thread.start()

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Waits for the first frame. Opening a camera (an OpenGL context, a device) can
        hold the interpreter for a while, so do it before the arm's timing starts.

        Raises:
            HardwareError: The camera did not open or gave no frame; one line says why.
        """
        if not self._ready.wait(timeout) and self.error is None:
            raise HardwareError(f"the camera gave no frame within {timeout:g} s; the arm was not enabled")
        if self.error is not None:
            # A camera error says what is wrong itself; anything else is named by its type.
            reason = str(self.error) if isinstance(self.error, TwinError) else repr(self.error)
            raise HardwareError(f"the camera did not open: {reason}; the arm was not enabled") from self.error

    def _run(self) -> None:
        try:
            # Opened here: an OpenGL context belongs to the thread that made it.
            self.source = self._open()
            while self._running:
                frame = self.source.read()
                if frame is None:
                    time.sleep(0.005)
                    continue
                with self._lock:
                    self._frame, self._fresh = frame, True
                    self.frames += 1
                self._ready.set()
        except BaseException as exc:  # reported by the loop that takes frames
            self.error = exc
            self._ready.set()
        finally:
            if self.source is not None:
                self.source.close()  # in this thread, which owns its OpenGL context

    def take(self) -> np.ndarray | None:
        if self.error is not None:
            # A camera error says what is wrong itself; anything else is named by its type.
            reason = str(self.error) if isinstance(self.error, TwinError) else repr(self.error)
            raise HardwareError(f"the camera stopped: {reason}") from self.error
        with self._lock:
            if not self._fresh:
                return None
            self._fresh = False
            return self._frame

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)


@dataclasses.dataclass
class Gap:
    """Twin prediction minus measurement at one step (NaN where nothing was measured)."""

    ball: float  # [m]
    joints: float  # max over joints [rad]


class Mirror:
    """The twin following the measured arm and ball, predicting one step ahead.

    Args:
        env: The mirror twin's environment (its task provides the IK and the geometry).
    """

    def __init__(self, env: control.Environment) -> None:
        self.env = env
        self.physics = env.physics
        self.task = env.task
        self.info = env.task.info
        m = self.physics.model.ptr
        self._ball_qpos = m.jnt_qposadr[m.joint("ball").id]
        self._ball_qvel = m.jnt_dofadr[m.joint("ball").id]
        self._board_qpos = m.jnt_qposadr[m.joint("board").id]
        self._board_qvel = m.jnt_dofadr[m.joint("board").id]
        self._grip_site = m.site(f"{ARM_PREFIX}grip_site").id
        self._n_sub = physics_steps_per_control_step(env)
        # The weld holds the grip site on the board's robot_grip site: T_grip_board is fixed.
        R_bg = self.info.R_board_robot_grip
        self._R_grip_board = R_bg.T
        self._p_grip_board = -R_bg.T @ self.info.p_board_robot_grip
        self._predicted_ball: np.ndarray | None = None
        self._predicted_q: np.ndarray | None = None
        self._last_ball: np.ndarray | None = None
        self._ball_velocity = np.zeros(2)
        self.observation: dict[str, np.ndarray] | None = None

    def reset(self, q_measured: np.ndarray) -> None:
        self.env.reset()
        self.task.ik.reset(q_measured)
        self.task.joint_targets = np.asarray(q_measured, dtype=float).copy()
        self._predicted_ball = self._predicted_q = self._last_ball = None
        self._ball_velocity = np.zeros(2)

    def update(self, q: np.ndarray, qd: np.ndarray, ball_xy: np.ndarray | None, dt: float) -> Gap:
        """Takes one measurement as the twin's state; returns the gap to the last prediction."""
        gap = Gap(ball=float("nan"), joints=float("nan"))
        if self._predicted_q is not None:
            gap.joints = float(np.max(np.abs(self._predicted_q - q)))
        if ball_xy is not None and self._predicted_ball is not None:
            gap.ball = float(np.linalg.norm(self._predicted_ball - ball_xy))

        d = self.physics.data.ptr
        m = self.physics.model.ptr
        d.qpos[self.physics.arm_qpos] = q
        d.qvel[self.physics.arm_qvel] = qd
        mujoco.mj_kinematics(m, d)
        R_wg = d.site_xmat[self._grip_site].reshape(3, 3)
        p_wg = d.site_xpos[self._grip_site]
        R_wb = R_wg @ self._R_grip_board
        p_wb = p_wg + R_wg @ self._p_grip_board
        d.qpos[self._board_qpos : self._board_qpos + 3] = p_wb
        mujoco.mju_mat2Quat(d.qpos[self._board_qpos + 3 : self._board_qpos + 7], R_wb.reshape(-1))
        d.qvel[self._board_qvel : self._board_qvel + 6] = 0.0
        if ball_xy is not None:
            if self._last_ball is not None:
                self._ball_velocity = (ball_xy - self._last_ball) / dt
            self._last_ball = np.asarray(ball_xy, dtype=float).copy()
        if self._last_ball is not None:
            r = self.info.ball_radius
            p_b = np.array([self._last_ball[0], self._last_ball[1], r])
            d.qpos[self._ball_qpos : self._ball_qpos + 3] = p_wb + R_wb @ p_b
            v_b = np.array([self._ball_velocity[0], self._ball_velocity[1], 0.0])
            d.qvel[self._ball_qvel : self._ball_qvel + 3] = R_wb @ v_b
            d.qvel[self._ball_qvel + 3 : self._ball_qvel + 6] = 0.0
        # The person's hand is not measured: it sits where the board's human pivot is.
        d.mocap_pos[0] = p_wb + R_wb @ self.info.p_board_human_grip
        mujoco.mju_mat2Quat(d.mocap_quat[0], R_wb.reshape(-1))
        mujoco.mj_forward(m, d)
        ball = self._last_ball if self._last_ball is not None else self.info.p_board_ball_start[:2]
        self.observation = {
            "ball_position": np.asarray(ball, dtype=float).copy(),
            "ball_velocity": self._ball_velocity.copy(),
            "board_angles": board_angles(R_wb),
            "human_action": np.zeros(2),
            "grip_force": self.physics.grip_force(),
        }
        return gap

    def predict(self, q_targets: np.ndarray) -> None:
        """Steps the twin one control period with the arm at ``q_targets``: the prediction."""
        self.physics.data.ptr.ctrl[self.physics.arm_ctrl] = q_targets
        self.physics.step(self._n_sub)
        self._predicted_ball = self.physics.ball_in_board()[0][:2].copy()
        self._predicted_q = self.physics.joint_positions()


@dataclasses.dataclass(frozen=True)
class HardwareSummary:
    """What a hardware run did, with the twin's prediction gap."""

    episode: EpisodeSummary
    ball_gap_median_mm: float
    ball_gap_p95_mm: float
    joint_gap_median_deg: float
    ball_seen_fraction: float
    camera_hz: float
    tracking_error_median_mm: float | None  # only with a stand-in world (ground truth)
    feedback_gap_p99_ms: float | None = None  # CanMico: time between a joint's states, p99
    feedback_gap_max_ms: float | None = None
    saturated_readings: int | None = None  # CanMico: state frames flagged saturated

    def line(self) -> str:
        out = (
            f"{self.episode.line()}; twin-vs-measured gap: ball median {self.ball_gap_median_mm:.1f} mm "
            f"(p95 {self.ball_gap_p95_mm:.1f} mm), joints median {self.joint_gap_median_deg:.2f} deg; "
            f"ball measured in {100 * self.ball_seen_fraction:.0f} % of steps "
            f"(camera {self.camera_hz:.1f} Hz)"
        )
        if self.tracking_error_median_mm is not None:
            out += f"; tracking error median {self.tracking_error_median_mm:.1f} mm"
        if self.feedback_gap_p99_ms is not None:
            out += (
                f"; CAN feedback gap p99 {self.feedback_gap_p99_ms:.1f} ms "
                f"(max {self.feedback_gap_max_ms:.1f} ms), {self.saturated_readings} saturated readings"
            )
        return out


def _nanmedian(values: Sequence[float], scale: float = 1.0) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.nanmedian(a) * scale) if np.any(np.isfinite(a)) else float("nan")


def run_hardware_episode(
    arm,
    camera,
    tracker,
    mirror: Mirror,
    policy: Policy,
    steps: int,
    *,
    world: "World | None" = None,
    record_path: RecordingFolder | str | Path | None = None,
    meta: dict | None = None,
    observers: Sequence[StepObserver] = (),
    episode: int = 0,
    clock: Clock | None = None,
) -> HardwareSummary:
    """One episode on the arm behind ``arm`` (an :class:`~robots.mico.arm.Arm`), paced by
    ``clock`` (the wall clock by default); the recording goes to a file or the next
    episode of a :class:`twin.recording.RecordingFolder`."""
    dt = mirror.env.control_timestep()
    pacer = Pacer(dt, clock)
    recorder: EpisodeRecorder | None = None
    if record_path is not None:
        recorder = new_recorder(mirror.env, {"backend": "can", **(meta or {})})
        for name, unit in (("ball_gap", "m"), ("joint_gap", "rad"), ("ball_seen", "1")):
            recorder.describe(name, unit, "-", (name,))
    state = arm.read_state()
    mirror.reset(state.position)
    for obs in observers:
        obs.on_reset(mirror.physics)
    ball_gaps, joint_gaps, seen, tracking_errors = [], [], [], []
    frames = 0
    start = time.perf_counter()
    pacer.reset()
    done = 0
    fell = False
    try:
        for done in range(1, steps + 1):
            if world is not None and world.error is not None:
                raise HardwareError(f"the stand-in world stopped: {world.error!r}") from world.error
            state = arm.read_state()
            frame = camera.take()
            result = tracker.track(frame) if frame is not None else None
            ball = result.position_board if result is not None and result.seen else None
            gap = mirror.update(state.position, state.velocity, ball, dt)
            ball_gaps.append(gap.ball)
            joint_gaps.append(gap.joints)
            frames += frame is not None
            seen.append(ball is not None)
            if world is not None and ball is not None:
                tracking_errors.append(float(np.linalg.norm(ball - world.ball_position())))
            observation = mirror.observation
            q = mirror.task.command_robot(policy(observation))
            sent = arm.send_targets(q)
            mirror.predict(sent)
            if recorder is not None:
                record_row(
                    recorder, mirror.env, observation,
                    t=done * dt, joint_positions=state.position, joint_targets=sent,
                    ball_gap=gap.ball, joint_gap=gap.joints, ball_seen=float(ball is not None),
                )
            for obs in observers:
                obs.on_step(mirror.physics)
            if world is not None and world.fell:
                fell = True
                break
            pacer.wait()
    finally:
        wall = time.perf_counter() - start
        saved = None
        if recorder is not None and record_path is not None:
            recorder.meta.update(fell=fell, stopped=False, steps_run=done, episode=episode)
            saved = save_recording(recorder, record_path)
    summary = EpisodeSummary(episode, done, done * dt, wall, fell, False, saved)
    errors = tracking_errors if world is not None else None
    gaps = arm.feedback_gaps() * 1e3 if hasattr(arm, "feedback_gaps") else np.zeros(0)
    return HardwareSummary(
        episode=summary,
        ball_gap_median_mm=_nanmedian(ball_gaps, 1e3),
        ball_gap_p95_mm=float(np.nanpercentile(ball_gaps, 95) * 1e3) if np.any(np.isfinite(ball_gaps)) else float("nan"),
        joint_gap_median_deg=_nanmedian(joint_gaps, 180.0 / np.pi),
        ball_seen_fraction=float(np.mean(seen)) if seen else 0.0,
        camera_hz=frames / wall if wall > 0 else 0.0,
        tracking_error_median_mm=(float(np.median(errors) * 1e3) if errors else None) if errors is not None else None,
        feedback_gap_p99_ms=float(np.percentile(gaps, 99)) if gaps.size else None,
        feedback_gap_max_ms=float(gaps.max()) if gaps.size else None,
        saturated_readings=int(np.sum(arm.saturated_readings)) if hasattr(arm, "saturated_readings") else None,
    )
