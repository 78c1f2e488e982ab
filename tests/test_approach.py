"""The safe start: a move to the grip pose that is announced, confirmed, slow and in range."""

from __future__ import annotations

import io
import uuid

import numpy as np
import pytest

import twin
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig, EmulatorConfig
from robots.mico.emulator import ArmEmulator
from robots.mico.limits import ACCELERATION_LIMIT, HOME, VELOCITY_LIMIT
from twin.hardware.approach import (
    ApproachRefused,
    StartConfig,
    approach_grip_pose,
    confirm_approach,
    plan_approach,
)

DT = 0.01


@pytest.fixture(scope="module")
def grip_pose() -> np.ndarray:
    env = twin.load("walled", seed=0)
    env.reset()
    return env.physics.joint_positions()


def _sampled(plan, dt: float = 0.001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(0.0, plan.duration + dt, dt)
    q = np.array([plan.position(x) for x in t])
    v = np.diff(q, axis=0) / dt
    return q, v, np.diff(v, axis=0) / dt


def test_the_plan_moves_every_joint_together_within_a_fifth_of_its_limits(grip_pose) -> None:
    plan = plan_approach(HOME, grip_pose)
    q, v, a = _sampled(plan)
    np.testing.assert_allclose(q[0], plan.q_start, atol=1e-12)
    np.testing.assert_allclose(q[-1], grip_pose, atol=1e-9)
    assert np.all(np.abs(v) <= 0.2 * VELOCITY_LIMIT + 1e-6)
    assert np.all(np.abs(a) <= 0.2 * ACCELERATION_LIMIT * 1.01 + 1e-3)
    # the slowest joint uses its whole speed share: the move is no longer than it must be
    assert np.max(np.abs(v) / (0.2 * VELOCITY_LIMIT)) > 0.99


def test_a_larger_share_is_a_quicker_move_and_a_short_one_still_ramps() -> None:
    goal = HOME + np.deg2rad([30.0, 0, 0, 0, 0, 0])
    assert plan_approach(HOME, goal, 1.0).duration < plan_approach(HOME, goal, 0.2).duration
    tiny = plan_approach(HOME, HOME + np.deg2rad([0.5, 0, 0, 0, 0, 0]))
    _, _, a = _sampled(tiny)
    assert not tiny.is_needed and np.all(np.abs(a) <= 0.2 * ACCELERATION_LIMIT * 1.01 + 1e-3)


def test_a_travel_across_a_range_limit_is_refused_in_one_line(grip_pose) -> None:
    start = HOME.copy()
    start[2] = np.deg2rad(20.0)  # joint 3 below its 35 deg limit
    with pytest.raises(ApproachRefused, match=r"^joint_3 is at 20.0 deg, outside its range 35 to 325 deg: .*cross the limit") as info:
        plan_approach(start, grip_pose)
    assert len(str(info.value).splitlines()) == 1
    goal = grip_pose.copy()
    goal[1] = np.deg2rad(320.0)
    with pytest.raises(ApproachRefused, match="joint_2 would go to 320.0 deg"):
        plan_approach(HOME, goal)


def test_a_reading_a_whole_turn_off_is_the_same_start(grip_pose) -> None:
    turned = HOME.copy()
    turned[1] += 2 * np.pi  # a range-limited joint read 360 deg off
    np.testing.assert_allclose(plan_approach(turned, grip_pose).q_start, HOME, atol=1e-12)


def test_enter_confirms_and_the_end_of_input_refuses(grip_pose) -> None:
    plan, err = plan_approach(HOME, grip_pose), io.StringIO()
    confirm_approach(plan, StartConfig(), io.StringIO("\n"), err)
    lines = err.getvalue().splitlines()
    assert lines[0] == "the arm moves to the twin's grip pose:" and len(lines) == 9
    assert lines[1].startswith("  joint_1:") and "travel" in lines[1] and "at most 20 %" in lines[7]
    with pytest.raises(ApproachRefused, match="input ended before anyone pressed Enter.*--approach"):
        confirm_approach(plan, StartConfig(), io.StringIO(""), io.StringIO())
    with pytest.raises(ApproachRefused, match="'no' is not Enter"):
        confirm_approach(plan, StartConfig(), io.StringIO("no\n"), io.StringIO())
    unread = io.StringIO("")
    confirm_approach(plan, StartConfig(ask=False), unread, err)  # --approach: nothing read
    assert "moving without asking" in err.getvalue()


@pytest.mark.timeout(60)
@pytest.mark.slow
@pytest.mark.realtime  # the CAN link's 50 ms reply deadline: beside other tests it stops with LinkTooSlow
def test_the_emulated_can_arm_goes_to_its_goal_only_once_confirmed_and_slowly() -> None:
    channel = f"test-{uuid.uuid4()}"
    # A goal 40 deg from home at the default fifth of the limits: 5.8 s of real time, where
    # the twin's grip pose (169 deg away) takes 24 s (its plan is checked above, without the
    # arm). Not a faster fraction: the link holds each target within one speed step of a
    # reading a frame old, so the emulated arm moves at about a third of its limits, and a
    # plan at half of them ended 39 deg behind and ran out of settle time on a busy machine.
    grip_pose = HOME + np.deg2rad([40.0, 10.0, -10.0, 20.0, 10.0, 10.0])
    start = StartConfig()
    with ArmEmulator({"interface": "virtual", "channel": channel}, EmulatorConfig(seed=0)) as emulator:
        with CanMico(CanArmConfig("virtual", channel, control_dt=DT)) as arm:
            refuse = lambda plan, config: confirm_approach(plan, config, io.StringIO(""), io.StringIO())  # noqa: E731
            with pytest.raises(ApproachRefused, match="not a confirmation"):
                approach_grip_pose(arm, grip_pose, start, DT, refuse)
            assert emulator.commands == 0, "nothing moved before the confirmation"
            enter = lambda plan, config: confirm_approach(plan, config, io.StringIO("\n"), io.StringIO())  # noqa: E731
            plan = approach_grip_pose(arm, grip_pose, start, DT, enter)
            assert plan.is_needed and plan.duration > 5.0
            np.testing.assert_allclose(arm.read_state().position, grip_pose, atol=np.deg2rad(1.0))
    targets = np.deg2rad([t for _, _, t in emulator.received]).reshape(-1, 6)
    # Over every 20 commands the targets went no farther than the start's share of the speed
    # limit allows, plus one full step: the link holds a target one speed step from the reading
    # when the emulator falls behind on a busy machine, and lets it catch up after.
    window = 20
    travel = np.abs(targets[window:] - targets[:-window])
    assert np.all(travel <= start.speed_fraction * VELOCITY_LIMIT * window * DT + VELOCITY_LIMIT * DT + 2e-5)
