"""Rehearsal: between two episodes with the partner, the robot practises on the twin.

After Algorithm 1's reward update, :class:`Rehearsal` fits a :class:`learning.agent.partner_model.PartnerModel`
on the session's recorded episodes so far and runs PPO (Table I) for a budget of twin
steps with that model as the partner and the session's current reward map. The rehearsing
PPO agent shares the session agent's policy object (network and Adam state), so the next
episode with the partner starts from the rehearsed policy; its own rollout buffer keeps
the two experience streams apart.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from typing import Any, Mapping, Sequence

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from learning.errors import InvalidParameterError, PartnerFitError
from learning.agent.goal_frame import GoalFrame
from learning.agent.partner_model import fit_partner, held_out_r2
from learning.agent.ppo import PPOConfig, make_ppo
from learning.agent.reward_env import RewardMapEnv, StateReward
from twin.gym_env import BoardEnv

MAX_REHEARSAL_STEPS = 200_000  # twin steps per rehearsal; more is hours per session
# Twin copies a rehearsal steps side by side (one SB3 DummyVecEnv, one process): batching
# the policy's forward passes makes a rehearsal faster on one core (docs/rehearsal.md).
REHEARSAL_COPIES = 4


def check_rehearsal_steps(steps: object) -> int:
    """Returns ``steps`` if it is an integer in [0, :data:`MAX_REHEARSAL_STEPS`], else raises."""
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not (
        0 <= steps <= MAX_REHEARSAL_STEPS
    ):
        raise InvalidParameterError(
            f"rehearsal_steps must be an integer from 0 (off) to {MAX_REHEARSAL_STEPS}; got {steps!r}."
        )
    return int(steps)


class Rehearsal:
    """PPO on the twin with a partner model, sharing ``model``'s policy.

    Args:
        model: The session's agent; its policy is the one rehearsed.
        board: The twin's board.
        steps: Twin steps per rehearsal (PPO collects whole horizons, so it runs up to
            ``config.n_steps - 1`` more).
        episode_steps: Control steps of a rehearsal episode (the session's).
        start: Where the pretrained policy holds the ball (x, y) [m] (the goal frame's start).
        seed: Seeds the rehearsals; rehearsal k uses ``seed + k``.
        config: PPO hyperparameters; the horizon ``n_steps`` is split among the copies,
            so each update still learns from ``n_steps`` twin steps.
        copies: Twins stepped side by side, each with its own partner model's noise.
    """

    def __init__(
        self,
        model: PPO,
        board: str,
        steps: int,
        episode_steps: int,
        start: Sequence[float],
        seed: int,
        config: PPOConfig = PPOConfig(),
        copies: int = REHEARSAL_COPIES,
    ) -> None:
        self.steps = check_rehearsal_steps(steps)
        if not (isinstance(copies, int) and 1 <= copies <= config.n_steps):
            raise InvalidParameterError(f"copies must be an integer in [1, n_steps = {config.n_steps}]; got {copies!r}.")
        self.seed = int(seed)
        self.count = 0
        self.frames = [
            GoalFrame(RewardMapEnv(BoardEnv(board, steps=episode_steps), _no_reward), start)
            for _ in range(copies)
        ]
        vec_env = DummyVecEnv([lambda frame=frame: frame for frame in self.frames])
        split = dataclasses.replace(config, n_steps=config.n_steps // copies)
        self.agent = make_ppo(vec_env, split, seed=self.seed)
        self.agent.policy = model.policy
        self.model = model

    def __call__(
        self, episodes: Sequence[Mapping[str, np.ndarray]], reward: StateReward, goal: Sequence[float]
    ) -> dict[str, Any]:
        """Rehearses once on the session's ``episodes`` so far, with ``reward`` and the
        policy's current ``goal`` (x, y) [m].

        Returns:
            ``rehearsal_steps`` (twin steps run; 0 if the episodes are too short to fit a
            partner), ``rehearsal_seconds`` [s] and ``partner_r2`` (held-out R^2 per axis
            on the latest episode, or None if it is too short to hold out a tail).
        """
        start = time.perf_counter()
        try:
            r2: list[float] | None = held_out_r2(episodes)
        except PartnerFitError:
            r2 = None
        try:
            partner = fit_partner(episodes)
        except PartnerFitError:
            return {"rehearsal_steps": 0, "rehearsal_seconds": 0.0, "partner_r2": r2}
        for frame in self.frames:
            frame.unwrapped.task.human = copy.copy(partner)  # each copy its own noise
            frame.env.set_reward(reward)
            frame.set_goal(goal)
        self.agent.set_random_seed(self.seed + self.count)
        self.count += 1
        self.agent.learn(total_timesteps=self.steps, reset_num_timesteps=True)
        self.model.policy.set_training_mode(False)
        return {
            "rehearsal_steps": int(self.agent.num_timesteps),
            "rehearsal_seconds": time.perf_counter() - start,
            "partner_r2": r2,
        }


def _no_reward(states: np.ndarray) -> np.ndarray:
    """The reward before the first :meth:`Rehearsal.__call__` sets the session's."""
    return np.zeros(len(states))
