"""A recorded episode as a meshcat animation: the page's time slider scrubs it."""

from __future__ import annotations

import meshcat
import mujoco
import numpy as np
import umsgpack
from meshcat.animation import Animation
from meshcat.commands import SetAnimation

from twin.viewer.scene import ROOT, Scene


def episode_poses(scene: Scene, qpos: np.ndarray, mocap_pose: np.ndarray | None = None) -> np.ndarray:
    """Poses of the scene's bodies at each recorded step, (N, n_bodies, 4, 4).

    Args:
        scene: The scene of the recording's model.
        qpos: MuJoCo ``qpos`` per step, (N, nq).
        mocap_pose: Position and quaternion (w, x, y, z) of each mocap body per step,
            (N, 7 * nmocap) [m, 1]; None keeps the model's default mocap poses.
    """
    model = scene.model
    data = mujoco.MjData(model)
    qpos = np.asarray(qpos, dtype=float)
    mocap = None if mocap_pose is None else np.asarray(mocap_pose, dtype=float).reshape(len(qpos), -1, 7)
    poses = np.empty((len(qpos), len(scene.body_ids), 4, 4))
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        if mocap is not None:
            data.mocap_pos[:] = mocap[k, :, :3]
            data.mocap_quat[:] = mocap[k, :, 3:]
        mujoco.mj_kinematics(model, data)
        poses[k] = scene.T_world_bodies(data.xpos, data.xmat)
    return poses


def episode_animation(vis: meshcat.Visualizer, scene: Scene, poses: np.ndarray, fps: float) -> Animation:
    """One keyframe per step for every body of ``scene`` that moves.

    Args:
        vis: The visualizer the scene is drawn in (the animation's paths start there).
        scene: The drawn scene.
        poses: From :func:`episode_poses`, (N, n_bodies, 4, 4).
        fps: Steps per second [Hz] (1 / control timestep), so the slider reads seconds.
    """
    animation = Animation(default_framerate=fps)
    # Bodies that never move need no track: the scene's first frame places them.
    moving = [i for i in range(poses.shape[1]) if not np.all(poses[:, i] == poses[:1, i])]
    for k in range(len(poses)):
        with animation.at_frame(vis, k) as frame:
            for i in moving:
                frame[scene.body_paths[i]].set_transform(poses[k, i])
    return animation


def set_animation(vis: meshcat.Visualizer, animation: Animation, play: bool = True, repetitions: int = 1) -> None:
    """Sends ``animation`` to play in the page, stored on the server under the twin's subtree.

    meshcat's own ``set_animation`` stores it at the server's root, where the next scene
    would find it; the page ignores the path, so the twin's ``ROOT`` holds it and the next
    scene's :meth:`Scene.draw` deletes it with the rest. ``vis.window`` is a
    :class:`twin.viewer.MeshcatConnection`.
    """
    data = SetAnimation(animation, play=play, repetitions=repetitions).lower()
    data["path"] = vis[ROOT].path.lower()
    vis.window.send_packed("set_animation", data["path"], umsgpack.packb(data))
