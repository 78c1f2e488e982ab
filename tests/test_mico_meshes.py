"""Kinova's visual meshes sit on their links, stay small, and change no physics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots.mico import MICO_XML

MESH_DIR = MICO_XML.parent / "meshes"

# Each link's mesh in its link frame [m], as read from Kinova's original STL files
# (shared/assets/kinova-m1n6s200/README.md and the files' bounds): (min, max) per axis.
LINK_FRAME_BOUNDS = {
    "base_visual": ([-0.041, -0.041, 0.0], [0.041, 0.041, 0.157]),
    "link_1_visual": ([-0.041, -0.041, -0.16], [0.041, 0.041, 0.0]),
    "link_2_visual": ([-0.041, -0.331, -0.044], [0.041, 0.041, 0.0]),
    "link_3_visual": ([-0.041, -0.041, -0.043], [0.041, 0.123, 0.023]),
    "link_4_visual": ([-0.032, -0.053, -0.091], [0.032, 0.032, 0.0]),
    "link_5_visual": ([-0.032, -0.053, -0.091], [0.032, 0.032, 0.0]),
    "hand_visual": ([-0.032, -0.054, -0.12], [0.032, 0.054, 0.0]),
}
# Each link's mesh reaches the joint of the next link (the next body's origin).
NEXT_BODY = {
    "base_visual": "link_1",
    "link_1_visual": "link_2",
    "link_2_visual": "link_3",
    "link_3_visual": "link_4",
    "link_4_visual": "link_5",
    "link_5_visual": "link_6",
}


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MICO_XML))


def mesh_vertices_in(frame: str, model, data, geom: int) -> np.ndarray:
    """The vertices of a mesh geom (N, 3) [m] in the world ("world") or its body's frame."""
    mesh = model.geom_dataid[geom]
    v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    p_geom_v = model.mesh_vert[v0 : v0 + nv]
    R, p = data.geom_xmat[geom].reshape(3, 3), data.geom_xpos[geom]
    p_world_v = p_geom_v @ R.T + p
    if frame == "world":
        return p_world_v
    body = model.geom_bodyid[geom]
    R_b, p_b = data.xmat[body].reshape(3, 3), data.xpos[body]
    return (p_world_v - p_b) @ R_b


def home_data(model) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_kinematics(model, data)
    return data


def test_every_link_is_drawn_by_a_kinova_mesh_in_visual_group_2_without_contacts(model):
    for name in LINK_FRAME_BOUNDS:
        geom = model.geom(name)
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_MESH, name
        assert geom.group[0] == 2 and geom.contype[0] == 0 and geom.conaffinity[0] == 0, name
    collision = [model.geom(i) for i in range(model.ngeom) if model.geom_group[i] == 3]
    assert collision and all(g.type[0] != mujoco.mjtGeom.mjGEOM_MESH for g in collision)


def test_each_mesh_keeps_kinovas_bounds_in_its_link_frame_in_the_home_pose(model):
    data = home_data(model)
    for name, (low, high) in LINK_FRAME_BOUNDS.items():
        p_body_v = mesh_vertices_in("body", model, data, model.geom(name).id)
        # Decimation moves the outline by at most a couple of millimetres.
        np.testing.assert_allclose(p_body_v.min(axis=0), low, atol=3e-3, err_msg=name)
        np.testing.assert_allclose(p_body_v.max(axis=0), high, atol=3e-3, err_msg=name)


def test_each_link_mesh_reaches_the_next_joint_and_the_hand_the_tool_in_the_home_pose(model):
    data = home_data(model)
    for name, child in NEXT_BODY.items():
        p_world_v = mesh_vertices_in("world", model, data, model.geom(name).id)
        gap = np.linalg.norm(p_world_v - data.body(child).xpos, axis=1).min()
        # The joint origin is on the mesh's end face, inside a ring 3-4 cm in radius.
        assert gap < 0.045, f"{name} ends {gap * 1000:.0f} mm from {child}'s joint"
        low, high = p_world_v.min(axis=0) - 0.005, p_world_v.max(axis=0) + 0.005
        assert np.all((low <= data.body(child).xpos) & (data.body(child).xpos <= high)), name
    hand = mesh_vertices_in("world", model, data, model.geom("hand_visual").id)
    fingers = np.concatenate([
        mesh_vertices_in("world", model, data, model.geom(f"finger_{k}_tip_visual").id) for k in (1, 2)
    ])
    tool = data.site("attachment_site").xpos
    # The fingertips close around the board's edge at the tool point, 4 cm past the hand's
    # end: plate and wall, whose middle is 2 cm off the tool point (tests/test_grip_visuals.py).
    assert np.linalg.norm(fingers.mean(axis=0) - tool) < 0.03
    assert np.linalg.norm(hand - tool, axis=1).min() > 0.03


def test_the_meshes_are_a_few_thousand_triangles_each_with_kinovas_license_beside_them(model):
    faces = {model.mesh(i).name: int(model.mesh_facenum[i]) for i in range(model.nmesh)}
    assert max(faces.values()) <= 4000 and sum(faces.values()) < 25_000, faces
    total = sum(p.stat().st_size for p in MESH_DIR.glob("*.stl"))
    assert total < 2_000_000, f"{total} bytes of meshes"
    assert "Kinova Robotics" in (MESH_DIR / "LICENSE").read_text()


def test_the_visual_meshes_add_no_mass_the_link_masses_are_the_explicit_inertials(model):
    stripped = mujoco.MjSpec.from_file(str(MICO_XML))
    for geom in list(stripped.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            stripped.delete(geom)
    without = stripped.compile()
    assert without.ngeom < model.ngeom
    np.testing.assert_array_equal(model.body_mass, without.body_mass)
    np.testing.assert_array_equal(model.body_inertia, without.body_inertia)
    np.testing.assert_array_equal(model.body_ipos, without.body_ipos)
