"""A recorded episode drawn in meshcat: its scene, what its session knew, and its animation.

``twin replay`` reads the recording and what its session folder says of it (the map the
episode ran under, the goals); :func:`show_episode` draws all of it on a connection:
the recording's scene at its first step, the map and goals on the board, then the
episode as an animation with the live view's trail, grip arrow and heads-up line
(:mod:`twin.viewer.animation`), playing once.
"""

from __future__ import annotations

import dataclasses

import meshcat
import numpy as np

from twin.errors import RecordingError
from twin.viewer.animation import episode_animation, episode_poses, replay_overlays, set_animation
from twin.viewer.board import board_view
from twin.viewer.colorbar import COLORBAR_PATH, draw_colorbar
from twin.viewer.connection import MeshcatConnection
from twin.viewer.overlays import (
    GOAL_HEIGHT,
    REWARD_COLORMAP,
    draw_goal_marker,
    draw_policy_goal_marker,
    draw_reward_map,
    move_goal,
    value_range,
)
from twin.viewer.scene import Scene

SERIES = ("t", "ball_position", "grip_force", "human_action", "action")  # what the overlays read


@dataclasses.dataclass(frozen=True)
class SessionMarks:
    """What a session knew of one of its episodes, drawn on the replay's board.

    Attributes:
        reward: (values (nx, ny), extent [m], label) of the map the episode ran under, as
            its learner saw it; None outside a session.
        goal: The subject's intended goal (x, y) [m], board frame, or None.
        policy_goal: The policy's goal (x, y) [m], board frame, or None.
    """

    reward: tuple[np.ndarray, np.ndarray, str] | None = None
    goal: np.ndarray | None = None
    policy_goal: np.ndarray | None = None


def recorded_poses(episode, model) -> tuple[np.ndarray, np.ndarray | None, float]:
    """(qpos (N, nq), mocap_pose (N, 7 nmocap) or None, control timestep [s]) of a
    recording, checked against ``model``.

    Raises:
        RecordingError: If the recording does not fit the model (another version of its scene).
    """
    meta = episode.meta
    qpos = np.asarray(episode["qpos"], dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or len(qpos) == 0:
        raise RecordingError(
            f"Recording {str(episode.path)!r} holds qpos of shape {qpos.shape}; the {meta['board']!r} "
            f"scene needs (N >= 1, {model.nq}). It was recorded with another version of the scene."
        )
    mocap = episode.arrays.get("mocap_pose")
    if mocap is not None and np.shape(mocap) != (len(qpos), 7 * model.nmocap):
        raise RecordingError(
            f"Recording {str(episode.path)!r} holds mocap_pose of shape {np.shape(mocap)}; "
            f"expected ({len(qpos)}, {7 * model.nmocap})."
        )
    dt = float(meta.get("control_timestep", 0.0))
    if not dt > 0:
        raise RecordingError(f"Recording {str(episode.path)!r} has no positive control_timestep in its header.")
    return qpos, mocap, dt


def draw_session_marks(vis: meshcat.Visualizer, scene: Scene, marks: SessionMarks) -> None:
    """Draws a session's reward map (with its colour bar) and goals on the scene's board."""
    board = scene.body_path(scene.model.body("board").id)
    if marks.reward is not None:
        values, extent, label = marks.reward
        draw_reward_map(vis[f"{board}/reward_map"], values, extent)
        draw_colorbar(vis[COLORBAR_PATH], *value_range(values), label, REWARD_COLORMAP)
    for name, draw, lift in (("goal", draw_goal_marker, 0.0), ("policy_goal", draw_policy_goal_marker, GOAL_HEIGHT)):
        goal = getattr(marks, name)
        if goal is not None:
            draw(vis[f"{board}/{name}"])
            move_goal(vis[f"{board}/{name}"], goal, lift=lift)


def show_episode(episode, connection: MeshcatConnection, marks: SessionMarks = SessionMarks()) -> None:
    """Draws the recording's scene on ``connection`` with ``marks`` and sends the episode
    as an animation that plays once.

    Raises:
        RecordingError: If the recording does not fit its board's current scene.
    """
    from twin.scene import load_model

    meta = episode.meta
    if "board" not in meta:
        raise RecordingError(f"Recording {str(episode.path)!r} names no board in its header.")
    model, info = load_model(meta["board"])
    qpos, mocap, dt = recorded_poses(episode, model)
    scene = Scene(model, **board_view(model, info))
    vis = meshcat.Visualizer(window=connection)
    poses = episode_poses(scene, qpos, mocap)
    with connection.batch():
        scene.draw(vis)
        for path, T in zip(scene.body_paths, poses[0]):
            vis[path].set_transform(T)
        draw_session_marks(vis, scene, marks)
    animation = episode_animation(vis, scene, poses, fps=1.0 / dt)
    series = {k: np.asarray(episode[k]) for k in SERIES if k in episode.arrays}
    reward = None if marks.reward is None else marks.reward[:2]
    with connection.batch():
        replay_overlays(vis, animation, scene, poses, series, info.p_board_robot_grip,
                        episode=int(meta.get("episode", 0)), reward=reward)
    set_animation(vis, animation, play=True, repetitions=1)
