"""Rendered views of a ChArUco target in front of a simulated camera, for ``calibrate-camera --source sim``.

A small scene of its own: a camera with the twin camera's field of view and frame size at
the origin, looking down -z, and the target (a thin box with the target image on its top)
on a mocap body, placed at random distances, offsets and tilts so that the views cover
the whole image.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.camera.charuco import CharucoTarget
from twin.camera.errors import CameraError
from twin.opengl import rendering_failed, require_rendering

TARGET_THICKNESS = 0.002  # [m]
# Largest rendered frame side [px]: OpenGL's renderbuffers stop at a few thousand pixels
# on most drivers, and calibrating needs no more than a real camera gives.
MAX_FRAME_PX = 4096


def _scene(fovy_deg: float, width: int, height: int, target: CharucoTarget) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = width
    spec.visual.global_.offheight = height
    image = target.image()
    tex = spec.add_texture(
        name="target", type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=image.shape[1], height=image.shape[0], nchannel=3,
    )
    tex.data = np.repeat(image[:, :, None], 3, axis=2).tobytes()
    spec.add_material(name="target", textures=["", "target"], specular=0.0)
    spec.worldbody.add_camera(name="camera", fovy=fovy_deg)
    spec.worldbody.add_light(pos=[0, 0, 0.5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    body = spec.worldbody.add_body(name="target", mocap=True)
    w, h = target.size_m
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[w / 2, h / 2, TARGET_THICKNESS / 2], material="target"
    )
    return spec.compile()


def render_target_views(
    fovy_deg: float, width: int, height: int, target: CharucoTarget, n_views: int = 12, seed: int = 0
) -> list[np.ndarray]:
    """``n_views`` BGR frames (height, width, 3) of ``target`` seen by a pinhole camera of ``fovy_deg``.

    Raises:
        CameraError: If a side is not in 1..:data:`MAX_FRAME_PX` px or OpenGL cannot render it.
    """
    if not (1 <= width <= MAX_FRAME_PX and 1 <= height <= MAX_FRAME_PX):
        raise CameraError(
            f"A simulated frame of {width}x{height} px cannot be rendered; width and height "
            f"must be in 1..{MAX_FRAME_PX} px."
        )
    require_rendering("Rendering the calibration target")
    try:
        return _render(_scene(fovy_deg, width, height, target), fovy_deg, width, height, n_views, seed)
    except Exception as exc:
        # PyOpenGL raises its own kinds (NullFunctionError for osmesa without its library).
        if isinstance(exc, (mujoco.FatalError, RuntimeError, ImportError)) or type(exc).__module__.startswith("OpenGL"):
            raise rendering_failed(f"Rendering a {width}x{height} px frame", exc) from exc
        raise


def _render(model: mujoco.MjModel, fovy_deg: float, width: int, height: int, n_views: int, seed: int) -> list[np.ndarray]:
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    tan_y = np.tan(np.radians(fovy_deg) / 2)
    tan_x = tan_y * width / height
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for _ in range(n_views):
            distance = rng.uniform(0.55, 0.95)
            # Offsets of up to a third of the field, so the target reaches the image corners.
            offset = rng.uniform(-1, 1, size=2) * distance * np.array([tan_x, tan_y]) / 3
            data.mocap_pos[0] = [offset[0], offset[1], -distance]
            tilt = np.radians(rng.uniform(-35, 35, size=2))
            spin = np.radians(rng.uniform(-20, 20))
            quat = np.zeros(4)
            mujoco.mju_euler2Quat(quat, np.array([tilt[0], tilt[1], spin]), "xyz")
            data.mocap_quat[0] = quat
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="camera")
            frames.append(np.ascontiguousarray(renderer.render()[:, :, ::-1]))
    return frames
