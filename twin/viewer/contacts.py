"""What the physics touches: the collision geometry and the contacts, as MuJoCo's viewer shows them.

* ``--show-collision``: every geom that takes part in contacts (``contype`` or
  ``conaffinity`` set, whatever its group) is drawn again as an orange wireframe at its
  body-local pose, ``twin/<body>/collision:<geom>``, over the visual meshes: where a visual
  mesh and its wireframe differ, the physics is the wireframe. Planes (the floor) are left
  out: a wireframe of an infinite plane hides the room.
* ``--contacts``: the active contacts' points (red dots) and the contact force on each
  (a red line from the point, the force on the contact's first geom, :data:`CONTACT_FORCE_SCALE` per newton, at most
  :data:`CONTACT_FORCE_MAX_LENGTH` long), in the world frame under ``twin/contacts``. They
  are read on the control loop's thread when the streaming thread asks (at most
  ``overlay_hz``), so with contacts off nothing is read at all.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as g
import mujoco
import numpy as np

COLLISION_COLOR = 0xFF8C1A
CONTACT_COLOR = 0xE0202A
CONTACT_RGB = (0xE0 / 255, 0x20 / 255, 0x2A / 255)
CONTACT_POINT_SIZE = 0.012  # [m]
CONTACT_FORCE_SCALE = 0.05  # [m/N]: the ball's weight (0.39 N for 40 g) is 20 mm long
CONTACT_FORCE_MAX_LENGTH = 0.15  # [m]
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


def contact_segments(points: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """Line segments (3, 2n) [m] from each point along its force, scaled and capped."""
    f = np.asarray(forces, dtype=float).reshape(-1, 3)
    magnitude = np.linalg.norm(f, axis=1, keepdims=True)
    length = np.minimum(CONTACT_FORCE_SCALE * magnitude, CONTACT_FORCE_MAX_LENGTH)
    direction = np.divide(f, magnitude, out=np.zeros_like(f), where=magnitude > 1e-12)
    start = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.stack([start, start + length * direction], axis=1).reshape(-1, 3).T


def draw_contacts(vis: meshcat.Visualizer, points: np.ndarray, forces: np.ndarray) -> None:
    """Draws the contacts under ``vis`` (``points`` and ``forces``); hides it when none."""
    if len(points) == 0:
        vis.set_property("visible", False)
        return
    position = np.asarray(points, dtype=np.float32).T
    # meshcat's points always take their colours from the vertices.
    color = np.tile(np.array(CONTACT_RGB, dtype=np.float32)[:, None], (1, position.shape[1]))
    vis["points"].set_object(g.Points(g.PointsGeometry(position, color), g.PointsMaterial(size=CONTACT_POINT_SIZE)))
    segments = contact_segments(points, forces).astype(np.float32)
    vis["forces"].set_object(g.LineSegments(g.PointsGeometry(segments), g.LineBasicMaterial(color=CONTACT_COLOR)))
    vis.set_property("visible", True)
