"""The meshcat scene of a MuJoCo model: built once, then moved by body poses alone.

Each drawn body becomes one meshcat node ``twin/<body>``; its visual geoms are children
``twin/<body>/<geom>`` placed at their body-local poses, so streaming a frame only sets
one transform per body. The twin owns the ``twin`` subtree (and the heads-up line's node
under the camera, :data:`OWNED_PATHS`): drawing a scene deletes them first, so a
long-lived server shows exactly the latest scene, never parts of an earlier one. Geoms of groups above ``max_group`` (MuJoCo Menagerie puts
collision shapes in group 3) and fully transparent geoms are left out.

Shapes: boxes, spheres, ellipsoids, cylinders (three.js puts their axis along y: turned
to MuJoCo's z), capsules (three.js r132 has none: a triangle mesh), planes (thin boxes;
an infinite plane is drawn :data:`INFINITE_PLANE_HALF_SIZE` wide) and meshes. A geom's
colour is its material's rgba where it has a material, else its own rgba; a material's
2-D texture is drawn on boxes and planes and stands in by its mean colour elsewhere.
"""

from __future__ import annotations

import dataclasses
import io
import logging

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import mujoco
import numpy as np

from twin.errors import UnknownNameError
from twin.viewer.contacts import collision_material, is_collision_geom
from twin.viewer.page_status import PAGE_PATH

log = logging.getLogger(__name__)

ROOT = "twin"
WORLD = "world"
# Everything the twin draws, deleted before each new scene: the scene, its overlays and
# a replay's animation under ROOT; the heads-up line under the camera (it turns with it);
# the page's status and notice (HTML over the view, twin.viewer.page_status).
HUD_PATH = "/Cameras/default/rotated/<object>/twin_hud"
COLORBAR_PATH = "/Cameras/default/rotated/<object>/twin_colorbar"
OWNED_PATHS: tuple[str, ...] = (ROOT, HUD_PATH, COLORBAR_PATH, PAGE_PATH)
MAX_GROUP = 2
# The page's fixed views: the camera's offset from the target [m], world frame. "top" is a
# little behind the vertical (straight down, the orbit controls lose their up direction).
# "person": from behind the human's edge (+y, the scene's human_grip site), 0.74 m from the
# board's centre 42 deg above it: the board and ball fill most of a 1280 x 800 page, its
# near edge above the page's status.
VIEW_OFFSETS = {"top": (0.0, -0.02, 1.1), "side": (1.3, -0.25, 0.15), "person": (0.0, 0.55, 0.5)}
INFINITE_PLANE_HALF_SIZE = 5.0  # [m]
PLANE_THICKNESS = 0.001  # [m]
CAPSULE_SEGMENTS = 24  # around the axis
CAPSULE_RINGS = 8  # per quarter circle of each cap
_THREE_REPEAT_WRAPPING = 1000
_TEXROLE_RGB = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
R_Y_TO_Z = tf.rotation_matrix(np.pi / 2, [1, 0, 0])  # three.js cylinders run along y: onto z


def node_name(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int) -> str:
    """A meshcat path component for a MuJoCo body or geom (``/`` would nest paths)."""
    name = mujoco.mj_id2name(model, obj, index)
    if not name:
        name = f"{'body' if obj == mujoco.mjtObj.mjOBJ_BODY else 'geom'}_{index}"
    return name.replace("/", ":")


def capsule_mesh(
    radius: float, half_length: float, segments: int = CAPSULE_SEGMENTS, rings: int = CAPSULE_RINGS
) -> tuple[np.ndarray, np.ndarray]:
    """A capsule along z centred at the origin, as (vertices (N, 3) [m], faces (M, 3)).

    The profile (two quarter circles joined by the straight side) is revolved about z;
    faces wind counter-clockwise seen from outside, so computed normals point outward.
    """
    theta = np.linspace(0.0, np.pi / 2, rings + 1)
    top = np.stack([radius * np.sin(theta), half_length + radius * np.cos(theta)], axis=1)
    bottom = np.stack([radius * np.sin(theta[::-1]), -half_length - radius * np.cos(theta[::-1])], axis=1)
    profile = np.concatenate([top, bottom])  # (P, 2): (distance from the axis, z), pole to pole
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    vertices = np.stack(
        [
            np.outer(profile[:, 0], np.cos(phi)),
            np.outer(profile[:, 0], np.sin(phi)),
            np.repeat(profile[:, 1:], segments, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(len(profile) - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c = a + segments
    d = b + segments
    faces = np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)]).reshape(-1, 3)
    return vertices, faces


def hex_color(rgba: np.ndarray) -> int:
    """0xRRGGBB of an rgba in [0, 1]."""
    r, gr, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba[:3])
    return (r << 16) | (gr << 8) | b


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of an 8-bit image (H, W[, 3 or 4]), row 0 at the top."""
    from PIL import (
        Image,  # meshcat's own dependency; far lighter to import than matplotlib
    )

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buffer, format="PNG")
    return buffer.getvalue()


def _texture_image(model: mujoco.MjModel, tex: int) -> np.ndarray:
    h, w, c = model.tex_height[tex], model.tex_width[tex], model.tex_nchannel[tex]
    adr = model.tex_adr[tex]
    return model.tex_data[adr : adr + h * w * c].reshape(h, w, c)


def _material_texture(model: mujoco.MjModel, geom: int) -> int:
    mat = model.geom_matid[geom]
    return int(model.mat_texid[mat, _TEXROLE_RGB]) if mat >= 0 else -1


def geom_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The colour a geom is drawn in: its material's rgba, else its own; in [0, 1]."""
    mat = model.geom_matid[geom]
    return np.array(model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom], dtype=float)


def _shape(model: mujoco.MjModel, geom: int) -> tuple[g.Geometry, np.ndarray, tuple[float, float]] | None:
    """(geometry, T_geom_shape, face size (x, y) [m] for textures), or None if not drawable."""
    kind = mujoco.mjtGeom(model.geom_type[geom])
    size = model.geom_size[geom]
    eye = np.eye(4)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return g.Box(2 * size), eye, (2 * size[0], 2 * size[1])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return g.Sphere(size[0]), eye, (0.0, 0.0)
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return g.Ellipsoid(size[:3]), eye, (0.0, 0.0)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return g.Cylinder(2 * size[1], size[0]), R_Y_TO_Z, (0.0, 0.0)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return g.TriangularMeshGeometry(*capsule_mesh(size[0], size[1])), eye, (0.0, 0.0)
    if kind == mujoco.mjtGeom.mjGEOM_PLANE:
        half = [s if s > 0 else INFINITE_PLANE_HALF_SIZE for s in size[:2]]
        box = g.Box([2 * half[0], 2 * half[1], PLANE_THICKNESS])
        return box, tf.translation_matrix([0, 0, -PLANE_THICKNESS / 2]), (2 * half[0], 2 * half[1])
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        return g.TriangularMeshGeometry(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf]), eye, (0.0, 0.0)
    return None


def _material(model: mujoco.MjModel, geom: int, face_size: tuple[float, float]) -> g.Material:
    rgba = geom_rgba(model, geom)
    tex = _material_texture(model, geom)
    texture = None
    if tex >= 0:
        image = _texture_image(model, tex)
        if model.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_2D and min(face_size) > 0:
            mat = model.geom_matid[geom]
            repeat = np.array(model.mat_texrepeat[mat], dtype=float)
            if model.mat_texuniform[mat]:
                repeat = repeat * np.asarray(face_size)
            texture = g.ImageTexture(
                g.PngImage(png_bytes(image)),
                wrap=[_THREE_REPEAT_WRAPPING, _THREE_REPEAT_WRAPPING],
                repeat=repeat.tolist(),
            )
        else:
            rgba[:3] *= image[..., :3].reshape(-1, 3).mean(axis=0) / 255.0
    return g.MeshLambertMaterial(color=hex_color(rgba), opacity=float(rgba[3]), map=texture)


@dataclasses.dataclass(frozen=True)
class Shape:
    """One drawn geom.

    Attributes:
        geom: MuJoCo geom id.
        path: meshcat path of its node, ``twin/<body>/<geom>``.
        geometry: meshcat geometry.
        material: meshcat material.
        T_body_shape: Pose of the meshcat geometry in the body frame (4, 4).
    """

    geom: int
    path: str
    geometry: g.Geometry
    material: g.Material
    T_body_shape: np.ndarray


class Scene:
    """The drawable part of a MuJoCo model, as meshcat nodes.

    Args:
        model: The model.
        max_group: Highest geom group drawn.
        camera: Name of a model camera to view from; None uses MuJoCo's default free
            camera (looking at the model's centre from ``visual/global`` azimuth and
            elevation).
        target: World point [m] the view looks at and orbits about; by default the
            model's centre (for a named camera: the point of its view axis nearest it).
        view: The start view: ``perspective`` (the camera above), ``top`` (the target from
            above), ``side`` (from the side, +x) or ``person`` (from the human's edge, +y);
            the page's buttons switch between them.
        collision: Also draw every geom that takes part in contacts (any group) as a
            wireframe, ``twin/<body>/collision:<geom>`` (:mod:`twin.viewer.contacts`).

    Attributes:
        shapes: The drawn geoms.
        body_ids: The moving bodies drawn (every body with a shape, except the world).
        body_paths: meshcat path of each of ``body_ids``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        max_group: int = MAX_GROUP,
        camera: str | None = None,
        target: np.ndarray | None = None,
        collision: bool = False,
        view: str = "perspective",
    ) -> None:
        if view not in VIEW_OFFSETS and view != "perspective":
            raise UnknownNameError("view", view, ("perspective", *VIEW_OFFSETS))
        self.view = view
        self.model = model
        self.camera = camera
        self.target = None if target is None else np.array(target, dtype=float)
        if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise UnknownNameError("camera", camera, names)
        shapes, bodies = [], []
        for geom in range(model.ngeom):
            if model.geom_group[geom] > max_group or geom_rgba(model, geom)[3] <= 0:
                continue
            shape = _shape(model, geom)
            if shape is None:
                log.warning(
                    "meshcat: geom %r of type %s is not drawn (no meshcat shape).",
                    node_name(model, mujoco.mjtObj.mjOBJ_GEOM, geom),
                    mujoco.mjtGeom(model.geom_type[geom]).name,
                )
                continue
            self._add(shapes, bodies, geom, shape, _material(model, geom, shape[2]), "")
        if collision:
            for geom in range(model.ngeom):
                shape = _shape(model, geom) if is_collision_geom(model, geom) else None
                if shape is not None and model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_PLANE:
                    self._add(shapes, bodies, geom, shape, collision_material(), "collision:")
        self.shapes: tuple[Shape, ...] = tuple(shapes)
        self.body_ids = np.array(sorted(bodies), dtype=int)
        self.body_paths: tuple[str, ...] = tuple(self.body_path(b) for b in self.body_ids)

    def _add(self, shapes: list, bodies: list, geom: int, shape, material: g.Material, prefix: str) -> None:
        geometry, T_geom_shape, _ = shape
        body = int(self.model.geom_bodyid[geom])
        if body != 0 and body not in bodies:
            bodies.append(body)
        name = node_name(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom)
        shapes.append(Shape(geom=geom, path=f"{self.body_path(body)}/{prefix}{name}", geometry=geometry,
                            material=material, T_body_shape=_geom_pose(self.model, geom) @ T_geom_shape))

    def body_path(self, body: int) -> str:
        """meshcat path of a body's node."""
        name = WORLD if body == 0 else node_name(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return f"{ROOT}/{name}"

    def draw(self, vis: meshcat.Visualizer) -> None:
        """Sends the view (camera, no grid or axes), deletes what the twin drew before
        (:data:`OWNED_PATHS`), then sends the whole static scene.

        The server replays its tree to a new page in the order the top-level nodes were
        first touched: the view goes first, so a page shows the scene from the start
        camera rather than build it under meshcat's default view.
        """
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        p_target = self._draw_camera(vis)
        for path in OWNED_PATHS:
            vis[path].delete()
        # meshcat's orbit controls always look at and turn about meshcat's origin (0.3.2
        # cannot move that target), so the scene is shifted to put the target there.
        vis[ROOT].set_transform(tf.translation_matrix(-p_target))
        self._draw_views(vis)
        for shape in self.shapes:
            vis[shape.path].set_object(shape.geometry, shape.material)
            vis[shape.path].set_transform(shape.T_body_shape)

    def view_offsets(self) -> dict[str, np.ndarray]:
        """Each view's camera position relative to the target [m], world frame."""
        p_target, p_camera, _ = self._view()
        return {"perspective": p_camera - p_target, **{k: np.array(v) for k, v in VIEW_OFFSETS.items()}}

    def _draw_camera(self, vis: meshcat.Visualizer) -> np.ndarray:
        """Places meshcat's camera at the start view and stores every view for the page's
        buttons; returns the target [m] the scene must be shifted by."""
        p_target, _, fovy = self._view()
        offsets = self.view_offsets()
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", camera_frame(offsets[self.view]))
        camera.set_property("fov", float(fovy))
        return p_target

    def _draw_views(self, vis: meshcat.Visualizer) -> None:
        # The page's view buttons read each view's camera position from an empty node's
        # translation (twin/viewer/server.py): under ROOT, deleted and redrawn with the scene.
        for name, offset in self.view_offsets().items():
            vis[f"{ROOT}/views/{name}"].set_transform(tf.translation_matrix(camera_frame(offset)))

    def _view(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(target [m], camera position [m], vertical field of view [deg]) in the world."""
        m = self.model
        center = np.array(m.stat.center, dtype=float) if self.target is None else self.target
        if self.camera is None:
            az, el = np.deg2rad(m.vis.global_.azimuth), np.deg2rad(m.vis.global_.elevation)
            forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            return center, center - 1.5 * m.stat.extent * forward, float(m.vis.global_.fovy)
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)  # camera poses come from mj_camlight, after kinematics
        cam = data.cam(self.camera)
        p_camera = cam.xpos.copy()
        forward = -cam.xmat.reshape(3, 3)[:, 2]  # MuJoCo cameras look along their -z
        if self.target is not None:
            return self.target, p_camera, float(m.cam_fovy[cam.id])
        # Orbit about the point of the view axis nearest the model's centre.
        p_target = p_camera + max(float(forward @ (center - p_camera)), 0.1) * forward
        return p_target, p_camera, float(m.cam_fovy[cam.id])

    def T_world_bodies(self, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
        """Poses (n, 4, 4) of :attr:`body_ids` from MuJoCo's ``xpos`` (nbody, 3) and ``xmat`` (nbody, 9)."""
        T = np.zeros((len(self.body_ids), 4, 4))
        T[:, :3, :3] = xmat[self.body_ids].reshape(-1, 3, 3)
        T[:, :3, 3] = xpos[self.body_ids]
        T[:, 3, 3] = 1.0
        return T


def camera_frame(p_world: np.ndarray) -> list[float]:
    """A world offset (x, y, z) [m] in meshcat's y-up camera frame ``rotated``: (x, z, -y)."""
    x, y, z = (float(c) for c in p_world)
    return [x, z, -y]


def _geom_pose(model: mujoco.MjModel, geom: int) -> np.ndarray:
    T = tf.quaternion_matrix(model.geom_quat[geom])  # both (w, x, y, z)
    T[:3, 3] = model.geom_pos[geom]
    return T
