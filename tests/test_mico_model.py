"""Tests of the MICO arm model (robots/mico/mico.xml) against its facts (robots/mico/FACTS.md)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots.mico import MICO_XML, limits

JOINTS = [f"joint_{i}" for i in range(1, 7)]
ACTUATORS = [f"actuator_{i}" for i in range(1, 7)]
LINKS = ["base"] + [f"link_{i}" for i in range(1, 7)]
CONTINUOUS = [0, 3, 4, 5]  # joints 1, 4, 5, 6 (0-based)
REVOLUTE = [1, 2]  # joints 2, 3

# Masses [kg] from the facts' table (kinova-ros inertial description); link_6 is the hand.
LINK_MASS = {
    "base": 0.46784,
    "link_1": 0.7477,
    "link_2": 0.85968,
    "link_3": 0.606,
    "link_4": 0.426367,
    "link_5": 0.426367,
    "link_6": 0.78,
}

# attachment_site at the `home` keyframe (documented in robots/mico/README.md).
HOME_SITE_POS = np.array([0.21485, -0.20334, 0.41878])
HOME_SITE_MAT = np.array(
    [
        [0.4357, -0.0527, 0.8985],
        [0.8792, -0.1889, -0.4374],
        [0.1928, 0.9806, -0.0360],
    ]
)

# A board-grip configuration found with mink (documented in robots/mico/README.md).
BOARD_GRIP_Q = np.array([1.896194, 3.898334, 0.843329, 2.907369, 1.796793, 0.982293])


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MICO_XML))


def site_pose(model: mujoco.MjModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns attachment_site's world position [m] and rotation matrix at joint angles q."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    site = model.site("attachment_site")
    return data.site_xpos[site.id].copy(), data.site_xmat[site.id].reshape(3, 3).copy()


def dh_forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Kinova's classic DH table ("parameters stored in DSP chip"), as in the facts.

    Returns the 4x4 transform of DH frame 6 in the base frame.
    """
    d1, d2, d3, d4, d5, d6, e2 = 0.2755, 0.2900, 0.1233, 0.0741, 0.0741, 0.1600, 0.0070
    aa = np.pi / 6  # half of the 60 deg wrist angle
    ratio = np.sin(aa) / np.sin(2 * aa)
    d4b = d3 + ratio * d4
    d5b = ratio * d4 + ratio * d5
    d6b = ratio * d5 + d6
    # (a, alpha, d, theta) per row.
    table = [
        (0.0, np.pi / 2, d1, -q[0]),
        (d2, np.pi, 0.0, q[1] - np.pi / 2),
        (0.0, np.pi / 2, -e2, q[2] + np.pi / 2),
        (0.0, np.pi / 3, -d4b, q[3]),
        (0.0, np.pi / 3, -d5b, q[4] - np.pi),
        (0.0, np.pi, -d6b, q[5] + np.pi / 2),
    ]
    transform = np.eye(4)
    for a, alpha, d, theta in table:
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        transform = transform @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return transform


def random_joint_vectors(n: int, seed: int) -> np.ndarray:
    """Joint vectors inside the joint ranges; continuous joints within one turn either way."""
    lower = np.where(np.isfinite(limits.JOINT_LOWER), limits.JOINT_LOWER, -2 * np.pi)
    upper = np.where(np.isfinite(limits.JOINT_UPPER), limits.JOINT_UPPER, 2 * np.pi)
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, 6))


def rotation_angle(rotation: np.ndarray) -> float:
    """Angle [rad] of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0)))


def with_payload(mass: float) -> mujoco.MjModel:
    """The arm with a ball of `mass` [kg] and 3 cm radius centred at attachment_site."""
    spec = mujoco.MjSpec.from_file(str(MICO_XML))
    site = spec.site("attachment_site")
    payload = spec.body("link_6").add_body(name="payload", pos=site.pos, quat=site.quat)
    payload.explicitinertial = True
    payload.mass = mass
    payload.inertia = [0.4 * mass * 0.03**2] * 3
    return spec.compile()


def hold_home(model: mujoco.MjModel, seconds: float) -> tuple[float, np.ndarray]:
    """Holds the home ctrl from the home keyframe.

    Returns the largest joint error [rad] and the largest |actuator force| [Nm] per actuator.
    """
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    home = data.qpos.copy()
    max_error = 0.0
    max_force = np.zeros(model.nu)
    while data.time < seconds:
        mujoco.mj_step(model, data)
        max_error = max(max_error, float(np.abs(data.qpos - home).max()))
        max_force = np.maximum(max_force, np.abs(data.actuator_force))
    return max_error, max_force


def test_model_is_named_mico_and_compiles_to_six_hinges_and_six_actuators(model):
    assert model.names.split(b"\x00")[0] == b"mico"
    assert model.nq == model.nv == model.nu == 6
    assert all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)


def test_bodies_joints_actuators_and_site_are_named_in_kinova_order(model):
    assert [model.body(i).name for i in range(1, model.nbody)] == LINKS
    assert [model.joint(i).name for i in range(model.njnt)] == JOINTS
    assert [model.actuator(i).name for i in range(model.nu)] == ACTUATORS
    assert list(limits.JOINT_NAMES) == JOINTS
    for i in range(model.nu):
        assert model.joint(model.actuator_trnid[i, 0]).name == JOINTS[i]
    assert model.site("attachment_site").bodyid == model.body("link_6").id


def test_base_is_fixed_at_the_origin(model):
    base = model.body("base")
    assert base.parentid == 0 and base.jntnum == 0
    np.testing.assert_array_equal(base.pos, 0.0)
    np.testing.assert_array_equal(base.quat, [1.0, 0.0, 0.0, 0.0])


def test_every_joint_turns_about_its_local_z_axis(model):
    np.testing.assert_array_equal(model.jnt_axis, np.tile([0.0, 0.0, 1.0], (6, 1)))


def test_joints_2_and_3_are_limited_to_the_kinova_ranges(model):
    np.testing.assert_array_equal(model.jnt_limited[REVOLUTE], 1)
    lower, upper = model.jnt_range[REVOLUTE].T
    np.testing.assert_allclose(lower, limits.JOINT_LOWER[REVOLUTE], atol=1e-12)
    np.testing.assert_allclose(upper, limits.JOINT_UPPER[REVOLUTE], atol=1e-12)


def test_continuous_joints_are_unlimited(model):
    np.testing.assert_array_equal(model.jnt_limited[CONTINUOUS], 0)
    assert np.all(np.isinf(limits.JOINT_LOWER[CONTINUOUS]))
    assert np.all(np.isinf(limits.JOINT_UPPER[CONTINUOUS]))


def test_ctrl_ranges_are_the_joint_ranges_or_the_continuous_span(model):
    np.testing.assert_array_equal(model.actuator_ctrllimited, 1)
    np.testing.assert_allclose(model.actuator_ctrlrange[REVOLUTE], model.jnt_range[REVOLUTE])
    span = limits.CONTINUOUS_SPAN
    np.testing.assert_allclose(
        model.actuator_ctrlrange[CONTINUOUS], [[-span, span]] * 4, atol=1e-12
    )


def test_force_ranges_are_the_kinova_effort_limits(model):
    np.testing.assert_array_equal(model.actuator_forcelimited, 1)
    np.testing.assert_array_equal(model.actuator_forcerange[:, 0], -limits.EFFORT_LIMIT)
    np.testing.assert_array_equal(model.actuator_forcerange[:, 1], limits.EFFORT_LIMIT)


def test_link_masses_are_the_kinova_ros_masses(model):
    for name, mass in LINK_MASS.items():
        assert model.body(name).mass[0] == pytest.approx(mass, abs=1e-9), name


def test_total_mass_with_the_fixed_base_is_the_sum_of_the_table_near_4_35_kg(model):
    total = float(model.body_subtreemass[0])
    # 4.313954 kg: the facts' table including the 0.468 kg base. The facts' "about 4.35 kg"
    # is 0.04 kg more: kinova-ros also has four 0.01 kg finger links, not in the table.
    assert total == pytest.approx(sum(LINK_MASS.values()), abs=1e-9)
    assert total == pytest.approx(4.35, abs=0.05)


def test_geoms_are_either_visual_or_collision(model):
    for i in range(model.ngeom):
        geom = model.geom(i)
        if geom.group[0] == 2:
            assert geom.contype[0] == 0 and geom.conaffinity[0] == 0, geom.name
        else:
            assert geom.group[0] == 3, geom.name
            assert geom.contype[0] == 1 and geom.conaffinity[0] == 1, geom.name


def test_home_keyframe_is_the_kinova_home_pose(model):
    home = model.key("home")
    np.testing.assert_allclose(home.qpos, limits.HOME, atol=1e-9)
    np.testing.assert_allclose(home.ctrl, limits.HOME, atol=1e-9)


def test_attachment_site_follows_the_kinova_dh_table(model):
    samples = random_joint_vectors(50, seed=0)
    rotations = []
    for q in samples:
        pos, mat = site_pose(model, q)
        dh = dh_forward_kinematics(q)
        # The URDF's 0.1231 against the DH's 0.1233 (and its rounding) leaves < 0.3 mm.
        assert np.linalg.norm(pos - dh[:3, 3]) < 0.5e-3
        rotations.append(dh[:3, :3].T @ mat)
    constant = rotations[0]
    for rotation in rotations[1:]:
        assert rotation_angle(constant.T @ rotation) < 1e-3
    # The constant rotation is the identity: DH frame 6 is the Kinova end-effector frame.
    assert rotation_angle(constant) < 1e-3


def test_all_joints_at_pi_stands_the_arm_upright_but_bends_the_wrist(model):
    data = mujoco.MjData(model)
    data.qpos[:] = np.pi
    mujoco.mj_kinematics(model, data)
    link_4 = model.body("link_4").id
    # The joint-4 axis is vertical, above the base by the sum of the vertical URDF lengths
    # and off the joint-1 axis only by e2 = 0.0016 - 0.0086 = -0.007 m in link frames.
    height = 0.15675 + 0.11875 + 0.290 + 0.1231
    np.testing.assert_allclose(data.xpos[link_4], [0.0, 0.007, height], atol=1e-9)
    np.testing.assert_allclose(np.abs(data.xmat[link_4].reshape(3, 3)[:, 2]), [0, 0, 1], atol=1e-9)
    # q5 = pi folds the 60 deg wrist: the tool points 120 deg away from straight up.
    pos, mat = site_pose(model, np.full(6, np.pi))
    assert np.degrees(np.arccos(mat[2, 2])) == pytest.approx(120.0, abs=1e-6)
    assert np.linalg.norm(pos[:2]) > 0.2


def test_straight_wrist_needs_q5_at_zero_and_stays_off_the_base_axis(model):
    q = np.array([np.pi, np.pi, np.pi, np.pi, 0.0, np.pi])
    pos, mat = site_pose(model, q)
    np.testing.assert_allclose(mat[:, 2], [0, 0, 1], atol=1e-9)  # approach axis straight up
    height = 0.15675 + 0.11875 + 0.290 + 0.1231 + 2 * 0.06414 + 0.1600
    # 1e-5 m: the URDF's 0.03703 / 0.06414 is 30 deg only to the printed digits.
    assert pos[2] == pytest.approx(height, abs=1e-5)
    # The two 60 deg bends shift the tool axis sideways by 2 * 0.03703 m (plus e2).
    np.testing.assert_allclose(pos[:2], [0.0, 2 * 0.03703 + 0.007], atol=1e-5)


def test_home_attachment_site_pose_is_as_documented(model):
    pos, mat = site_pose(model, limits.HOME)
    print(f"\nhome attachment_site position [m]: {np.array2string(pos, precision=5)}")
    print(f"home attachment_site rotation:\n{np.array2string(mat, precision=4)}")
    np.testing.assert_allclose(pos, HOME_SITE_POS, atol=1e-5)
    np.testing.assert_allclose(mat, HOME_SITE_MAT, atol=1e-4)


def test_board_grip_configuration_holds_a_board_edge_in_front_of_the_base(model):
    assert np.all(BOARD_GRIP_Q[REVOLUTE] > limits.JOINT_LOWER[REVOLUTE])
    assert np.all(BOARD_GRIP_Q[REVOLUTE] < limits.JOINT_UPPER[REVOLUTE])
    pos, mat = site_pose(model, BOARD_GRIP_Q)
    np.testing.assert_allclose(pos, [0.0, 0.45, 0.28], atol=1e-5)
    np.testing.assert_allclose(mat[:, 2], [0, 1, 0], atol=1e-4)  # approach along +y
    np.testing.assert_allclose(mat[:, 0], [0, 0, 1], atol=1e-4)  # fingers open vertically


def test_home_and_random_poses_have_no_contacts_between_nearby_links(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    for q in random_joint_vectors(500, seed=1):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        for contact in data.contact[: data.ncon]:
            # Body ids follow the chain (base = 1 ... link_6 = 7): only links three or more
            # apart (e.g. the hand and the base) can really touch.
            body_1 = model.geom_bodyid[contact.geom1]
            body_2 = model.geom_bodyid[contact.geom2]
            names = (model.body(body_1).name, model.body(body_2).name)
            assert abs(int(body_1) - int(body_2)) >= 3, names


def test_one_second_of_random_ctrl_gives_no_warning_and_a_finite_state(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    lower, upper = model.actuator_ctrlrange.T
    while data.time < 1.0:
        data.ctrl[:] = rng.uniform(lower, upper)
        mujoco.mj_step(model, data)
    warnings = {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning)}
    assert all(count == 0 for count in warnings.values()), warnings
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_position_actuators_hold_home_within_half_a_degree(model):
    max_error, max_force = hold_home(model, seconds=2.0)
    assert np.degrees(max_error) < 0.5
    assert np.all(max_force < model.actuator_forcerange[:, 1])


def test_position_actuators_hold_home_with_1_5_kg_at_the_tool_within_two_degrees():
    loaded = with_payload(1.5)
    max_error, max_force = hold_home(loaded, seconds=2.0)
    assert np.degrees(max_error) < 2.0
    # Strictly inside the force range: the actuators hold without saturating.
    assert np.all(max_force < 0.99 * loaded.actuator_forcerange[:, 1])


def test_the_scene_loads_the_arm_alone_on_a_lit_floor_and_it_holds_home():
    from robots.mico import MICO_SCENE_XML

    scene = mujoco.MjModel.from_xml_path(str(MICO_SCENE_XML))
    arm = mujoco.MjModel.from_xml_path(str(MICO_XML))
    floor = scene.geom("floor")
    assert floor.type == mujoco.mjtGeom.mjGEOM_PLANE and scene.nlight >= 1
    assert (scene.njnt, scene.nu, scene.nbody) == (arm.njnt, arm.nu, arm.nbody)
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key("home").id)
    home = data.qpos.copy()
    mujoco.mj_step(scene, data, nstep=500)  # 1 s
    assert np.abs(data.qpos - home).max() < np.radians(1.0)
    # Nothing of the arm touches the floor at home (the mounting face stands on it).
    assert all(floor.id not in (c.geom1, c.geom2) for c in data.contact[: data.ncon])
