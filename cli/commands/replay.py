"""``twin replay``: a recorded episode, played in meshcat with its time slider."""

from __future__ import annotations

import argparse

import numpy as np

from cli.commands.common import add_viewer_arguments, keep_serving, viewer_requested


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="play a recorded episode in meshcat",
        description=(
            "Play a recording of `twin run --record` (an episode_NNNN.npz file) as a meshcat "
            "animation: the page's Animations panel plays it and its time slider scrubs it. "
            "A recording inside a session folder (twin train, twin experiment) is shown over "
            "the reward map it was run under, with the subject's intended goal (green) and "
            "the policy's goal (blue). Without --meshcat or --meshcat-url, print what the "
            "recording holds."
        ),
    )
    p.add_argument("recording", metavar="RECORDING", help="episode file, e.g. runs/episode_0000.npz")
    add_viewer_arguments(p, live=False)
    p.set_defaults(func=main)


def describe(episode) -> str:
    """One line on what a recording holds."""
    meta = episode.meta
    steps = int(meta.get("steps_run", len(episode["t"]) - 1))  # the first row is the reset
    dt = float(meta.get("control_timestep", 0.0))
    outcome = "the ball fell" if meta.get("fell") else "the ball stayed on the board"
    if meta.get("stopped"):
        outcome += ", the human stopped"
    return (
        f"{episode.path}: board {meta.get('board', '?')}, {steps} steps ({steps * dt:.1f} s), "
        f"robot {meta.get('robot', '?')}, human {meta.get('human', '?')}, seed {meta.get('seed', '?')}; "
        f"{outcome}"
    )


def session_overlays(episode) -> dict:
    """What a session folder knows of a recording in it: ``reward_map`` (the map file the
    episode ran under), ``goal`` and ``policy_goal`` ((x, y) [m], board frame); {} outside one.

    Training episode N of ``recordings/`` ran under ``reward_maps/map_N`` (map 0 is the
    prior's, map N the one learned from episodes 0..N-1); the validation episode under
    the last map.
    """
    import json
    from pathlib import Path

    path = Path(episode.path)
    root = path.parent.parent
    maps = sorted((root / "reward_maps").glob("map_*.npz"))
    if path.parent.name not in ("recordings", "validation") or not maps:
        return {}
    rows: list = []
    validation: dict = {}
    if (root / "session.json").is_file():
        report = json.loads((root / "session.json").read_text())
        rows, validation = report.get("iterations", []), report.get("validation", {})
    if path.parent.name == "validation":
        return {"reward_map": maps[-1], "goal": validation.get("intended_goal")}
    index = int(episode.meta.get("episode", path.stem.rsplit("_", 1)[-1]))
    row = rows[index] if index < len(rows) else {}
    chosen = root / "reward_maps" / f"map_{index:04d}.npz"
    return {
        "reward_map": chosen if chosen.is_file() else None,
        "goal": row.get("intended_goal"),
        "policy_goal": row.get("policy_goal"),
    }


def draw_session_overlays(vis, scene, overlays: dict) -> None:
    """Draws a session's reward map and goals (:func:`session_overlays`) on the scene's board."""
    import mujoco

    from twin.viewer import load_reward_map
    from twin.viewer.overlays import (
        GOAL_HEIGHT,
        draw_goal_marker,
        draw_policy_goal_marker,
        draw_reward_map,
        move_goal,
    )

    board = scene.body_path(mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, "board"))
    if overlays.get("reward_map") is not None:
        draw_reward_map(vis[f"{board}/reward_map"], *load_reward_map(str(overlays["reward_map"])))
    for name, draw, lift in (("goal", draw_goal_marker, 0.0), ("policy_goal", draw_policy_goal_marker, GOAL_HEIGHT)):
        if overlays.get(name) is not None:
            draw(vis[f"{board}/{name}"])
            move_goal(vis[f"{board}/{name}"], overlays[name], lift=lift)


def show(episode, connection) -> None:
    """Draws the recording's scene on ``connection`` and sends the episode as an animation.

    Raises:
        RecordingError: If the recording does not fit its board's current scene.
    """
    import meshcat

    from twin.errors import RecordingError
    from twin.scene import load_model
    from twin.viewer import Scene, board_view, episode_animation, episode_poses
    from twin.viewer.animation import set_animation

    meta = episode.meta
    if "board" not in meta:
        raise RecordingError(f"Recording {str(episode.path)!r} names no board in its header.")
    model, info = load_model(meta["board"])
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
    if not (np.all(np.isfinite(qpos)) and (mocap is None or np.all(np.isfinite(mocap)))):
        raise RecordingError(f"Recording {str(episode.path)!r} holds NaN or infinite poses.")
    dt = float(meta.get("control_timestep", 0.0))
    if not dt > 0:
        raise RecordingError(f"Recording {str(episode.path)!r} has no positive control_timestep in its header.")

    scene = Scene(model, **board_view(model, info))
    vis = meshcat.Visualizer(window=connection)
    poses = episode_poses(scene, qpos, mocap)
    overlays = session_overlays(episode)
    with connection.batch():
        scene.draw(vis)
        for path, T in zip(scene.body_paths, poses[0]):
            vis[path].set_transform(T)
        draw_session_overlays(vis, scene, overlays)
    set_animation(vis, episode_animation(vis, scene, poses, fps=1.0 / dt), play=True, repetitions=1)
    if overlays.get("reward_map") is not None:
        print(f"reward map: {overlays['reward_map']}")


def main(args: argparse.Namespace) -> int:
    from twin.recording import read_episode

    episode = read_episode(args.recording)
    print(describe(episode))
    if not viewer_requested(args):
        print("add --meshcat (or --meshcat-url tcp://HOST:PORT) to play it in a browser")
        return 0
    from twin.viewer import MeshcatConnection

    connection = MeshcatConnection(args.meshcat_url, timeout=10.0, web_host=args.meshcat_host)
    try:
        show(episode, connection)
        print(f"meshcat: open {connection.web_url} (Animations: play, pause, time slider)", flush=True)
        keep_serving(connection)  # a remote server keeps the scene for any browser that connects
        return 0
    finally:
        connection.close()
