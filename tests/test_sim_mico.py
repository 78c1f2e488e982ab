"""SimMico: the Arm interface on a MuJoCo physics."""

from __future__ import annotations

import numpy as np
import pytest
from dm_control import mujoco as dm_mujoco

from robots.mico import HOME, JOINT_LOWER, JOINT_UPPER, MICO_XML, VELOCITY_LIMIT
from robots.mico.errors import (
    ArmStopped,
    InvalidTargetError,
    NotConnectedError,
    UnknownNameError,
)
from robots.mico.sim import SimMico

pytestmark = pytest.mark.timeout(20)

DT = 0.01


def _chain_xml(prefix: str) -> str:
    """Six hinges in a chain, named like the MICO's with a prefix, plus an unrelated joint."""
    bodies = ""
    for i in range(6, 0, -1):
        bodies = (
            f'<body name="{prefix}link_{i}" pos="0 0 0.1">'
            f'<joint name="{prefix}joint_{i}" axis="0 1 0" range="-20 20"/>'
            f'<geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.1" mass="0.2"/>'
            f"{bodies}</body>"
        )
    actuators = "".join(
        f'<position name="{prefix}actuator_{i}" joint="{prefix}joint_{i}" kp="50" '
        f'ctrlrange="-20 20"/>'
        for i in range(1, 7)
    )
    return f"""
    <mujoco>
      <option gravity="0 0 0"/>
      <worldbody>
        <body name="other"><joint name="other_joint" type="slide"/><geom size="0.05"/></body>
        {bodies}
      </worldbody>
      <actuator>
        <motor name="other_motor" joint="other_joint"/>
        {actuators}
      </actuator>
    </mujoco>"""


@pytest.fixture
def physics() -> dm_mujoco.Physics:
    physics = dm_mujoco.Physics.from_xml_string(_chain_xml("arm/"))
    physics.named.data.qpos[[f"arm/joint_{i}" for i in range(1, 7)]] = HOME
    physics.forward()
    return physics


@pytest.fixture
def arm(physics: dm_mujoco.Physics) -> SimMico:
    arm = SimMico(physics, prefix="arm/", control_dt=DT)
    arm.connect()
    return arm


def test_read_state_reads_the_prefixed_joints(arm: SimMico, physics: dm_mujoco.Physics) -> None:
    physics.named.data.qvel["arm/joint_3"] = 0.5
    physics.named.data.qpos["other_joint"] = 9.0
    state = arm.read_state()
    np.testing.assert_allclose(state.position, HOME)
    assert state.velocity[2] == 0.5
    assert state.torque.shape == (6,)
    assert state.timestamp == physics.data.time


def test_send_targets_writes_the_prefixed_actuators_and_returns_them(
    arm: SimMico, physics: dm_mujoco.Physics
) -> None:
    q = HOME + 0.001
    sent = arm.send_targets(q)
    np.testing.assert_allclose(sent, q)
    actuators = [f"arm/actuator_{i}" for i in range(1, 7)]
    np.testing.assert_allclose(physics.named.data.ctrl[actuators], q)
    assert physics.named.data.ctrl["other_motor"] == 0.0


def test_targets_are_clipped_to_one_step_of_the_speed_limits(arm: SimMico) -> None:
    sent = arm.send_targets(HOME + 1.0)
    np.testing.assert_allclose(sent, HOME + VELOCITY_LIMIT * DT)


def test_targets_are_clipped_into_the_joint_ranges(
    arm: SimMico, physics: dm_mujoco.Physics
) -> None:
    q_at_limit = HOME.copy()
    q_at_limit[1] = JOINT_UPPER[1] - 0.001
    q_at_limit[2] = JOINT_LOWER[2] + 0.001
    physics.named.data.qpos[[f"arm/joint_{i}" for i in range(1, 7)]] = q_at_limit
    sent = arm.send_targets(q_at_limit + np.array([0, 1, -1, 0, 0, 0]))
    assert sent[1] == JOINT_UPPER[1] and sent[2] == JOINT_LOWER[2]


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.full(6, np.inf), np.zeros(5), "home"])
def test_invalid_targets_raise_and_write_nothing(
    arm: SimMico, physics: dm_mujoco.Physics, bad: object
) -> None:
    ctrl = physics.data.ctrl.copy()
    with pytest.raises(InvalidTargetError):
        arm.send_targets(bad)  # type: ignore[arg-type]
    np.testing.assert_array_equal(physics.data.ctrl, ctrl)


def test_an_unknown_prefix_lists_the_joints_the_model_has(physics: dm_mujoco.Physics) -> None:
    with pytest.raises(UnknownNameError, match=r"'mico/joint_1'.*arm/joint_1"):
        SimMico(physics, prefix="mico/")


def test_stop_holds_the_measured_position_until_connect(
    arm: SimMico, physics: dm_mujoco.Physics
) -> None:
    arm.send_targets(HOME + 0.005)
    arm.stop()
    np.testing.assert_allclose(physics.data.ctrl[1:], HOME)
    with pytest.raises(ArmStopped):
        arm.send_targets(HOME)
    arm.connect()
    arm.send_targets(HOME)


def test_stop_works_before_connect_and_disconnect_is_idempotent(physics: dm_mujoco.Physics) -> None:
    arm = SimMico(physics, prefix="arm/")
    arm.stop()
    arm.disconnect()
    with pytest.raises(NotConnectedError):
        arm.read_state()


def test_the_mico_follows_its_targets_at_the_speed_limit() -> None:
    physics = dm_mujoco.Physics.from_xml_path(str(MICO_XML))
    physics.reset(keyframe_id=0)
    steps = round(DT / physics.timestep())
    goal = HOME + np.array([0.1, -0.1, 0.1, 0.2, -0.2, 0.2])
    with SimMico(physics, control_dt=DT) as arm:
        for _ in range(100):  # 1 s
            arm.send_targets(goal)
            physics.step(steps)
        state = arm.read_state()
    np.testing.assert_allclose(state.position, goal, atol=0.02)
