"""The board's tilt, the ball's rolling and the grips come out of real physics."""

from __future__ import annotations

import numpy as np
import pytest

import twin
from control.board_pose import board_angles, board_rotation
from control.human import ScriptedHuman
from twin.physics_checks import G, rolling_acceleration, tilt_after_one_second
from twin.policies import level_command, ramp_to

DT = 0.05


def hold(angle_rad: np.ndarray) -> tuple[ScriptedHuman, callable]:
    """A human and a robot command that both ramp to ``angle_rad`` at full rate, then hold."""
    command = ramp_to(angle_rad)
    return ScriptedHuman(lambda t: command(int(round(t / DT)))), command


# On the open board only tilts that roll the ball toward a wall (-x, -y), so it stays on.
@pytest.mark.parametrize(
    "board, angles_deg",
    [("walled", a) for a in [(10.0, 0.0), (0.0, 10.0), (-7.0, 6.0), (0.0, -10.0), (-10.0, 0.0)]]
    + [("open", a) for a in [(10.0, 0.0), (0.0, -10.0), (7.0, -6.0)]],
)
def test_agreeing_holders_reach_a_commanded_tilt_within_half_a_degree_in_one_second(board, angles_deg):
    measured = tilt_after_one_second(board, angles_deg)
    assert np.all(np.abs(measured - angles_deg) < 0.5), measured


@pytest.mark.parametrize("tilt_deg", [3.0, 6.0, 10.0])
def test_a_ball_released_on_a_fixed_tilt_accelerates_at_five_sevenths_g_sin_theta(tilt_deg):
    accel, expected = rolling_acceleration(tilt_deg)
    assert accel == pytest.approx(expected, rel=0.10), (accel, expected)


def test_disagreeing_holders_leave_the_board_between_their_commands_and_load_the_grip():
    human_target = np.deg2rad([-5.0, 0.0])
    human, _ = hold(human_target)
    _, robot_command = hold(np.deg2rad([5.0, 0.0]))
    env = twin.load("open", seed=0, human=human)
    level = twin.load("open", seed=0)
    ts, ts_level = env.reset(), level.reset()
    for step in range(40):
        ts = env.step(robot_command(step))
        ts_level = level.step(np.zeros(2))
    roll = np.rad2deg(ts.observation["board_angles"][0])
    assert abs(roll) < 4.0  # clearly between the commands +-5 deg, at neither
    # The grips carry the disagreement, mostly as torque about the board's x axis.
    assert np.linalg.norm(env.physics.grip_torque()) > np.linalg.norm(level.physics.grip_torque()) + 10.0
    assert np.linalg.norm(ts.observation["grip_force"]) > np.linalg.norm(ts_level.observation["grip_force"])


def test_the_robot_grip_carries_part_of_the_board_weight_when_both_hold_it_level():
    env = twin.load("open", seed=0)
    env.reset()
    for _ in range(20):
        ts = env.step(np.zeros(2))
    fz = ts.observation["grip_force"][2]
    board_weight = env.physics.model.ptr.body_subtreemass[env.physics.model.ptr.body("board").id] * G
    assert 0.1 * board_weight < fz < 0.9 * board_weight


@pytest.mark.slow
def test_ten_simulated_minutes_of_level_holding_neither_drift_nor_explode():
    env = twin.load("walled", seed=0, steps=12000)
    ts = env.reset()
    p0, _ = env.physics.board_pose()
    max_speed = 0.0
    while not ts.last():
        ts = env.step(level_command(ts.observation))
        max_speed = max(max_speed, float(np.abs(env.physics.data.ptr.qvel).max()))
    p1, R1 = env.physics.board_pose()
    assert env.physics.data.ptr.time == pytest.approx(600.0, abs=0.1)
    assert np.linalg.norm(p1 - p0) < 0.005
    assert np.all(np.abs(np.rad2deg(env.physics.board_angles())) < 0.5)
    assert max_speed < 1.0
    assert np.all(np.isfinite(env.physics.data.ptr.qpos))


@pytest.mark.slow
def test_a_rocking_human_and_a_random_robot_keep_the_state_bounded_for_two_minutes():
    human = ScriptedHuman(lambda t: np.array([np.sin(1.5 * t), np.cos(0.7 * t)]))
    env = twin.load("walled", seed=0, human=human, steps=2400)
    rng = np.random.default_rng(0)
    ts = env.reset()
    while not ts.last():
        ts = env.step(rng.uniform(-1, 1, size=2))
    d = env.physics.data.ptr
    assert np.all(np.isfinite(d.qpos)) and np.all(np.abs(d.qvel) < 50.0)
    assert np.all(np.abs(env.physics.board_angles()) < np.deg2rad(25.0))


def test_board_rotation_is_roll_about_x_then_pitch_about_y():
    R = board_rotation(0.3, -0.2)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(board_angles(R), [0.3, -0.2], atol=1e-12)
