"""The partners and wrappers that pretrain Fixed's holder (``scripts/pretrain_fixed.py``).

The paper's baseline is a pretrained policy that keeps the ball in the board's centre;
these make the holder robust to a real partner: a partner who sometimes pushes
(:class:`SometimesPushing`), a bonus for yielding to the push (:class:`AgreementBonus`),
and balls that start scattered or thrown (:class:`ScatteredStart`).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import twin
from control.board import CONTROL_TIMESTEP
from control.human import Human, LevelHuman, Observation
from twin.gym_env import flatten
from twin.policies import load_sb3_policy
from twin.recording import EpisodeRecording
from twin.run import run_episode
from twin.task import EPISODE_STEPS


class PushingHuman(Human):
    """Holds the board level and pushes it at random: ``-gain * angles + n(t)``, clipped.

    ``n`` is an Ornstein-Uhlenbeck process per axis (stationary std ``push``,
    correlation time ``tau`` [s]), restarted at 0 each episode.
    """

    def __init__(self, push: float = 0.6, tau: float = 1.0, gain: float = 5.0, dt: float = CONTROL_TIMESTEP) -> None:
        self.push, self.gain = push, gain
        self.decay = np.exp(-dt / tau)
        self.random = np.random.default_rng(0)
        self.noise = np.zeros(2)

    def reset(self, random: np.random.Generator) -> None:
        self.random = random
        self.noise = np.zeros(2)

    def act(self, observation: Observation) -> np.ndarray:
        kick = self.push * np.sqrt(1.0 - self.decay**2) * self.random.standard_normal(2)
        self.noise = self.decay * self.noise + kick
        angles = np.asarray(observation["board_angles"], dtype=float)
        return np.clip(-self.gain * angles + self.noise, -1.0, 1.0)


class SometimesPushing(Human):
    """Each episode, a :class:`PushingHuman` with probability ``share``, else level-holding."""

    def __init__(self, share: float, push: float) -> None:
        self.share = share
        self.level, self.pushing = LevelHuman(), PushingHuman(push=push)
        self.active: Human = self.level

    def reset(self, random: np.random.Generator) -> None:
        self.active = self.pushing if random.uniform() < self.share else self.level
        self.active.reset(random)

    def act(self, observation: Observation) -> np.ndarray:
        return self.active.act(observation)


class AgreementBonus(gym.Wrapper):
    """Blends each step's reward with the robot's agreement with the partner's command.

    ``(1 - weight) * r + weight * agree``, ``agree`` = (1 + cos of the angle between
    the two (roll, pitch) commands) / 2, and 1 while the partner is idle (``|a_h| <
    idle``) or the robot is. A fall keeps the fall penalty. It rewards a holder for
    yielding to a partner's push rather than fighting it.
    """

    def __init__(self, env: gym.Env, weight: float, idle: float = 0.1) -> None:
        super().__init__(env)
        self.weight, self.idle = weight, idle

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info.get("fell", False):
            return obs, reward, terminated, truncated, info
        a_h = self.env.unwrapped.task.human_action
        a_r = np.asarray(action, dtype=float)
        n_h, n_r = float(np.linalg.norm(a_h)), float(np.linalg.norm(a_r))
        agree = 1.0 if n_h < self.idle or n_r < 1e-6 else 0.5 * (1.0 + float(a_h @ a_r) / (n_h * n_r))
        return obs, (1.0 - self.weight) * reward + self.weight * agree, terminated, truncated, info


class ScatteredStart(gym.Wrapper):
    """Starts a share of the episodes with the ball at rest anywhere on the board.

    A policy that only ever saw the ball near its start answers a ball that a human
    pushed away with arbitrary tilts (and drops it off the open board); from scattered
    starts it learns to bring the ball back from anywhere.

    With ``speed`` > 0 the scattered ball is thrown: it starts rolling (without slip)
    in a random direction at a speed drawn uniformly from [0, ``speed``], so the holder
    also learns to catch a ball that a partner's jerk sent toward an edge.

    Args:
        env: A :class:`twin.BoardEnv`.
        share: Share of the episodes that start scattered.
        margin: Distance from the edges of the ball's reachable extent [m].
        speed: Largest speed of a scattered ball [m/s]; 0: at rest.
    """

    def __init__(self, env: gym.Env, share: float = 0.5, margin: float = 0.03, speed: float = 0.0) -> None:
        super().__init__(env)
        self.share, self.margin, self.speed = share, margin, speed

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.np_random.uniform() >= self.share:
            return obs, info
        task, physics = self.env.unwrapped.task, self.env.unwrapped.physics
        extent = task.info.ball_extent
        target = self.np_random.uniform(extent[:, 0] + self.margin, extent[:, 1] - self.margin)
        model, data = physics.model.ptr, physics.data.ptr
        adr = model.jnt_qposadr[model.joint("ball").id]
        # The board is level at reset, its axes the world's (as for the start's jitter).
        data.qpos[adr : adr + 2] += target - task.info.p_board_ball_start[:2]
        if self.speed > 0:
            heading = self.np_random.uniform(0.0, 2.0 * np.pi)
            v_xy = self.np_random.uniform(0.0, self.speed) * np.array([np.cos(heading), np.sin(heading)])
            radius = float(model.geom_size[model.geom("ball").id][0])
            dof = model.jnt_dofadr[model.joint("ball").id]
            # Free joint: linear velocity (world), then angular velocity; rolling means
            # v = omega x (radius z), so omega = (-v_y, v_x, 0) / radius.
            data.qvel[dof : dof + 3] = [v_xy[0], v_xy[1], 0.0]
            data.qvel[dof + 3 : dof + 6] = [-v_xy[1] / radius, v_xy[0] / radius, 0.0]
        mujoco.mj_forward(model, data)
        return flatten(task.get_observation(physics)), info


def hold_distances(path: Path, board: str, seed: int, human: Human, steps: int = EPISODE_STEPS) -> np.ndarray:
    """The ball's distance [m] from its start at each step of one episode of the saved policy."""
    env = twin.load(board, seed=seed, human=human, steps=steps)
    recording = EpisodeRecording(env)
    run_episode(env, load_sb3_policy(path), recording=recording)
    start = env.task.info.p_board_ball_start[:2]
    return np.linalg.norm(recording.recorder.arrays()["ball_position"] - start, axis=1)
