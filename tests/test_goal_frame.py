"""In a goal frame the pretrained policy holds the ball at the reward map's peak."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO

import twin
from control.human import LevelHuman
from learning.errors import InvalidParameterError
from learning.agent.goal_frame import GoalFrame, climbed_peak, grid_peak, map_peak
from learning.evl.grid import StateGrid
from learning.evl.reward import RewardMap
from learning.study.session import pretrained_policy_path
from twin.gym_env import flatten


def a_map_peaked_at(grid: StateGrid, i: int, j: int) -> RewardMap:
    values = np.zeros(grid.shape)
    values[i, j] = 5.0
    values[i - 1, j] = 4.0
    n = grid.shape[0] * grid.shape[1]
    uniform = np.full(grid.shape, 1.0 / n)
    return RewardMap(grid, values, "evl", uniform, uniform, {}, 1)


def test_the_map_peak_is_the_centre_of_the_highest_cell():
    grid = StateGrid.from_extent([[-0.2, 0.2], [-0.1, 0.1]], (16, 8))
    peak = map_peak(a_map_peaked_at(grid, 3, 6))
    np.testing.assert_allclose(peak, [grid.x_centers[3], grid.y_centers[6]])


def two_hills(grid: StateGrid) -> np.ndarray:
    """A low hill at x = -0.1 m and the map's peak at x = +0.1 m, both at y = 0 [m]."""
    xx, yy = np.meshgrid(grid.x_centers, grid.y_centers, indexing="ij")
    return np.exp(-((xx + 0.1) ** 2 + yy**2) / 0.03**2) + 2 * np.exp(-((xx - 0.1) ** 2 + yy**2) / 0.03**2)


def test_a_climbing_goal_moves_at_most_its_step_and_reaches_the_peak_uphill():
    grid = StateGrid.from_extent([[-0.2, 0.2], [-0.2, 0.2]], (64, 64))
    values, goal, path = two_hills(grid), np.array([0.0, 0.0]), []
    for _ in range(6):
        after = climbed_peak(grid, values, goal, 0.03)
        path.append(float(np.hypot(*(after - goal))))
        goal = after
    assert max(path) <= 0.03
    np.testing.assert_allclose(goal, grid_peak(grid, values))


def test_a_climbing_goal_stays_on_the_hill_it_stands_on_where_the_argmax_would_jump():
    grid = StateGrid.from_extent([[-0.2, 0.2], [-0.2, 0.2]], (64, 64))
    goal = np.array([-0.1, 0.0])
    for _ in range(10):
        goal = climbed_peak(grid, two_hills(grid), goal, 0.03)
    assert abs(goal[0] + 0.1) < 0.01 and abs(grid_peak(grid, two_hills(grid))[0] - 0.1) < 0.01


def test_a_goal_with_no_cell_within_its_step_stays_and_a_nan_goal_is_refused():
    grid = StateGrid.from_extent([[-0.2, 0.2], [-0.2, 0.2]], (4, 4))
    np.testing.assert_array_equal(climbed_peak(grid, two_hills(grid), [0.0, 0.0], 0.01), [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="finite ball position"):
        climbed_peak(grid, two_hills(grid), [np.nan, 0.0], 0.05)


def test_with_the_goal_at_the_start_the_policy_sees_the_twins_own_observation():
    env = twin.BoardEnv("walled")
    start = env.task.info.p_board_ball_start[:2]
    framed = GoalFrame(twin.BoardEnv("walled"), start)
    plain, _ = env.reset(seed=3)
    seen, _ = framed.reset(seed=3)
    np.testing.assert_array_equal(seen, plain)


def test_a_goal_shifts_the_ball_position_and_nothing_else():
    env = GoalFrame(twin.BoardEnv("walled"), [0.0, 0.0], goal=[-0.1, 0.05])
    seen, _ = env.reset(seed=3)
    base = env.unwrapped
    plain = flatten(base.task.get_observation(base.physics))
    np.testing.assert_allclose(seen[:2], plain[:2] - [-0.1, 0.05], atol=1e-6)
    np.testing.assert_array_equal(seen[2:], plain[2:])


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_pretrained_policy_in_a_goal_frame_brings_the_ball_to_the_goal():
    board = "walled"
    base = twin.BoardEnv(board, human=LevelHuman(), steps=600)
    start = base.task.info.p_board_ball_start[:2]
    goal = start + np.array([-0.10, 0.0])
    env = GoalFrame(base, start, goal=goal)
    model = PPO.load(pretrained_policy_path(board), device="cpu")
    obs, _ = env.reset(seed=0)
    positions = []
    for _ in range(600):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        positions.append(base.task.get_observation(base.physics)["ball_position"].copy())
        if terminated or truncated:
            break
    final = np.mean(positions[-100:], axis=0)  # the last 5 s
    assert np.linalg.norm(final - goal) < 0.03
    assert np.linalg.norm(final - start) > 0.07


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.1], "here"])
def test_a_goal_that_is_not_a_finite_position_is_refused_with_what_is_valid(bad):
    env = GoalFrame(twin.BoardEnv("walled"), [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match=r"finite ball position \(x, y\)"):
        env.set_goal(bad)
