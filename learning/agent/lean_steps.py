"""stable-baselines3's per-step work with fewer layers, the same numbers: the policy's
forward passes and the vector environment's copy of each observation.

PPO calls its policy once per control step: ``policy(obs)`` for each rollout step (the
action, its value and log-probability) and ``policy._predict`` behind ``predict`` (the
fixed method and every validation episode). stable-baselines3 runs each through about
fifteen ``nn.Module`` calls, a :class:`torch.distributions.Normal` and SB3's distribution
object; on this 64 x 64 network most of such a call is those layers, not arithmetic.

:func:`lean_forward` makes one policy a :class:`LeanPolicy`, whose two methods run the
same torch operations in the same order on the same tensors (``F.linear`` for
``nn.Linear``, ``torch.tanh`` for ``nn.Tanh``, the Normal's sample and log-density as torch
writes them, one draw of torch's generator per action as ``rsample`` makes it), so every
action, value and log-probability is the same to the bit (``tests/test_lean_steps.py``
holds them to SB3's with ``torch.equal``). A policy of another shape (another features
extractor or activation, state-dependent noise, squashed actions) stays SB3's.

:func:`lean_vec_env` makes PPO's one-environment ``DummyVecEnv`` a :class:`LeanVecEnv`,
which hands out each step's observation as ``ndarray.copy`` of its buffer instead of
``copy.deepcopy`` of the buffer's dict (the same array, without deepcopy's layers).
"""

from __future__ import annotations

import math

import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from torch import nn
from torch.nn import functional as F

# Normal.log_prob's constant, written as torch writes it.
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def lean_forward(policy: ActorCriticPolicy, extractor_type: type[nn.Module]) -> bool:
    """Makes ``policy`` a :class:`LeanPolicy` where its shape allows; returns whether it is
    one (idempotent).

    Args:
        policy: An SB3 actor-critic policy.
        extractor_type: Its features extractor's class, whose ``forward`` is
            ``observations[..., columns] / scale`` (:class:`learning.agent.ppo.BoardState`).
    """
    if type(policy) is LeanPolicy:
        return True
    if not _lean_shape(policy, extractor_type):
        return False
    policy.__class__ = LeanPolicy  # the same object and state; pickles and copies as a class
    return True


class LeanPolicy(ActorCriticPolicy):
    """:class:`ActorCriticPolicy` whose per-step ``forward`` and ``_predict`` run SB3's
    operations without its layers (made only by :func:`lean_forward`)."""

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        x = self._features(obs)
        latent_pi = _run(self.mlp_extractor.policy_net, x)
        latent_vf = _run(self.mlp_extractor.value_net, x)
        values = F.linear(latent_vf, self.value_net.weight, self.value_net.bias)
        mean, std = self._mean_and_std(latent_pi)
        actions = mean if deterministic else _sample(mean, std)
        # Normal.log_prob, then sum_independent_dims over the action's axis.
        var = std**2
        log_prob = -((actions - mean) ** 2) / (2 * var) - std.log() - _LOG_SQRT_2PI
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob.sum(dim=1)

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        mean, std = self._mean_and_std(_run(self.mlp_extractor.policy_net, self._features(observation)))
        return mean if deterministic else _sample(mean, std)

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        # preprocess_obs of a Box space (obs.float()), then the extractor's forward.
        extractor = self.features_extractor
        return obs.float()[..., extractor.columns] / extractor.scale

    def _mean_and_std(self, latent_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # DiagGaussianDistribution.proba_distribution; Normal's broadcast_all is a no-op on
        # these two tensors of one shape.
        mean = F.linear(latent_pi, self.action_net.weight, self.action_net.bias)
        return mean, torch.ones_like(mean) * self.log_std.exp()


def _sample(mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    # Normal.rsample: loc + eps * scale, eps one draw of torch's generator.
    eps = torch.empty(mean.shape, dtype=mean.dtype, device=mean.device).normal_()
    return mean + eps * std


def _lean_shape(policy: nn.Module, extractor_type: type[nn.Module]) -> bool:
    """Whether the lean passes are SB3's for ``policy``: the shared extractor, Linear and
    Tanh layers, a diagonal Gaussian without state-dependent noise or squashing."""
    if not (
        type(policy) is ActorCriticPolicy
        and policy.share_features_extractor
        and type(policy.features_extractor) is extractor_type
        and type(policy.action_dist) is DiagGaussianDistribution
        and not policy.use_sde
        and not policy.squash_output
        and type(policy.action_net) is nn.Linear
        and type(policy.value_net) is nn.Linear
    ):
        return False
    nets = (policy.mlp_extractor.policy_net, policy.mlp_extractor.value_net)
    return all(
        type(net) is nn.Sequential and all(type(m) in (nn.Linear, nn.Tanh) for m in net) for net in nets
    )


def _run(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    # nn.Linear.forward is F.linear(x, weight, bias), nn.Tanh.forward torch.tanh(x).
    for module in net:
        x = F.linear(x, module.weight, module.bias) if type(module) is nn.Linear else torch.tanh(x)
    return x


def lean_vec_env(env: VecEnv | None) -> None:
    """Makes ``env`` a :class:`LeanVecEnv` if it is SB3's ``DummyVecEnv`` over one Box
    observation (idempotent; any other environment stays as it is)."""
    if type(env) is DummyVecEnv and isinstance(env.observation_space, spaces.Box) and env.keys == [None]:
        env.__class__ = LeanVecEnv


class LeanVecEnv(DummyVecEnv):
    """``DummyVecEnv`` whose observations are copies of its buffer made by ``ndarray.copy``
    (made only by :func:`lean_vec_env`)."""

    def _obs_from_buf(self):
        # dict_to_obs of a Box space is the buffer's one array; deepcopy of a C-ordered
        # array is this copy.
        return self.buf_obs[None].copy()
