"""``import twin`` registers both boards with gymnasium, and they pass the env checkers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import twin


@pytest.mark.parametrize("env_id", ["twin/WalledBoard-v0", "twin/OpenBoard-v0"])
def test_registered_boards_pass_gymnasium_and_stable_baselines3_checkers(env_id):
    env = gym.make(env_id)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert np.isfinite(reward) and not terminated and not truncated
    env.close()


def test_a_gym_episode_is_truncated_after_its_steps():
    env = twin.BoardEnv("walled", steps=5)
    env.reset(seed=0)
    for _ in range(4):
        *_, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        assert not (terminated or truncated)
    *_, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
    assert truncated and not terminated


def test_the_same_reset_seed_gives_the_same_start():
    env = twin.BoardEnv("open")
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    np.testing.assert_array_equal(a, b)
