"""What the physics touches: the collision geometry and the contacts, as MuJoCo's viewer shows them.

* ``--show-collision``: every geom that takes part in contacts (``contype`` or
  ``conaffinity`` set, whatever its group) is drawn again as an orange wireframe at its
  body-local pose, ``twin/<body>/collision:<geom>``, over the visual meshes: where a visual
  mesh and its wireframe differ, the physics is the wireframe. Planes (the floor) are left
  out: a wireframe of an infinite plane hides the room.
* ``--contacts``: the active contacts' points (red dots) and the contact force on each
  (a red bar from the point, the force on the contact's first geom), in the world frame
  under ``twin/contacts``. Both are sized to the board (:class:`ContactSizes`), so they
  read at the zoom that shows the board: a dot a twelfth of the board's half-width across,
  a bar a fiftieth wide and long :data:`CONTACT_WEIGHT_SHARE` of the half-width per ball's
  weight, at most the half-width (a WebGL line is one pixel wide whatever it is asked, so
  the bars are triangles). They are read on the control loop's thread when the streaming
  thread asks (at most ``overlay_hz``), so with contacts off nothing is read at all.
"""

from __future__ import annotations

import dataclasses

import meshcat
import meshcat.geometry as g
import mujoco
import numpy as np

COLLISION_COLOR = 0xFF8C1A
CONTACT_COLOR = 0xE0202A
CONTACT_RGB = (0xE0 / 255, 0x20 / 255, 0x2A / 255)
CONTACT_POINT_SHARE = 1 / 12  # dot size per board half-width (0.25 m: 21 mm)
CONTACT_WIDTH_SHARE = 1 / 50  # force bar width per board half-width (0.25 m: 5 mm)
CONTACT_WEIGHT_SHARE = 0.4  # force bar length per board half-width for the ball's weight (0.25 m: 10 cm)
DEFAULT_HALF_WIDTH = 0.25  # [m] a board body the model lacks is taken as the twin's board
CONTACTS_PATH = "contacts"  # under the scene's root


def is_collision_geom(model: mujoco.MjModel, geom: int) -> bool:
    """Whether ``geom`` takes part in contacts."""
    return bool(model.geom_contype[geom] or model.geom_conaffinity[geom])


def collision_material() -> g.Material:
    """The wireframe every collision geom is drawn in."""
    return g.MeshBasicMaterial(color=COLLISION_COLOR, wireframe=True)


def read_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(points (n, 3) [m], forces (n, 3) [N]) of the active contacts, world frame.

    The force is the one MuJoCo's constraint solver found (``mj_contactForce``: normal and
    friction), turned from the contact frame into the world, as the contact's second geom
    pushes the first (the plate pushes the ball up; MuJoCo's frame normal points from the
    first geom to the second and its force is the first's push on the second).
    """
    n = int(data.ncon)
    points = np.array(data.contact.pos[:n], dtype=float).reshape(n, 3)
    forces = np.zeros((n, 3))
    wrench = np.zeros(6)
    for i in range(n):
        mujoco.mj_contactForce(model, data, i, wrench)
        # The contact frame's rows are its normal and two tangents, in the world.
        forces[i] = -(wrench[:3] @ data.contact.frame[i].reshape(3, 3))
    return points, forces


@dataclasses.dataclass(frozen=True)
class ContactSizes:
    """How large the contacts are drawn.

    Attributes:
        point_size: A contact dot's size [m].
        bar_width: A force bar's width [m].
        force_scale: A force bar's length per newton [m/N].
        max_length: The longest force bar [m].
    """

    point_size: float
    bar_width: float
    force_scale: float
    max_length: float

    @classmethod
    def of_board(cls, model: mujoco.MjModel, board_body: str = "board", ball_body: str = "ball") -> ContactSizes:
        """Sizes that scale with ``board_body``'s half-width (its geoms' reach in x and y),
        the ball's weight a bar :data:`CONTACT_WEIGHT_SHARE` of it long."""
        half = DEFAULT_HALF_WIDTH
        board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, board_body)
        geoms = np.flatnonzero(model.geom_bodyid == board) if board >= 0 else []
        if len(geoms):
            half = float(np.max(np.abs(model.geom_pos[geoms, :2]) + model.geom_aabb[geoms, 3:5]))
        ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ball_body)
        mass = float(model.body_subtreemass[ball]) if ball >= 0 else 0.0
        weight = mass * float(np.linalg.norm(model.opt.gravity)) or 1.0  # [N]; 1 N without a ball
        return cls(
            point_size=CONTACT_POINT_SHARE * half,
            bar_width=CONTACT_WIDTH_SHARE * half,
            force_scale=CONTACT_WEIGHT_SHARE * half / weight,
            max_length=half,
        )


def contact_segments(points: np.ndarray, forces: np.ndarray, sizes: ContactSizes) -> np.ndarray:
    """Segments (n, 2, 3) [m] from each point along its force, scaled and capped."""
    f = np.asarray(forces, dtype=float).reshape(-1, 3)
    magnitude = np.linalg.norm(f, axis=1, keepdims=True)
    length = np.minimum(sizes.force_scale * magnitude, sizes.max_length)
    direction = np.divide(f, magnitude, out=np.zeros_like(f), where=magnitude > 1e-12)
    start = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.stack([start, start + length * direction], axis=1)


def bar_mesh(segments: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Square bars ``width`` [m] thick along ``segments`` (n, 2, 3), as (vertices (8n, 3),
    faces (12n, 3)); a segment of no length gives a bar of no length."""
    start, end = segments[:, 0], segments[:, 1]
    axis = end - start
    along = np.divide(axis, np.linalg.norm(axis, axis=1, keepdims=True), out=np.zeros_like(axis),
                      where=np.linalg.norm(axis, axis=1, keepdims=True) > 1e-12)
    # Any direction not along the bar gives its first side; x unless the bar runs along x.
    helper = np.where(np.abs(along[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(along, helper)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    v = np.cross(along, u)
    corners = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], dtype=float) * width / 2
    ring = corners[None, :, :1] * u[:, None] + corners[None, :, 1:] * v[:, None]  # (n, 4, 3)
    vertices = np.concatenate([start[:, None] + ring, end[:, None] + ring], axis=1)  # (n, 8, 3)
    box = np.array([
        (0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7),  # the two ends
        (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7),
    ])
    faces = box[None] + 8 * np.arange(len(segments))[:, None, None]
    return vertices.reshape(-1, 3), faces.reshape(-1, 3)


def draw_contacts(vis: meshcat.Visualizer, points: np.ndarray, forces: np.ndarray, sizes: ContactSizes) -> None:
    """Draws the contacts under ``vis`` (``points`` and ``forces``, sized by ``sizes``);
    hides it when none."""
    if len(points) == 0:
        vis.set_property("visible", False)
        return
    position = np.asarray(points, dtype=np.float32).T
    # meshcat's points always take their colours from the vertices.
    color = np.tile(np.array(CONTACT_RGB, dtype=np.float32)[:, None], (1, position.shape[1]))
    vis["points"].set_object(g.Points(g.PointsGeometry(position, color), g.PointsMaterial(size=sizes.point_size)))
    vertices, faces = bar_mesh(contact_segments(points, forces, sizes), sizes.bar_width)
    # Both faces: a bar seen end on from inside its cap still shows.
    vis["forces"].set_object(g.TriangularMeshGeometry(vertices, faces), g.MeshBasicMaterial(color=CONTACT_COLOR, side=2))
    vis.set_property("visible", True)
