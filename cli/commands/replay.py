"""``twin replay``: a recorded episode, played in meshcat with its time slider."""

from __future__ import annotations

import argparse
import time

import numpy as np

from cli.commands.common import add_viewer_arguments, board_view, viewer_requested


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="play a recorded episode in meshcat",
        description=(
            "Play a recording of `twin run --record` (an episode_NNNN.npz file) as a meshcat "
            "animation: the page's Animations panel plays it and its time slider scrubs it. "
            "Without --meshcat or --meshcat-url, print what the recording holds."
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


def show(episode, connection) -> None:
    """Draws the recording's scene on ``connection`` and sends the episode as an animation.

    Raises:
        RecordingError: If the recording does not fit its board's current scene.
    """
    import meshcat

    from twin.errors import RecordingError
    from twin.scene import load_model
    from twin.viewer import Scene, episode_animation, episode_poses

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
    with connection.batch():
        scene.draw(vis)
        for path, T in zip(scene.body_paths, poses[0]):
            vis[path].set_transform(T)
    vis.set_animation(episode_animation(vis, scene, poses, fps=1.0 / dt), play=True, repetitions=1)


def main(args: argparse.Namespace) -> int:
    from twin.recording import read_episode

    episode = read_episode(args.recording)
    print(describe(episode))
    if not viewer_requested(args):
        print("add --meshcat (or --meshcat-url tcp://HOST:PORT) to play it in a browser")
        return 0
    from twin.viewer import MeshcatConnection, ViewerError

    connection = MeshcatConnection(args.meshcat_url, timeout=10.0)
    try:
        show(episode, connection)
        print(f"meshcat: open {connection.web_url} (Animations: play, pause, time slider)", flush=True)
        if connection.server is None:
            return 0  # the remote server keeps the scene for any browser that connects
        print("serving the replay; press Ctrl-C to stop", flush=True)
        try:
            while connection.server.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return 0
        raise ViewerError(f"The local meshcat server stopped (exit code {connection.server.returncode}).")
    finally:
        connection.close()
