"""``Mirror``: the twin following the measured arm and ball, predicting one step ahead.

Each control step of the hardware run the twin takes the measured joints and the tracked
ball as its state (the board's pose follows from the arm's grip, the person's hand sits at
the board's human pivot) and is compared with the prediction it made one step earlier:
the *gap* between the twin's prediction and the measurement. Then it steps one control
period ahead with the targets sent: the next prediction.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from dm_control.rl import control

from control.board_pose import board_angles
from twin.env import physics_steps_per_control_step
from twin.scene import ARM_PREFIX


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
        self.task.take_observation(self.observation)  # what a recording of the twin reads
        return gap

    def predict(self, q_targets: np.ndarray) -> None:
        """Steps the twin one control period with the arm at ``q_targets``: the prediction."""
        self.physics.data.ptr.ctrl[self.physics.arm_ctrl] = q_targets
        self.physics.step(self._n_sub)
        self._predicted_ball = self.physics.ball_in_board()[0][:2].copy()
        self._predicted_q = self.physics.joint_positions()
