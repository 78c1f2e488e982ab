"""The cached mink parts and GripIK's QP give mink's own numbers, to the bit."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from control import mink_cached
from control.errors import IKError
from control.ik import GripIK
from robots.mico import JOINT_NAMES, MICO_XML, VELOCITY_LIMIT
from twin.scene import Q_GRIP

DT = 0.05


def configurations(model: mujoco.MjModel, n: int = 30):
    """mink configurations at random joint angles around the grip pose [rad]."""
    rng = np.random.default_rng(0)
    for _ in range(n):
        yield mink.Configuration(model, Q_GRIP + rng.uniform(-1.0, 1.0, 6))


def test_the_cached_limits_and_posture_task_return_minks_numbers_exactly():
    model = mujoco.MjModel.from_xml_path(str(MICO_XML))
    velocities = dict(zip(JOINT_NAMES, VELOCITY_LIMIT))
    pairs = [
        (mink.ConfigurationLimit(model), mink_cached.ConfigurationLimit(model)),
        (mink.VelocityLimit(model, velocities), mink_cached.VelocityLimit(model, velocities)),
    ]
    posture, cached_posture = mink.PostureTask(model, cost=1e-3), mink_cached.PostureTask(model, cost=1e-3)
    for task in (posture, cached_posture):
        task.set_target(Q_GRIP)
    for configuration in configurations(model):
        for theirs, ours in pairs:
            a, b = theirs.compute_qp_inequalities(configuration, DT), ours.compute_qp_inequalities(configuration, DT)
            assert np.array_equal(a.G, b.G) and np.array_equal(a.h, b.h)
        for a, b in zip(posture.compute_qp_residual(configuration), cached_posture.compute_qp_residual(configuration)):
            assert np.array_equal(a, b)


def test_grip_iks_qp_is_the_one_mink_build_ik_builds_to_the_bit():
    ik = GripIK(Q_GRIP, dt=DT)
    rng = np.random.default_rng(1)
    p0, R0 = ik.tool_pose()
    for _ in range(30):
        ik.frame_task.set_target(
            mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R0), p0 + rng.uniform(-0.1, 0.1, 3))
        )
        problem = mink.build_ik(ik.configuration, ik.tasks, ik.dt, damping=ik.damping, limits=ik.limits)
        for theirs, ours in zip((problem.P, problem.q, problem.G, problem.h), ik._qp()):
            assert np.array_equal(theirs, ours)
        ik.step(p0 + rng.uniform(-0.1, 0.1, 3), R0)


def test_the_cached_configuration_limit_refuses_a_model_without_limited_hinges():
    free_body = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(IKError, match="mink.ConfigurationLimit"):
        mink_cached.ConfigurationLimit(free_body)
