"""In the grip pose the drawn hand agrees with the physics: its meshes hold the board's
edge without entering the board, on both boards."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.scene import BOARDS, load_model

MAX_PENETRATION = 0.002  # [m]
HAND_BODIES = ("mico/link_6",)  # the hand: palm, ring and both fingers
FINGERS = ("mico/finger_1", "mico/finger_2")


def grip_pose(board: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The board's scene in its ``home`` keyframe: the arm in the grip pose, the board level."""
    model, _ = load_model(board)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return model, data


def surface_points(model: mujoco.MjModel, data: mujoco.MjData, geom: int, per_edge: int = 3) -> np.ndarray:
    """A mesh geom's vertices and points spread over each of its triangles, world frame (N, 3) [m].

    The board's walls are 10 mm thick; a decimated mesh's triangles are larger than that,
    so points inside the triangles catch an edge that crosses a wall between two vertices.
    """
    mesh = model.geom_dataid[geom]
    v = model.mesh_vert[model.mesh_vertadr[mesh] : model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    f = model.mesh_face[model.mesh_faceadr[mesh] : model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
    n = per_edge
    weights = np.array([(a, b, n - a - b) for a in range(n + 1) for b in range(n + 1 - a)], dtype=float) / n
    points = np.einsum("wk,fkd->fwd", weights, v[f].astype(float)).reshape(-1, 3)
    points = np.concatenate([v, points])
    return data.geom_xpos[geom] + points @ data.geom_xmat[geom].reshape(3, 3).T


def board_boxes(model: mujoco.MjModel) -> list[int]:
    """The board's geoms that take part in contacts (the plate and its walls)."""
    board = model.body("board").id
    geoms = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] == board and (model.geom_contype[g] or model.geom_conaffinity[g])]
    assert geoms and all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX for g in geoms), "the board is boxes"
    return geoms


def signed_distance(model: mujoco.MjModel, data: mujoco.MjData, boxes: list[int], p_world: np.ndarray) -> np.ndarray:
    """Each point's signed distance to the nearest of ``boxes`` [m]: negative inside one."""
    best = np.full(len(p_world), np.inf)
    for box in boxes:
        local = (p_world - data.geom_xpos[box]) @ data.geom_xmat[box].reshape(3, 3)
        q = np.abs(local) - model.geom_size[box]
        distance = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        best = np.minimum(best, distance)
    return best


def hand_meshes(model: mujoco.MjModel) -> dict[str, int]:
    bodies = {model.body(name).id for name in HAND_BODIES}
    return {model.geom(g).name: g for g in range(model.ngeom)
            if model.geom_bodyid[g] in bodies and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH}


@pytest.mark.parametrize("board", BOARDS)
def test_no_mesh_of_the_hand_enters_the_board_by_more_than_2_mm_in_the_grip_pose(board):
    model, data = grip_pose(board)
    boxes = board_boxes(model)
    meshes = hand_meshes(model)
    assert {"mico/hand_visual", "mico/finger_1_visual", "mico/finger_2_tip_visual"} <= set(meshes)
    depth = {name: -signed_distance(model, data, boxes, surface_points(model, data, g)).min()
             for name, g in meshes.items()}
    inside = {name: f"{1000 * d:.1f} mm" for name, d in depth.items() if d > MAX_PENETRATION}
    assert not inside, f"the hand's meshes enter the {board} board: {inside}"


@pytest.mark.parametrize("board", BOARDS)
def test_both_fingers_close_on_the_board_s_edge_within_2_mm(board):
    model, data = grip_pose(board)
    boxes = board_boxes(model)
    meshes = hand_meshes(model)
    for finger in FINGERS:
        points = np.concatenate([surface_points(model, data, meshes[f"{finger}{part}_visual"]) for part in ("", "_tip")])
        gap = signed_distance(model, data, boxes, points).min()
        assert gap <= MAX_PENETRATION, f"{finger} stands {1000 * gap:.1f} mm off the {board} board"


def test_the_fingers_are_drawn_only_so_moving_them_changes_no_physics():
    model, _ = grip_pose("walled")
    for name, g in hand_meshes(model).items():
        assert model.geom_contype[g] == model.geom_conaffinity[g] == 0, f"{name} takes part in contacts"
        assert model.geom_group[g] == 2, f"{name} is not in the visual group"
    # The hand's mass and inertia are its body's explicit inertial, not the meshes'.
    hand = model.body("mico/link_6").id
    assert model.body_mass[hand] == pytest.approx(0.78)
