"""The committed ``fixed`` policies keep the ball at its start with a level-holding human."""

from __future__ import annotations

import json

import numpy as np
import pytest

import twin
from control.human import LevelHuman
from learning.study.session import pretrained_policy_path
from twin.policies import make_policy
from twin.recording import EpisodeRecording
from twin.run import run_episode


@pytest.mark.timeout(120)
@pytest.mark.parametrize("board", twin.BOARDS)
def test_the_fixed_policy_keeps_the_ball_within_a_few_cm_of_its_start(board):
    path = pretrained_policy_path(board)
    env = twin.load(board, seed=7, human=LevelHuman(), steps=800)
    recording = EpisodeRecording(env)
    summary = run_episode(env, make_policy(str(path)), recording=recording)
    assert summary.steps == 800 and not summary.fell
    start = env.task.info.p_board_ball_start[:2]
    distance = np.linalg.norm(recording.recorder.arrays()["ball_position"] - start, axis=1)
    assert distance.max() < 0.03


@pytest.mark.parametrize("board", twin.BOARDS)
def test_each_fixed_policy_ships_with_the_command_and_seed_that_made_it(board):
    report = json.loads(pretrained_policy_path(board).with_suffix(".json").read_text())
    assert report["command"].startswith("python scripts/pretrain_fixed.py")
    assert f"--board {board}" in report["command"] and report["board"] == board
    assert isinstance(report["seed"], int) and report["timesteps"] > 0
    assert report["max_distance_m"] < 0.03
