"""A session is an object a driver steps through: play, learn, validate, finish."""

from __future__ import annotations

import json

import numpy as np
import pytest

import twin
from control.human import LevelHuman
from learning.agent.ppo import PPOConfig
from learning.study.session import Session, SessionConfig, pretrained_policy_path, run_session
from twin.gym_env import BoardEnv
from twin.policies import load_sb3_policy
from twin.recording import EpisodeRecording, read_episode
from twin.run import run_episode

TINY = PPOConfig(n_steps=64, batch_size=32)


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_fixed_session_stepped_episode_by_episode_writes_what_run_session_writes(tmp_path):
    config = SessionConfig("open", "fixed", subject=2, seed=3, iterations=2, steps=60, validation_steps=40)
    reference = run_session(config, tmp_path / "whole")
    session = Session(config, tmp_path / "stepped")
    try:
        played = 0
        while not session.over:
            session.play_episode()
            played += 1
            assert len(session.iterations) == played
        session.validate()
    finally:
        session.close()
    result = session.finish()
    assert played == 2
    assert result.iterations == reference.iterations and result.validation == reference.validation
    saved = json.loads((tmp_path / "stepped" / "session.json").read_text())
    assert [row["recording"] for row in saved["iterations"]] == [
        "recordings/episode_0000.npz", "recordings/episode_0001.npz"
    ]


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_session_plays_with_the_partner_and_env_it_is_given(tmp_path):
    partner = LevelHuman()
    rows = []
    config = SessionConfig("walled", "evl", subject=0, iterations=2, steps=80, validation_steps=30, ppo=TINY)
    session = Session(config, tmp_path, env=BoardEnv("walled", human=partner, steps=80), on_episode=rows.append)
    try:
        assert session.human is partner and session.board_env.task.human is partner
        session.train()
        session.validate(BoardEnv("walled", human=partner, steps=30))
    finally:
        session.close()
    assert [row["steps"] for row in rows] == [80, 80, 30]
    maps = sorted(p.name for p in (tmp_path / "reward_maps").iterdir())
    assert maps == ["map_0000.npz", "map_0001.npz", "map_0002.npz"]
    assert read_episode(tmp_path / "validation" / "episode_0000.npz").meta["human"] == "LevelHuman"


@pytest.mark.timeout(240)
def test_a_session_learns_from_an_episode_recorded_elsewhere(tmp_path):
    # What a session over the arm does: the episode comes from another loop, the
    # session learns from its recording.
    config = SessionConfig("open", "evl", subject=0, iterations=3, steps=100, validation_steps=30, ppo=TINY)
    session = Session(config, tmp_path / "session")
    env = twin.load("open", seed=1, human=LevelHuman(), steps=100)
    path = tmp_path / "arm" / "episode_0000.npz"
    path.parent.mkdir()
    run_episode(env, load_sb3_policy(pretrained_policy_path("open")), recording=EpisodeRecording(env, path))
    goal_before = session.frame.goal.copy()
    row = session.learn_from(read_episode(path))
    session.close()
    assert row["iteration"] == 0 and row["steps"] == 100 and session.iterations == [row]
    assert (tmp_path / "session" / "reward_maps" / "map_0001.npz").is_file()
    assert not np.array_equal(session.frame.goal, goal_before)
