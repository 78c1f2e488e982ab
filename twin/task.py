"""The board task: the MICO and a human each hold one edge of a board with a ball on it.

Action: the robot's board-angle command, (roll, pitch) rates normalised to [-1, 1]; 1
means :attr:`BoardTask.rate_limit` [rad/s]. The task integrates the rate into the robot's
target angles (clipped to +-:attr:`BoardTask.max_tilt` [rad]), turns them into the pose the
robot's pivot would have on a board at those angles, and mink IK turns that pose into joint
targets for the arm's position actuators. The human side does the same with its own
command and moves the hand (a mocap body). Neither holder sets the board's tilt: the board
is a free body in two soft grips, and it settles wherever the two holders' pulls balance.

Observation (all float64):
    ball_position (2,) [m]: ball centre in the board frame (x, y).
    ball_velocity (2,) [m/s]: ball velocity relative to the board, in the board frame.
    board_angles (2,) [rad]: the board's measured (roll, pitch).
    human_action (2,) [1]: the human's last command.
    grip_force (3,) [N]: force of the robot's grip on the board, in the board frame
        (from the force sensor at the grip).

Episode: 800 control steps of 0.05 s by default (40 s, the paper's simulation setup). It
ends early when the ball leaves the board (discount 0) or the human stops (discount 1).
"""

from __future__ import annotations

import collections
from typing import Callable

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_env import specs

from control.board import CONTROL_TIMESTEP, MAX_TILT, RATE_LIMIT, BoardInfo
from control.board_pose import BoardGeometry, board_angles
from control.human import Human, LevelHuman
from control.ik import GripIK
from robots.mico.sim import SimMico
from twin.errors import InvalidActionError
from twin.scene import ARM_PREFIX, Q_GRIP

EPISODE_STEPS = 800  # 40 s episodes (Table I).
BALL_START_JITTER = 0.003  # [m] uniform jitter of the ball's start, per axis.
ACTION_TOLERANCE = 1e-6  # slack on the [-1, 1] bound for float round-off.

RewardFn = Callable[[np.ndarray], float]
_IDENTITY = np.eye(3)


def check_action(action: np.ndarray, who: str) -> np.ndarray:
    """Validates a (roll, pitch) rate command; returns it as a float array."""
    a = np.asarray(action, dtype=float)
    if a.shape == (2,):
        roll, pitch = a.tolist()
        if -1.0 <= roll <= 1.0 and -1.0 <= pitch <= 1.0:
            return a  # the common case, checked cheaply: NaN fails every comparison
    if a.shape != (2,):
        raise InvalidActionError(
            f"The {who}'s action must have shape (2,) (roll rate, pitch rate), got shape {a.shape}."
        )
    if not np.all(np.isfinite(a)):
        raise InvalidActionError(
            f"The {who}'s action must be finite, got {a.tolist()}; valid: values in [-1, 1]."
        )
    if np.any(np.abs(a) > 1.0 + ACTION_TOLERANCE):
        raise InvalidActionError(
            f"The {who}'s action {a.tolist()} is out of range; valid: values in [-1, 1]."
        )
    return np.clip(a, -1.0, 1.0)


class BoardPhysics(dm_mujoco.Physics):
    """Physics of a board scene with named getters for the task's quantities."""

    def bind_board(self, info: BoardInfo) -> None:
        """Caches the ids the getters use; call once after construction."""
        m = self.model.ptr
        self.info = info
        self.board_body = m.body("board").id
        self.ball_body = m.body("ball").id
        self.ball_qvel = m.jnt_dofadr[m.joint("ball").id]
        self.board_qvel = m.jnt_dofadr[m.joint("board").id]
        self.arm_qpos = np.array(
            [m.jnt_qposadr[m.joint(f"{ARM_PREFIX}joint_{i}").id] for i in range(1, 7)]
        )
        self.arm_qvel = np.array(
            [m.jnt_dofadr[m.joint(f"{ARM_PREFIX}joint_{i}").id] for i in range(1, 7)]
        )
        self.arm_ctrl = np.array([m.actuator(f"{ARM_PREFIX}actuator_{i}").id for i in range(1, 7)])
        self.grip_force_adr = int(m.sensor("grip_force").adr[0])
        self.grip_torque_adr = int(m.sensor("grip_torque").adr[0])
        self.grip_site = m.site(f"{ARM_PREFIX}grip_site").id
        self._bind_views()

    def _bind_views(self) -> None:
        """Views into MuJoCo's arrays that the getters read every step (no copies: they
        follow the simulation; rebuilt whenever dm_control reloads the data)."""
        d = self.data.ptr
        self._p_world_board = d.xpos[self.board_body]
        self._R_world_board = d.xmat[self.board_body].reshape(3, 3)
        self._p_world_ball = d.xpos[self.ball_body]
        self._v_board = d.qvel[self.board_qvel : self.board_qvel + 3]
        self._w_board = d.qvel[self.board_qvel + 3 : self.board_qvel + 6]
        self._v_ball = d.qvel[self.ball_qvel : self.ball_qvel + 3]
        self._R_world_grip = d.site_xmat[self.grip_site].reshape(3, 3)
        self._grip_force = d.sensordata[self.grip_force_adr : self.grip_force_adr + 3]
        self._grip_torque = d.sensordata[self.grip_torque_adr : self.grip_torque_adr + 3]
        # The hand's mocap pose, which the task writes every step.
        self.hand_pos, self.hand_quat = d.mocap_pos[0], d.mocap_quat[0]

    def _reload_from_data(self, data) -> None:
        super()._reload_from_data(data)
        if "info" in self.__dict__:  # bound: the views must follow the new data
            self._bind_views()

    def board_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``T_world_board``: board origin [m] and rotation matrix."""
        d = self.data.ptr
        return d.xpos[self.board_body].copy(), d.xmat[self.board_body].reshape(3, 3).copy()

    def board_angles(self) -> np.ndarray:
        """Measured board (roll, pitch) [rad]."""
        return board_angles(self._R_world_board)

    def ball_in_board(self) -> tuple[np.ndarray, np.ndarray]:
        """Ball position [m] and velocity [m/s] relative to the board, in the board frame."""
        R_wb = self._R_world_board
        R_bw = R_wb.T
        r = self._p_world_ball - self._p_world_board
        w = R_wb @ self._w_board
        # Velocity of the board's material point under the ball: v_board + w x r (on
        # Python floats: the same IEEE products as on NumPy scalars, in a third of the time).
        (w0, w1, w2), (r0, r1, r2) = w.tolist(), r.tolist()
        v_point = self._v_board + np.array([w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0])
        return R_bw @ r, R_bw @ (self._v_ball - v_point)

    def _grip_sensor_in_board(self, reading: np.ndarray) -> np.ndarray:
        """A 3-D reading of the wrist sensor (site frame) expressed in the board frame."""
        return self._R_world_board.T @ (self._R_world_grip @ reading)

    def grip_force(self) -> np.ndarray:
        """Force of the robot's grip on the board [N], in the board frame.

        The sensor reads the force between the grip body and the wrist, which the grip
        passes on to the board through the weld (it includes the grip's own 0.1 N).
        """
        return self._grip_sensor_in_board(self._grip_force)

    def grip_torque(self) -> np.ndarray:
        """Torque of the robot's grip on the board [Nm], in the board frame.

        When the holders disagree about the tilt, the grips carry it mostly as torque.
        """
        return self._grip_sensor_in_board(self._grip_torque)

    def joint_positions(self) -> np.ndarray:
        return self.data.ptr.qpos[self.arm_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.ptr.qvel[self.arm_qvel].copy()


class BoardTask(control.Task):
    """The cooperation task on one board.

    Args:
        info: Facts of the board scene.
        human: The partner on the human's edge; a :class:`LevelHuman` by default.
        reward: Maps the ball position (2,) [m] in the board frame to a reward; by default
            1 while the ball is on the board, 0 once it has left.
        random: Seed or generator for the ball's start jitter and the human.
        rate_limit: Tilt rate at |action| = 1 [rad/s].
        max_tilt: Largest commanded tilt [rad].
        control_timestep: [s].
    """

    def __init__(
        self,
        info: BoardInfo,
        human: Human | None = None,
        reward: RewardFn | None = None,
        random: int | np.random.Generator | None = None,
        rate_limit: float = RATE_LIMIT,
        max_tilt: float = MAX_TILT,
        control_timestep: float = CONTROL_TIMESTEP,
    ) -> None:
        self.rng = np.random.default_rng(random)
        self.info = info
        self.human = human if human is not None else LevelHuman()
        self.reward_fn = reward
        self.rate_limit = float(rate_limit)
        self.max_tilt = float(max_tilt)
        self.control_timestep = float(control_timestep)
        self.geometry = BoardGeometry(info.p_world_board, info.p_board_pivot_mid)
        self.ik = GripIK(Q_GRIP, dt=self.control_timestep)
        self.robot_target = np.zeros(2)
        self.human_target = np.zeros(2)
        self.action = np.zeros(2)
        self.human_action = np.zeros(2)
        self.joint_targets = Q_GRIP.copy()
        self.fell = False
        # Where the ball's centre may be, in the board frame [m]: over the plate (its
        # extent grown by the ball's radius) and not below the plate by a diameter.
        (x0, x1), (y0, y1) = np.asarray(info.plate_extent, dtype=float).tolist()
        r = float(info.ball_radius)
        self._ball_bounds = (x0 - r, x1 + r, y0 - r, y1 + r, -2.0 * r)
        self._observation: collections.OrderedDict[str, np.ndarray] | None = None
        self._arm: SimMico | None = None
        # Ball state after the last physics step, shared by termination, reward and observation.
        self._ball: tuple[np.ndarray, np.ndarray] | None = None

    # -- dm_control hooks ---------------------------------------------------------------

    def initialize_episode(self, physics: BoardPhysics) -> None:
        with physics.reset_context():
            mujoco.mj_resetDataKeyframe(physics.model.ptr, physics.data.ptr, 0)
            jitter = self.rng.uniform(-BALL_START_JITTER, BALL_START_JITTER, size=2)
            qadr = physics.model.ptr.jnt_qposadr[physics.model.ptr.joint("ball").id]
            physics.data.ptr.qpos[qadr : qadr + 2] += jitter
        self.robot_target[:] = 0.0
        self.human_target[:] = 0.0
        self.action[:] = 0.0
        self.human_action[:] = 0.0
        self.joint_targets = physics.joint_positions()
        self.ik.reset(self.joint_targets)
        self.fell = False
        self.human.reset(self.rng)
        self._observation = None
        self._ball = None

    def before_step(self, action: np.ndarray, physics: BoardPhysics) -> None:
        q_ik = self.command_robot(action)  # checks the action before anything moves
        self.command_human(physics)
        # The twin's arm is driven through the same Arm interface as the real one.
        self.joint_targets = self.arm(physics).send_targets(q_ik)

    def arm(self, physics: BoardPhysics) -> SimMico:
        """The simulated MICO of ``physics`` behind the :class:`~robots.mico.arm.Arm` interface."""
        if self._arm is None or self._arm.physics is not physics:
            self._arm = SimMico(physics, ARM_PREFIX, control_dt=self.control_timestep)
            self._arm.connect()
        return self._arm

    def command_robot(self, action: np.ndarray) -> np.ndarray:
        """Integrates the robot's rate command and returns the arm's joint targets [rad].

        The targets come from one mink IK step toward the pose the robot's pivot has on a
        board at the robot's target angles, clipped to the joint ranges and speed limits.
        """
        self.action = check_action(action, "robot")
        dt = self.control_timestep
        # ndarray.clip is np.clip without its dispatch layers (the same ufunc, the same bits).
        self.robot_target = (self.robot_target + self.rate_limit * dt * self.action).clip(
            -self.max_tilt, self.max_tilt
        )
        p_tool, R_tool = self.geometry.T_world_frame(
            self.robot_target, self.info.p_board_robot_grip, self.info.R_board_robot_grip
        )
        # mink's limits keep each step inside the joint ranges and speed limits; the arm
        # (SimMico, CanMico) clips once more against its measured position before sending.
        self.joint_targets = self.ik.step(p_tool, R_tool)
        return self.joint_targets

    def command_human(self, physics: BoardPhysics) -> None:
        """Asks the human for its command and moves the hand to its target pose."""
        observation = self.latest_observation(physics)
        self.human_action = check_action(self.human.act(observation), "human")
        self.human_target = (
            self.human_target + self.rate_limit * self.control_timestep * self.human_action
        ).clip(-self.max_tilt, self.max_tilt)
        p_hand, R_hand = self.geometry.T_world_frame(
            self.human_target, self.info.p_board_human_grip, _IDENTITY
        )
        physics.hand_pos[:] = p_hand
        mujoco.mju_mat2Quat(physics.hand_quat, R_hand.reshape(-1))
        self._observation = None
        self._ball = None

    def after_step(self, physics: BoardPhysics) -> None:
        self._ball = physics.ball_in_board()
        x, y, z = self._ball[0].tolist()
        x_min, x_max, y_min, y_max, z_min = self._ball_bounds
        off_plate = not (x_min <= x <= x_max and y_min <= y <= y_max)
        self.fell = self.fell or off_plate or z < z_min

    def action_spec(self, physics: BoardPhysics) -> specs.BoundedArray:
        return specs.BoundedArray(
            shape=(2,), dtype=np.float64, minimum=-1.0, maximum=1.0, name="roll_pitch_rate"
        )

    def latest_observation(self, physics: BoardPhysics) -> collections.OrderedDict:
        """The observation of the current step: the one the policy was given, computed once
        per step and shared by the human and the recording."""
        return self._observation or self.get_observation(physics)

    def get_observation(self, physics: BoardPhysics) -> collections.OrderedDict:
        p_ball, v_ball = self._ball if self._ball is not None else physics.ball_in_board()
        obs = collections.OrderedDict(
            ball_position=p_ball[:2],
            ball_velocity=v_ball[:2],
            board_angles=physics.board_angles(),
            human_action=self.human_action.copy(),
            grip_force=physics.grip_force(),
        )
        self._observation = obs
        return obs

    def get_reward(self, physics: BoardPhysics) -> float:
        if self.reward_fn is None:
            return 0.0 if self.fell else 1.0
        p_ball = self._ball[0] if self._ball is not None else physics.ball_in_board()[0]
        return float(self.reward_fn(p_ball[:2]))

    def get_termination(self, physics: BoardPhysics) -> float | None:
        if self.fell:
            return 0.0
        if self.human.wants_to_stop:
            return 1.0
        return None
