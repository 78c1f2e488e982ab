"""Algorithm 1's learning, and nothing else: the reward over the board, the goal, the policy.

A :class:`Learner` holds the grid over the ball's states, the SMBI/EVL model and the reward
map the policy learns from (rescaled by ``reward_shape``), the goal frame the policy sees
the ball in, the PPO policy and, with ``rehearsal_steps``, its rehearsal on the twin. It
learns from an episode held in memory (:meth:`Learner.learn_from`) and knows no folder,
viewer or callback: a driver (:mod:`learning.study.session`, :mod:`learning.study.live`,
:mod:`learning.study.arm_session`) saves what it learned and shows it::

    learner = Learner(config, board_env, record=lambda env: EpisodeLog(env, ...))
    new_map = learner.learn_from(episode)   # lines 5-9: None for fixed or an unseen ball
    figures = learner.rehearse()            # line 10's extra PPO steps on the twin
    learner.reward, learner.goal, learner.policy
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from learning.agent.arbitrated_env import ArbitratedEnv
from learning.agent.authority import goal_confidence
from learning.agent.goal_frame import GoalFrame, PartnerGoalFrame, climbed_peak, map_peak, partner_intended_goal
from learning.agent.ppo import load_ppo
from learning.agent.rehearsal import Rehearsal
from learning.agent.reward_env import RewardMapEnv, StateReward, shape_reward, start_reward
from learning.evl.grid import StateGrid
from learning.evl.model import EvlModel
from learning.evl.reward import RewardMap, learns_reward
from learning.evl.smbi import Smbi
from learning.study.config import SessionConfig, pretrained_policy_path
from twin.recording import Episode


GRID_SHAPE = (64, 64)


@dataclasses.dataclass(frozen=True)
class GridMap:
    """A reward over the learner's grid as it is saved (``reward_maps/map_NNNN.npz``).

    Attributes:
        grid: The grid the values lie on.
        values: The reward per grid cell, of the grid's shape.
        method: "evl", "bayes", "fixed" or "oracle".
        episodes: The episodes it was learned from.
        distributions: The distributions it was built from (prior, posterior, features).
    """

    grid: StateGrid
    values: np.ndarray
    method: str
    episodes: int
    distributions: dict[str, np.ndarray]

    @classmethod
    def of(cls, reward: RewardMap) -> GridMap:
        """An EVL model's map with its prior, posterior and features."""
        features = {f"feature_{k}": v for k, v in reward.features.items()}
        return cls(
            reward.grid, reward.values, reward.method, reward.episodes,
            {"prior": reward.prior, "posterior": reward.posterior, **features},
        )  # fmt: skip


def ball_unseen(episode: Episode) -> bool:
    """Whether the camera measured the episode's ball in none of its steps (a recording of
    the arm; the twin's measure nothing and are never unseen)."""
    seen = episode.arrays.get("ball_seen")
    return seen is not None and not np.any(np.asarray(seen) > 0)


def left_ball(episode: Episode, otherwise: np.ndarray) -> np.ndarray:
    """Where the partner left the ball: the episode's mean ball position (Eq. 11) [m], or
    ``otherwise`` where the camera's gaps leave it undefined."""
    xy = np.asarray(episode["ball_position"], dtype=float)[:, :2]
    seen = np.all(np.isfinite(xy), axis=1)
    return xy[seen].mean(axis=0) if seen.any() else otherwise


class Learner:
    """Algorithm 1's learning for one session: line 1's reward, lines 5-9 after each
    episode, line 10's policy.

    Made, a learner has its start reward (:attr:`start_map`) on its environment and the
    starting policy loaded on it.

    Args:
        config: The session.
        board_env: The training episodes' :class:`twin.BoardEnv` (or the arm's of its face).
        record: Wraps the learner's environment (the board, the reward, the goal frame)
            in what the driver adds (the recording); the policy plays the result.
        policy_path: The starting policy; default the board's pretrained ``fixed`` one.
    """

    def __init__(
        self,
        config: SessionConfig,
        board_env: gym.Env,
        record: Callable[[gym.Env], gym.Env] = lambda env: env,
        policy_path: str | os.PathLike[str] | None = None,
    ) -> None:
        torch.set_num_threads(1)  # a study runs one session per core
        self.config = config
        info = board_env.unwrapped.task.info
        self.grid = StateGrid.from_extent(info.ball_extent.tolist(), GRID_SHAPE)
        # The goal prior of section IV-A: a 2-D Gaussian around the ball's start.
        self.smbi = Smbi(self.grid, prior_center=tuple(float(c) for c in info.p_board_ball_start[:2]))
        self.evl: EvlModel | None = None
        start = self._start_reward(board_env)
        # Arbitration (evl and bayes): the robot follows the partner's push while unsure.
        self.arbiter = ArbitratedEnv(board_env) if self.evl is not None and config.arbitration != "off" else None
        self.reward_env = RewardMapEnv(self.arbiter or board_env, start)
        self.start_xy = info.p_board_ball_start[:2]
        self.frame = self._goal_frame(self.reward_env)
        self.env = record(self.frame)
        self.model = load_ppo(
            policy_path or pretrained_policy_path(config.board, config.policies), self.env, config.ppo
        )
        self.rehearsal: Rehearsal | None = None
        if self.evl is not None and config.rehearsal_steps > 0:
            self.rehearsal = Rehearsal(
                self.model, config.board, config.rehearsal_steps, config.steps, self.start_xy,
                config.seed, config.ppo,
            )
        self.model.set_random_seed(config.seed)  # after the rehearsal's set-up draws its own
        self.episodes: list[Episode] = []  # what a rehearsal's partner model is fitted on

    def _start_reward(self, board_env: gym.Env) -> StateReward:
        """Line 1: ``evl`` and ``bayes``: the EVL model's reward before any episode (its
        prior); ``fixed``: the pretraining reward (:func:`learning.agent.reward_env.start_reward`)."""
        config = self.config
        if learns_reward(config.method):
            self.evl = EvlModel(
                self.grid, method=config.method, memory=config.memory,
                posterior_memory=config.posterior_memory, smbi=self.smbi,
            )
            self.start_map = GridMap.of(self.evl.reward)
            return shape_reward(self.evl.reward, config.reward_shape)
        reward = start_reward(board_env)
        xx, yy = np.meshgrid(self.grid.x_centers, self.grid.y_centers, indexing="ij")
        values = reward(np.stack([xx, yy], axis=-1))
        self.start_map = GridMap(self.grid, values, "fixed", 0, {"prior": self.smbi.prior().distribution})
        return reward

    def _goal_frame(self, env: gym.Env) -> GoalFrame:
        """The frame the policy sees the ball in on ``env``: ``oracle`` at the partner's
        intended goal (:class:`PartnerGoalFrame`), the others at the start until they learn."""
        if self.config.method == "oracle":
            return PartnerGoalFrame(env, self.start_xy, partner_intended_goal(env))
        return GoalFrame(env, self.start_xy)

    @property
    def policy(self):
        """The PPO model the robot acts with (stable-baselines3)."""
        return self.model

    @property
    def reward(self) -> StateReward:
        """The reward the policy learns from now (the latest map, rescaled)."""
        return self.reward_env.reward

    @property
    def goal(self) -> np.ndarray:
        """Where the policy holds the ball now, in the board frame [m]."""
        return self.frame.goal

    @property
    def current_map(self) -> GridMap:
        """The latest map as saved: the EVL model's, or for ``fixed`` the start's."""
        return GridMap.of(self.evl.reward) if self.evl is not None else self.start_map

    @property
    def confidence(self) -> float | None:
        """The confidence [0, 1] the robot's authority starts from (arbitration), or None
        when the robot always leads."""
        return None if self.arbiter is None else self.arbiter.confidence

    def learn_from(self, episode: Episode) -> RewardMap | None:
        """Lines 5-9 (``evl``, ``bayes``): the EVL model learns from the episode's ball
        trajectory; the reward and the policy's goal become the new map's. Returns the new
        map; None for ``fixed`` and for an episode whose ball the camera never saw."""
        if self.evl is None or ball_unseen(episode):
            return None
        new = self.evl.update(episode["ball_position"], float(episode.meta["control_timestep"]))
        self.reward_env.set_reward(shape_reward(new, self.config.reward_shape))
        if self.config.goal_frame:
            self.frame.set_goal(self._next_goal(new, episode))
        if self.arbiter is not None:
            self.arbiter.set_confidence(goal_confidence(self.evl.smbi, self.evl.posterior))
        if self.rehearsal is not None:
            self.episodes.append(episode)
        return new

    def _next_goal(self, new: RewardMap, episode: Episode) -> np.ndarray:
        """Where the frame holds the ball after ``new``: its peak, or (``goal_step``) the
        highest cell within the step of the last goal or of where the partner left the ball."""
        if self.config.goal_step is None:
            return map_peak(new)
        origin = self.frame.goal if self.config.climb_from == "goal" else left_ball(episode, self.frame.goal)
        return climbed_peak(new.grid, new.values, origin, self.config.goal_step)

    def rehearse(self, on_progress: Callable[[int], None] | None = None) -> dict[str, Any]:
        """Line 10's extra PPO steps on the twin with a partner model fitted on the
        episodes learned from; its figures ({} without a rehearsal)."""
        if self.rehearsal is None:
            return {}
        return self.rehearsal(self.episodes, self.reward, self.goal, on_progress=on_progress)

    def validation_env(self, env: gym.Env) -> GoalFrame:
        """``env`` as the frozen policy sees it in the validation: held at the latest goal
        (``oracle``: at the partner's intended goal)."""
        if self.config.method == "oracle":
            return self._goal_frame(env)
        if self.arbiter is not None:  # with the authority the session ended with
            env = ArbitratedEnv(env, self.arbiter.confidence, self.arbiter.parameters)
        return GoalFrame(env, self.start_xy, self.frame.goal)
