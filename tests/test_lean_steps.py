"""The lean policy passes give SB3's actions, values and log-probabilities to the bit, and
the lean vector environment SB3's observations."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from learning.agent.lean_steps import LeanPolicy, LeanVecEnv, lean_forward
from learning.agent.ppo import BoardState, load_ppo, make_ppo
from learning.study.config import pretrained_policy_path
from twin.gym_env import BoardEnv


@pytest.fixture(scope="module")
def env():
    return BoardEnv("open", steps=50)


def _observations(env, n: int = 64) -> torch.Tensor:
    rng = np.random.default_rng(3)
    return torch.as_tensor(rng.normal(0.0, 0.2, (n, *env.observation_space.shape)).astype(np.float32))


def _sb3(policy: ActorCriticPolicy, method: str, *args, **kwargs):
    """``method`` of SB3's own class on ``policy``."""
    return getattr(ActorCriticPolicy, method)(policy, *args, **kwargs)


@pytest.mark.parametrize("which", ["pretrained", "fresh"])
def test_a_rollout_step_samples_the_same_action_value_and_log_probability_as_sb3(env, which):
    model = load_ppo(pretrained_policy_path("open"), env) if which == "pretrained" else make_ppo(env, seed=1)
    policy = model.policy
    assert type(policy) is LeanPolicy
    for obs in _observations(env).split(1):
        for deterministic in (False, True):
            torch.manual_seed(7)
            lean = policy(obs, deterministic=deterministic)
            after_lean = torch.get_rng_state()
            torch.manual_seed(7)
            with torch.no_grad():
                ours = [t.clone() for t in policy(obs, deterministic=deterministic)]
            torch.manual_seed(7)
            sb3 = _sb3(policy, "forward", obs, deterministic=deterministic)
            assert torch.equal(torch.get_rng_state(), after_lean)  # one draw per action, as SB3's
            for a, b, c in zip(lean, ours, sb3):
                assert a.shape == c.shape and torch.equal(a, c) and torch.equal(b, c)


def test_predict_gives_sb3s_action_in_both_modes_and_after_an_update(env):
    model = make_ppo(env, seed=2)
    policy = model.policy
    obs = _observations(env, 8)
    with torch.no_grad():
        for p in policy.parameters():  # a learning step moves every weight in place
            p.add_(0.01)
    for deterministic in (False, True):
        torch.manual_seed(11)
        lean = policy._predict(obs, deterministic=deterministic)
        torch.manual_seed(11)
        sb3 = _sb3(policy, "_predict", obs, deterministic=deterministic)
        assert torch.equal(lean, sb3)
    torch.manual_seed(5)
    action, _ = model.predict(obs[0].numpy())
    torch.manual_seed(5)
    policy.__class__ = ActorCriticPolicy
    expected, _ = model.predict(obs[0].numpy())
    assert np.array_equal(action, expected)


def test_a_lean_policy_copies_and_pickles_with_its_own_weights(env):
    policy = make_ppo(env, seed=4).policy
    twin = copy.deepcopy(policy)
    with torch.no_grad():
        for p in twin.parameters():
            p.mul_(2.0)
    obs = _observations(env, 4)
    a, b = policy(obs, deterministic=True), twin(obs, deterministic=True)
    assert not torch.equal(a[0], b[0])
    again = pickle.loads(pickle.dumps(twin))
    assert type(again) is LeanPolicy and torch.equal(again(obs, deterministic=True)[0], b[0])


def test_a_policy_of_another_shape_stays_sb3s(env):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.ReLU}, device="cpu")
    assert not lean_forward(model.policy, BoardState)
    assert type(model.policy) is ActorCriticPolicy


def test_the_lean_vector_environment_steps_through_sb3s_observations_as_copies(env):
    model = make_ppo(BoardEnv("walled", steps=30), seed=0)
    lean = model.env
    assert type(lean) is LeanVecEnv
    plain = DummyVecEnv([lambda: BoardEnv("walled", steps=30)])
    lean.seed(5), plain.seed(5)
    a, b = lean.reset(), plain.reset()
    for k in range(40):  # past an episode's end and its reset
        action = np.array([[0.3 * np.sin(k), -0.2]], dtype=np.float32)
        assert a.dtype == b.dtype and np.array_equal(a, b)
        (a, ra, da, ia), (b, rb, db, ib) = lean.step(action), plain.step(action)
        assert np.array_equal(ra, rb) and np.array_equal(da, db)
    before = a.copy()
    lean.step(np.zeros((1, 2), dtype=np.float32))
    assert np.array_equal(a, before)  # a copy, not the buffer
