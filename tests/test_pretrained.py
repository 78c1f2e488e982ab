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
@pytest.mark.slow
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


# A save made before learning/ had rooms pickled the extractor as learning.ppo.BoardState.
_OLD_POLICY_KWARGS = (
    "gAWVaQAAAAAAAAB9lCiMCG5ldF9hcmNolF2UKEtAS0BljAxsb2dfc3RkX2luaXSUR7/5mZmZmZmajBhmZWF0dXJlc19l"
    "eHRyYWN0b3JfY2xhc3OUjAxsZWFybmluZy5wcG+UjApCb2FyZFN0YXRllJOUdS4="
)


def test_a_policy_saved_under_the_old_module_path_still_loads_for_learning(tmp_path):
    import base64
    import zipfile

    from learning.agent.ppo import load_ppo

    assert b"learning.ppo" in base64.b64decode(_OLD_POLICY_KWARGS)
    source = pretrained_policy_path("open")
    old = tmp_path / "old.zip"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(old, "w") as out:
        for info in src.infolist():
            body = src.read(info)
            if info.filename == "data":
                data = json.loads(body)
                data["policy_kwargs"][":serialized:"] = _OLD_POLICY_KWARGS
                data["policy_kwargs"]["features_extractor_class"] = "<class 'learning.ppo.BoardState'>"
                body = json.dumps(data, indent=4).encode()
            out.writestr(info, body)
    model, shipped = load_ppo(old), load_ppo(source)
    assert type(model.policy.features_extractor).__name__ == "BoardState"
    for a, b in zip(model.policy.parameters(), shipped.policy.parameters()):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())
