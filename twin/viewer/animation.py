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


REPLAY_TRAIL_DOTS = 12  # the trail's dots in a replay, each REPLAY_TRAIL_STRIDE steps behind the last
REPLAY_TRAIL_STRIDE = 3
REPLAY_HUD_PERIOD = 1.0  # [s] between the replay's heads-up lines (one image each), and its last step


def replay_overlays(
    vis: meshcat.Visualizer,
    animation: Animation,
    scene: Scene,
    poses: np.ndarray,
    series: dict[str, np.ndarray],
    p_board_pivot: np.ndarray,
    episode: int = 0,
    reward: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """The live view's overlays, as tracks of the replay's ``animation``: the ball's trail
    (:func:`trail_tracks`), the grip arrow (:func:`grip_arrow_tracks`) and the heads-up
    line (:func:`hud_tracks`).

    Args:
        vis: The visualizer the scene is drawn in; the overlays are drawn here too.
        animation: From :func:`episode_animation`; gets the overlays' tracks.
        scene: The drawn scene (its board body ``board``).
        poses: From :func:`episode_poses`, (N, n_bodies, 4, 4).
        series: The recording's ``t`` (N,) [s], ``ball_position`` (N, 2) [m, board],
            ``grip_force`` (N, 3) [N, board], ``human_action`` and ``action`` (N, 2); any
            missing leaves its overlay out.
        p_board_pivot: The robot's grip on the board [m], board frame.
        episode: The episode's number, for the heads-up line.
        reward: (values, extent) of the map the episode ran under, for the line's reward.
    """
    board = int(np.flatnonzero(scene.body_ids == scene.model.body("board").id)[0])
    R_world_board = poses[:, board, :3, :3]
    p_world_pivot = poses[:, board, :3, 3] + R_world_board @ np.asarray(p_board_pivot, dtype=float)
    ball, force = series.get("ball_position"), series.get("grip_force")
    f_world = None if force is None else np.einsum("nij,nj->ni", R_world_board, np.asarray(force, dtype=float))
    if ball is not None:
        trail_tracks(vis, animation, scene.body_paths[board], np.asarray(ball, dtype=float))
    if f_world is not None:
        grip_arrow_tracks(vis, animation, p_world_pivot, f_world)
    if ball is not None and f_world is not None and "t" in series:
        hud_tracks(vis, animation, series, p_world_pivot, f_world, episode, reward)


def trail_tracks(vis: meshcat.Visualizer, animation: Animation, board_path: str, p_board_ball: np.ndarray) -> None:
    """The ball's trail: :data:`REPLAY_TRAIL_DOTS` dots on the board, each
    :data:`REPLAY_TRAIL_STRIDE` steps behind the last, moved by the animation.

    Args:
        board_path: The board body's meshcat path (the dots live in its frame).
        p_board_ball: The ball (x, y) [m] in the board frame at each step, (N, 2).
    """
    import meshcat.geometry as g
    import meshcat.transformations as tf

    from twin.viewer.overlays import OVERLAY_HEIGHT, TRAIL_POINT_SIZE

    for j in range(REPLAY_TRAIL_DOTS):
        shade = 1.0 - j / REPLAY_TRAIL_DOTS  # the newest dot orange, older ones paler
        color = (255 << 16) | (int(90 + 165 * (1 - shade)) << 8) | int(25 + 230 * (1 - shade))
        vis[f"{board_path}/trail/dot_{j}"].set_object(g.Sphere(TRAIL_POINT_SIZE / 2), g.MeshBasicMaterial(color=color))
    for k in range(len(p_board_ball)):
        with animation.at_frame(vis, k) as frame:
            for j in range(REPLAY_TRAIL_DOTS):
                x, y = p_board_ball[max(k - j * REPLAY_TRAIL_STRIDE, 0)][:2]
                frame[f"{board_path}/trail/dot_{j}"].set_transform(tf.translation_matrix([float(x), float(y), OVERLAY_HEIGHT]))


def grip_arrow_tracks(vis: meshcat.Visualizer, animation: Animation, p_world_pivot: np.ndarray, f_world: np.ndarray) -> None:
    """The grip force arrow at the pivot ``p_world_pivot`` (N, 3) [m], of ``f_world``
    (N, 3) [N], both world frame: moved, turned and its shaft stretched by the animation."""
    import meshcat.transformations as tf

    from twin.viewer.overlays import (
        FORCE_HEAD_LENGTH,
        FORCE_MAX_LENGTH,
        FORCE_SCALE,
        R_Y_TO_Z,
        draw_force_arrow,
        force_arrow_transforms,
    )

    draw_force_arrow(vis[f"{ROOT}/grip_force"])
    for k in range(len(f_world)):
        arrow = force_arrow_transforms(p_world_pivot[k], f_world[k])
        shaft = max(min(FORCE_SCALE * float(np.linalg.norm(f_world[k])), FORCE_MAX_LENGTH) - FORCE_HEAD_LENGTH, 1e-4)
        with animation.at_frame(vis, k) as frame:
            frame[f"{ROOT}/grip_force"].set_transform(arrow[""])
            # An animation moves and turns a node; its length is the shaft's scale along y.
            frame[f"{ROOT}/grip_force/shaft"].set_transform(tf.translation_matrix([0, 0, shaft / 2]) @ R_Y_TO_Z)
            frame[f"{ROOT}/grip_force/shaft"].set_property("scale", "vector3", [1.0, shaft, 1.0])
            frame[f"{ROOT}/grip_force/head"].set_transform(arrow["head"])


def hud_tracks(
    vis: meshcat.Visualizer,
    animation: Animation,
    series: dict[str, np.ndarray],
    p_world_pivot: np.ndarray,
    f_world: np.ndarray,
    episode: int,
    reward: tuple[np.ndarray, np.ndarray] | None,
) -> None:
    """The heads-up line: one image a :data:`REPLAY_HUD_PERIOD` and one for the last step,
    each shown by a visibility track while it is the current one (arguments as
    :func:`replay_overlays`'s; ``series`` holds ``t`` and ``ball_position``)."""
    from twin.viewer.hud import HUD_PATH, Status, draw_hud, hud_text
    from twin.viewer.overlays import reward_at, value_range

    t = np.asarray(series["t"], dtype=float)
    ball = series["ball_position"]
    n = len(t)
    human = series.get("human_action", np.zeros((n, 2)))
    robot = series.get("action", np.zeros((n, 2)))
    bounds = None if reward is None else value_range(reward[0])
    hud_steps = _hud_steps(t)
    for k in hud_steps:
        status = Status(float(t[k]), np.asarray(ball[k]), np.asarray(human[k]), np.asarray(robot[k]),
                        p_world_pivot[k], f_world[k])
        value = None if reward is None else reward_at(*reward, status.p_board_ball)
        draw_hud(vis[f"{HUD_PATH}/at_{k}"], hud_text(status, episode, value, bounds))
    # Each line is shown from its step to the next line's (a boolean track holds each key
    # until the next one).
    for i, k in enumerate(hud_steps):
        path = f"{HUD_PATH}/at_{k}"
        if k > 0:
            vis[path].set_property("visible", False)  # before the animation first applies
        keys = {0: False, k: True}
        if i + 1 < len(hud_steps):
            keys[hud_steps[i + 1]] = False
        for frame_index, visible in sorted(keys.items()):
            with animation.at_frame(vis, frame_index) as frame:
                frame[path].set_property("visible", "boolean", visible)


def _hud_steps(t: np.ndarray) -> list[int]:
    """The steps that get a heads-up line: the first, one each REPLAY_HUD_PERIOD, the last."""
    if len(t) == 0:
        return []
    marks = np.floor((t - t[0]) / REPLAY_HUD_PERIOD + 1e-9)
    steps = [0] + [int(k) for k in np.flatnonzero(np.diff(marks) > 0) + 1]
    if steps[-1] != len(t) - 1:
        steps.append(len(t) - 1)
    return steps
