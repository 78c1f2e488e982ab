"""mink IK turns board angles into joint targets and never leaves the MICO's limits."""

from __future__ import annotations

import numpy as np
import pytest

import twin
from control.errors import IKError
from control.ik import GripIK
from robots.mico import JOINT_LOWER, JOINT_UPPER, VELOCITY_LIMIT
from twin.scene import Q_GRIP

DT = 0.05


def within_limits(q_prev: np.ndarray, q: np.ndarray) -> bool:
    step_ok = np.all(np.abs(q - q_prev) <= VELOCITY_LIMIT * DT * (1 + 1e-6) + 1e-9)
    range_ok = np.all(q >= JOINT_LOWER - 1e-9) and np.all(q <= JOINT_UPPER + 1e-9)
    return bool(step_ok and range_ok)


def test_ik_error_shrinks_every_step_toward_a_reachable_target():
    ik = GripIK(Q_GRIP, dt=DT)
    p0, R0 = ik.tool_pose()
    target = p0 + np.array([0.03, -0.02, 0.04])
    errors = []
    for _ in range(15):
        ik.step(target, R0)
        errors.append(np.linalg.norm(ik.tool_pose()[0] - target))
    # Strictly decreasing until the posture task's few-micrometre bias is reached.
    assert all(b < a for a, b in zip(errors, errors[1:]) if a > 1e-5)
    assert errors[-1] < 1e-4


def test_ik_never_leaves_the_joint_ranges_or_speed_limits_even_for_unreachable_targets():
    ik = GripIK(Q_GRIP, dt=DT)
    rng = np.random.default_rng(0)
    q_prev = ik.q
    for _ in range(200):
        target = rng.uniform([-1.5, -1.5, -1.0], [1.5, 1.5, 1.5])
        angles = rng.uniform(-np.pi, np.pi, size=3)
        R = np.array(
            [[np.cos(angles[0]), -np.sin(angles[0]), 0], [np.sin(angles[0]), np.cos(angles[0]), 0], [0, 0, 1]]
        )
        q = ik.step(target, R)
        assert within_limits(q_prev, q)
        q_prev = q


def test_the_task_sends_joint_targets_within_limits_under_random_board_commands():
    env = twin.load("walled", seed=0)
    rng = np.random.default_rng(1)
    env.reset()
    q_prev = env.task.joint_targets.copy()
    for _ in range(200):
        env.step(rng.choice([-1.0, 1.0], size=2))
        q = env.task.joint_targets.copy()
        assert within_limits(q_prev, q)
        q_prev = q


def test_ik_rejects_a_non_finite_target():
    ik = GripIK(Q_GRIP, dt=DT)
    with pytest.raises(IKError, match="finite"):
        ik.step(np.array([np.nan, 0.0, 0.3]), np.eye(3))


def test_ik_rejects_a_posture_of_the_wrong_size():
    with pytest.raises(IKError, match="6 finite angles"):
        GripIK(np.zeros(5))


def test_an_ik_step_that_no_joint_speed_can_bring_inside_the_ranges_raises_ik_error():
    ik = GripIK(Q_GRIP, dt=DT)
    q = Q_GRIP.copy()
    q[1] = np.deg2rad(20.0)  # joint 2 is valid in 50-310 deg: 30 deg out, 1.8 deg per step
    ik.reset(q)
    p, R = ik.tool_pose()
    with pytest.raises(IKError, match="no solution"):
        ik.step(p, R)
