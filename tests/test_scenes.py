"""Every board scene compiles, steps cleanly and keeps to dm_env's contract."""

from __future__ import annotations

import unittest

import dm_env
import mujoco
import numpy as np
import pytest
from dm_env import test_utils

import twin
from control.human import ScriptedHuman
from twin.scene import BOARDS, load_model


def sine_human() -> ScriptedHuman:
    return ScriptedHuman(lambda t: np.array([0.8 * np.sin(2.0 * t), 0.8 * np.cos(1.3 * t)]))


@pytest.mark.parametrize("board", BOARDS)
def test_scene_compiles_with_the_arm_the_board_the_ball_and_the_hand(board):
    model, info = load_model(board)
    for name in ("board", "ball", "human_hand", "mico/base", "mico/link_6", "mico/grip"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0, name
    assert model.nmocap == 1
    assert {model.equality(i).name for i in range(model.neq)} == {"robot_grip", "human_grip"}
    assert model.sensor("grip_force").dim[0] == 3
    assert info.ball_extent.shape == (2, 2)


@pytest.mark.parametrize("board", BOARDS)
def test_one_second_of_random_actions_raises_no_mujoco_warning(board):
    env = twin.load(board, seed=1, human=sine_human())
    rng = np.random.default_rng(0)
    env.reset()
    for _ in range(20):
        ts = env.step(rng.uniform(-1, 1, size=2))
        assert not ts.last()
    warnings = env.physics.data.ptr.warning
    assert all(w.number == 0 for w in warnings), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(warnings) if w.number
    ]


@pytest.mark.parametrize("board", BOARDS)
def test_observations_match_their_specs_and_are_finite(board):
    env = twin.load(board, seed=0, steps=40, human=sine_human())
    spec = env.observation_spec()
    ts = env.reset()
    rng = np.random.default_rng(3)
    while True:
        assert set(ts.observation) == set(spec)
        for name, value in ts.observation.items():
            assert value.shape == spec[name].shape, name
            assert value.dtype == spec[name].dtype, name
            assert np.all(np.isfinite(value)), name
        if ts.last():
            break
        ts = env.step(rng.uniform(-1, 1, size=2))
    assert ts.step_type == dm_env.StepType.LAST


class TestOpenBoardKeepsDmEnvsContract(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's own contract checks (reset, step, specs, discount) on the open board."""

    def make_object_under_test(self):
        return twin.load("open", seed=0, steps=30, human=sine_human())


def trajectory(seed: int, steps: int = 30) -> np.ndarray:
    env = twin.load("open", seed=seed, human=sine_human())
    rng = np.random.default_rng(seed)
    ts = env.reset()
    rows = []
    for _ in range(steps):
        ts = env.step(rng.uniform(-1, 1, size=2))
        rows.append(np.concatenate([ts.observation["ball_position"], ts.observation["board_angles"]]))
    return np.array(rows)


def test_the_same_seed_gives_the_same_trajectory():
    np.testing.assert_array_equal(trajectory(7), trajectory(7))


def test_different_seeds_give_different_trajectories():
    assert not np.allclose(trajectory(7), trajectory(8))
