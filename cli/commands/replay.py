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
    report = _session_report(root / "session.json") if (root / "session.json").exists() else {}
    rows, validation = report.get("iterations", []), report.get("validation", {})
    shape = report.get("config", {}).get("reward_shape") if rows or validation else None
    if path.parent.name == "validation":
        return {"reward_map": maps[-1], "goal": validation.get("intended_goal"), "reward_shape": shape}
    index = int(episode.meta.get("episode", path.stem.rsplit("_", 1)[-1]))
    row = rows[index] if 0 <= index < len(rows) else {}
    chosen = root / "reward_maps" / f"map_{index:04d}.npz"
    return {
        "reward_map": chosen if chosen.is_file() else None,
        "goal": row.get("intended_goal"),
        "policy_goal": row.get("policy_goal"),
        "reward_shape": shape,
    }


def learner_map(path, shape: str | None) -> tuple[np.ndarray, np.ndarray, str]:
    """(values, extent [m], label) of a session's saved map as its learner saw it: rescaled
    by the session's ``reward_shape`` where the map is an EVL or Bayes one, else as saved."""
    from learning.evl.grid import StateGrid
    from learning.evl.reward import REWARD_METHODS, RewardMap
    from learning.agent.reward_env import REWARD_SHAPES, shape_reward
    from twin.viewer import load_reward_map

    values, extent = load_reward_map(str(path))
    with np.load(path) as saved:
        method = str(saved["method"]) if "method" in saved.files else ""
    if shape not in REWARD_SHAPES or method not in REWARD_METHODS:
        return values, extent, "reward (as saved)"
    grid = StateGrid(tuple(extent[0]), tuple(extent[1]), shape=values.shape)
    flat = np.full(values.shape, 1.0 / values.size)  # the rescale reads the values only
    shaped = shape_reward(RewardMap(grid, values, method, flat, flat), shape).values
    return shaped, extent, f"reward the learner sees ({shape} rescale)"


def _session_report(path) -> dict:
    """A session's ``session.json``, checked to hold its ``iterations`` rows and its
    ``validation`` row.

    Raises:
        RecordingError: If the file is not a whole session.json (cut off, another shape).
    """
    import json

    from learning.study.folder import MAX_SESSION_BYTES
    from twin.errors import RecordingError
    from twin.inputs import read_input_file

    hint = "a session folder's session.json is written last and whole by twin train; run the session again"
    data = read_input_file(path, "Session file", MAX_SESSION_BYTES, hint, RecordingError)
    try:
        report = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise RecordingError(f"Session file {str(path)!r} is not valid JSON ({exc}); {hint}.") from None
    rows = report.get("iterations", []) if isinstance(report, dict) else None
    validation = report.get("validation", {}) if isinstance(report, dict) else None
    if not (isinstance(rows, list) and all(isinstance(r, dict) for r in rows) and isinstance(validation, dict)):
        raise RecordingError(
            f"Session file {str(path)!r} holds a {type(report).__name__}, not a session (an object with "
            f"a list of iterations and a validation object); {hint}."
        )
    return report


def show(episode, connection) -> None:
    """Draws the recording on ``connection`` over what its session folder knows of it
    (:func:`twin.viewer.replay.show_episode`).

    Raises:
        RecordingError: If the recording does not fit its board's current scene.
    """
    from twin.viewer.replay import SessionMarks, show_episode

    overlays = session_overlays(episode)
    reward = None
    if overlays.get("reward_map") is not None:
        reward = learner_map(overlays["reward_map"], overlays.get("reward_shape"))
    goal, policy_goal = (overlays.get(k) for k in ("goal", "policy_goal"))
    show_episode(episode, connection, SessionMarks(
        reward,
        None if goal is None else np.asarray(goal, dtype=float),
        None if policy_goal is None else np.asarray(policy_goal, dtype=float),
    ))
    if reward is not None:
        print(f"reward map: {overlays['reward_map']}")


def main(args: argparse.Namespace) -> int:
    from twin.errors import RecordingError
    from twin.recording import read_episode

    episode = read_episode(args.recording, required=("t", "ball_position"))
    if not len(episode["t"]):
        raise RecordingError(f"Recording {str(episode.path)!r} holds no rows (it ended before its first step); nothing to replay.")
    print(describe(episode))
    if not viewer_requested(args):
        print("add --meshcat (or --meshcat-url tcp://HOST:PORT) to play it in a browser")
        return 0
    from twin.viewer import MeshcatConnection

    connection = MeshcatConnection(args.meshcat_url, timeout=10.0, host=args.meshcat_host)
    try:
        show(episode, connection)
        print(f"meshcat: open {connection.web_url} (Animations: play, pause, time slider)", flush=True)
        keep_serving(connection)  # a remote server keeps the scene for any browser that connects
        return 0
    finally:
        connection.close()
