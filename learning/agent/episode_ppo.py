"""PPO that learns between episodes: one episode's experience, then one update from it.

``model.learn`` collects a fixed horizon (``n_steps``) and updates when it is full, in the
middle of an episode if that is where the horizon ends. A person at the board cannot wait
while the policy updates mid-episode, so a live session collects each episode whole with
:class:`EpisodeRollout` (the same policy call, action clipping and time-limit
bootstrapping as ``OnPolicyAlgorithm.collect_rollouts``) and runs PPO's own ``train`` on
that episode when it has ended, while the person waits.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import obs_as_tensor

from learning.errors import InvalidParameterError


class EpisodeRollout:
    """Collects one episode of ``model``'s stochastic policy; :meth:`learn` updates from it.

    Use: ``action = rollout.act(obs)``, step the environment, ``rollout.record(...)``;
    after the episode's last step, :meth:`learn`.
    """

    def __init__(self, model: PPO) -> None:
        self.model = model
        self._obs: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._values: list[torch.Tensor] = []
        self._log_probs: list[torch.Tensor] = []
        self._rewards: list[float] = []
        self._last_obs: np.ndarray | None = None
        self._terminated = False
        model.policy.set_training_mode(False)

    def __len__(self) -> int:
        return len(self._rewards)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action sampled for ``obs``, clipped to the action space (as PPO does)."""
        with torch.no_grad():
            actions, values, log_probs = self.model.policy(obs_as_tensor(obs[None], self.model.device))
        action = actions.cpu().numpy()
        self._obs.append(np.array(obs, copy=True))
        self._actions.append(action[0])
        self._values.append(values)
        self._log_probs.append(log_probs)
        space = self.model.action_space
        return np.clip(action[0], space.low, space.high)

    def record(self, reward: float, next_obs: np.ndarray, terminated: bool, truncated: bool) -> None:
        """The outcome of the latest :meth:`act`: reward, next observation, how it ended."""
        if truncated and not terminated:
            # The time limit cut the episode: bootstrap with the value of where it stopped.
            with torch.no_grad():
                value = self.model.policy.predict_values(obs_as_tensor(next_obs[None], self.model.device))
            reward = float(reward) + self.model.gamma * float(value[0, 0])
        self._rewards.append(float(reward))
        self._last_obs = np.array(next_obs, copy=True)
        self._terminated = bool(terminated)

    def learn(self) -> int:
        """One PPO update (``n_epochs`` passes of ``batch_size``) on the episode; returns
        the steps learned from.

        Raises:
            InvalidParameterError: If the episode has no recorded step.
        """
        n = len(self._rewards)
        if n == 0 or self._last_obs is None:
            raise InvalidParameterError("An episode's update needs at least one recorded step; got none.")
        model = self.model
        buffer = RolloutBuffer(
            n, model.observation_space, model.action_space, device=model.device,
            gamma=model.gamma, gae_lambda=model.gae_lambda, n_envs=1,
        )
        for t in range(n):
            buffer.add(
                self._obs[t][None], self._actions[t][None], np.array([self._rewards[t]]),
                np.array([t == 0]), self._values[t], self._log_probs[t],
            )
        with torch.no_grad():
            last_value = model.policy.predict_values(obs_as_tensor(self._last_obs[None], model.device))
        # A time-limit end was bootstrapped in record(); either way the episode is over.
        buffer.compute_returns_and_advantage(last_values=last_value, dones=np.array([True]))
        model.rollout_buffer = buffer
        model.num_timesteps += n
        model.train()
        model.policy.set_training_mode(False)
        return n
