"""A short real session: PPO updates the evl and bayes policies, never the fixed one."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from learning.errors import LearningError
from learning.agent.ppo import PPOConfig, make_ppo
from learning.agent.reward_env import RewardMapEnv, StartReward
from learning.study.session import SessionConfig, run_session
from twin.errors import UnknownNameError
from twin.gym_env import BoardEnv
from twin.humans import make_subject
from twin.recording import episode_paths, read_episode

# Tiny horizons so that 2 episodes of 200 steps hold several PPO updates.
TINY = PPOConfig(n_steps=64, batch_size=32)


@pytest.fixture(scope="module")
def start_policy(tmp_path_factory):
    # Named as scripts/pretrain_fixed.py --out names it, so a session can take its folder.
    path = tmp_path_factory.mktemp("policy") / "fixed_walled.zip"
    make_ppo(BoardEnv("walled", steps=10), TINY, seed=0).save(path)
    return path


def _parameters(path):
    from stable_baselines3 import PPO

    return torch.nn.utils.parameters_to_vector(PPO.load(path, device="cpu").policy.parameters())


@pytest.fixture(scope="module")
def sessions(start_policy, tmp_path_factory):
    out = {}
    for method in ("evl", "bayes", "fixed"):
        # fixed finds the start policy through its folder, the learners through its path.
        config = SessionConfig(
            "walled", method, subject=1, seed=0, iterations=2, steps=200, validation_steps=200,
            ppo=TINY, policies=str(start_policy.parent) if method == "fixed" else None,
        )
        folder = tmp_path_factory.mktemp(method)
        path = None if method == "fixed" else start_policy
        out[method] = (run_session(config, folder, policy_path=path), folder)
    return out


@pytest.mark.timeout(240)
@pytest.mark.parametrize("method", ["evl", "bayes"])
@pytest.mark.slow
def test_learning_methods_change_the_policy_and_the_reward_map(sessions, start_policy, method):
    result, folder = sessions[method]
    assert not torch.equal(_parameters(start_policy), _parameters(folder / "policy.zip"))
    with np.load(folder / "reward_maps" / "map_0000.npz") as before, np.load(
        folder / "reward_maps" / "map_0001.npz"
    ) as after:
        assert str(after["method"]) == method and int(after["episodes"]) == 1
        assert np.max(np.abs(after["values"] - before["values"])) > 1.0


@pytest.mark.timeout(240)
@pytest.mark.parametrize("method", ["evl", "bayes"])
@pytest.mark.slow
def test_learning_methods_hold_the_ball_toward_the_peak_of_the_last_map(sessions, method):
    result, folder = sessions[method]
    start = result.iterations[0]["policy_goal"]  # the first episode holds the start
    for row, n in zip(result.iterations[1:], range(1, len(result.iterations))):
        with np.load(folder / "reward_maps" / f"map_{n:04d}.npz") as m:
            i, j = np.unravel_index(np.argmax(m["values"]), m["values"].shape)
            x = np.linspace(*m["x_range"], m["values"].shape[0] + 1)
            y = np.linspace(*m["y_range"], m["values"].shape[1] + 1)
        np.testing.assert_allclose(row["policy_goal"], [(x[i] + x[i + 1]) / 2, (y[j] + y[j + 1]) / 2])
    assert result.iterations[-1]["policy_goal"] != start


@pytest.mark.timeout(240)
def test_the_fixed_policy_holds_the_start_in_every_episode(sessions):
    result, _ = sessions["fixed"]
    goals = {tuple(row["policy_goal"]) for row in result.iterations}
    assert len(goals) == 1


@pytest.mark.timeout(240)
def test_the_fixed_method_keeps_the_policy_it_found_in_the_policies_folder(sessions, start_policy):
    _, folder = sessions["fixed"]
    assert torch.equal(_parameters(start_policy), _parameters(folder / "policy.zip"))
    assert sorted(p.name for p in (folder / "reward_maps").iterdir()) == ["map_0000.npz"]


@pytest.mark.timeout(240)
@pytest.mark.parametrize("method", ["evl", "bayes", "fixed"])
def test_a_session_writes_recordings_metrics_and_a_validation_episode(sessions, method):
    result, folder = sessions[method]
    recordings = episode_paths(folder / "recordings")
    assert len(recordings) == len(result.iterations) <= 2
    episode = read_episode(recordings[0])
    assert episode.meta["method"] == method and episode.meta["board"] == "walled"
    assert len(episode["ball_position"]) == episode.meta["steps_run"] + 1
    saved = json.loads((folder / "session.json").read_text())
    assert saved["iterations"] == result.iterations
    for row in saved["iterations"] + [saved["validation"]]:
        assert {"mu_x", "mu_y", "U", "L", "delta", "sigma", "phi"} <= set(row)
        assert all(np.isfinite(row[k]) for k in ("U", "L", "delta", "sigma", "phi"))
    # The validation episode runs its full length even if the subject would stop.
    validation = read_episode(folder / "validation" / "episode_0000.npz")
    assert validation.meta["steps_run"] == 200


def test_the_reward_of_a_step_is_the_map_at_the_ball_and_a_fall_is_penalised():
    base = BoardEnv("open", human=make_subject(0, "open"), steps=300)
    reward = StartReward((0.0, 0.0), width=0.05)
    env = RewardMapEnv(base, reward, fall_penalty=-1.0)
    env.reset(seed=0)
    rewards, fell = [], False
    for _ in range(300):
        *_, r, terminated, truncated, info = env.step(np.array([-1.0, 1.0], dtype=np.float32))
        p_ball = base.physics.ball_in_board()[0][:2]
        rewards.append(r)
        if info["fell"]:
            fell = True
            break
        assert r == pytest.approx(float(reward(p_ball[None])[0]), abs=1e-5)
    assert fell and rewards[-1] == -1.0 and min(rewards[:-1]) >= 0.0


def test_unknown_methods_and_boards_name_the_valid_ones():
    with pytest.raises(UnknownNameError, match="evl, fixed"):
        SessionConfig("walled", "greedy", 0)
    with pytest.raises(UnknownNameError, match="open, walled"):
        SessionConfig("round", "evl", 0)
    with pytest.raises(LearningError, match="iterations"):
        SessionConfig("walled", "evl", 0, iterations=0)



def test_a_policies_folder_without_the_boards_policy_names_the_file_it_expected(tmp_path):
    (tmp_path / "fixed_open.zip").write_bytes(b"")
    with pytest.raises(LearningError, match=r"expected fixed_walled.zip.*found \['fixed_open.zip'\]"):
        SessionConfig("walled", "evl", 0, policies=str(tmp_path))
    with pytest.raises(LearningError, match="missing' does not exist; give the folder scripts/pretrain_fixed.py"):
        SessionConfig("walled", "evl", 0, policies=str(tmp_path / "missing"))


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_posterior_memory_of_zero_learns_the_posterior_from_the_latest_episode_only(
    start_policy, tmp_path
):
    from learning.evl.model import EvlModel
    from learning.evl.grid import StateGrid
    from learning.evl.smbi import Smbi

    config = SessionConfig(
        "walled", "bayes", subject=1, seed=0, iterations=2, steps=200, validation_steps=50,
        ppo=TINY, posterior_memory=0,
    )
    result = run_session(config, tmp_path, policy_path=start_policy)
    assert len(result.iterations) == 2
    assert json.loads((tmp_path / "session.json").read_text())["config"]["posterior_memory"] == 0
    latest = read_episode(episode_paths(tmp_path / "recordings")[-1])
    with np.load(tmp_path / "reward_maps" / "map_0002.npz") as saved:
        grid = StateGrid.from_extent([saved["x_range"], saved["y_range"]], saved["values"].shape)
        posterior = saved["posterior"]
    start = BoardEnv("walled").task.info.p_board_ball_start[:2]
    alone = EvlModel(grid, "bayes", smbi=Smbi(grid, prior_center=tuple(float(c) for c in start)))
    alone.update(latest["ball_position"], float(latest.meta["control_timestep"]))
    np.testing.assert_allclose(posterior, alone.posterior.distribution, atol=1e-6)
