"""Recordings as MCAP logs (one ``episode_NNNN.mcap`` per recording), JSON messages with
JSON schemas, as Foxglove reads them (its Plot and Raw Messages panels; Rerun opens MCAP too).

Each row of the recording is one message on each topic, stamped with the row's twin time
``t`` [s] (log and publish time in [ns]). A topic carries the series that belong together,
as ``{"timestamp": {"sec", "nsec"}, "t": ..., SERIES: {COLUMN: value}}``; a value that is
NaN (a current the CAN arm does not report) is ``null``, as JSON has no NaN. Python's JSON
floats are the shortest text that reads back to the same float64, so the log holds the
recording's numbers to the last bit.

Topics: ``/ball``, ``/board``, ``/joints``, ``/commands/robot``, ``/commands/human``,
``/grip``, ``/reward``, ``/hardware/gaps`` (the hardware run), ``/twin/state`` (qpos and
the hand's mocap pose), ``/series/NAME`` for any other series, and ``/ball/pose`` as a
``foxglove.PoseInFrame`` in the board frame. The episode's meta header is the MCAP
metadata record ``episode``; each channel's metadata names its series' units and frames.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
from mcap.writer import CompressionType, Writer

from twin.export.source import Source, columns, unit_and_frame

# topic -> the recording's series it carries (those the recording has).
TOPICS: dict[str, tuple[str, ...]] = {
    "/ball": ("ball_position", "ball_velocity"),
    "/board": ("board_angles",),
    "/joints": ("joint_positions", "joint_targets", "joint_torques", "joint_currents"),
    "/commands/robot": ("action", "robot_target"),
    "/commands/human": ("human_action", "human_target"),
    "/grip": ("grip_force",),
    "/hardware/gaps": ("ball_gap", "joint_gap", "ball_seen"),
    "/twin/state": ("qpos", "mocap_pose"),
}
REWARD_TOPIC = "/reward"
POSE_TOPIC = "/ball/pose"
PROFILE = ""  # not ROS: plain JSON messages
_TIME_SCHEMA = {
    "type": "object", "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
# foxglove.PoseInFrame, the file schemas/jsonschema/PoseInFrame.json of foxglove/schemas at
# dd8b4f38df88908e05f3ddee18ffddfa5ef7a4cd, as Foxglove's 3D panel reads it.
POSE_IN_FRAME: dict[str, Any] = json.loads((Path(__file__).parent / "foxglove_PoseInFrame.json").read_text())


def topic_series(source: Source) -> dict[str, tuple[str, ...]]:
    """The topics of this recording and the series each carries; every series is on one."""
    arrays = source.episode.arrays
    out = {topic: tuple(n for n in names if n in arrays) for topic, names in TOPICS.items()}
    placed = {n for names in out.values() for n in names} | {"t"}
    out.update({f"/series/{name}": (name,) for name in arrays if name not in placed})
    return {topic: names for topic, names in out.items() if names}


def _schema(title: str, source: Source, names: Sequence[str]) -> dict[str, Any]:
    episode = source.episode
    properties: dict[str, Any] = {"timestamp": _TIME_SCHEMA, "t": {"type": "number", "description": "twin time [s]"}}
    for name in names:
        unit, frame = unit_and_frame(episode, name)
        properties[name] = {
            "type": "object", "description": f"[{unit}] in frame {frame}",
            "properties": {c: {"type": ["number", "null"]} for c in columns(episode, name)},
            "required": list(columns(episode, name)), "additionalProperties": False,
        }
    return {"title": title, "type": "object", "properties": properties, "required": list(properties)}


def _number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _stamp(t: float) -> dict[str, int]:
    ns = max(0, round(t * 1e9))
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def _messages(source: Source, names: Sequence[str]) -> Iterator[dict[str, Any]]:
    episode = source.episode
    t = episode["t"]
    tables = {name: (columns(episode, name), episode[name].reshape(len(t), -1).tolist()) for name in names}
    for i, ti in enumerate(t.tolist()):
        message: dict[str, Any] = {"timestamp": _stamp(ti), "t": ti}
        for name, (cols, rows) in tables.items():
            message[name] = {c: _number(v) for c, v in zip(cols, rows[i])}
        yield message


def _meta_strings(meta: dict[str, Any]) -> dict[str, str]:
    return {key: value if isinstance(value, str) else json.dumps(value) for key, value in meta.items()}


def write_mcap(source: Source, path: Path) -> int:
    """Writes one recording as an MCAP log at ``path``; returns the messages written."""
    episode = source.episode
    t = episode["t"].tolist()
    times = [max(0, round(ti * 1e9)) for ti in t]
    count = 0
    with open(path, "wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="mico-board-twin")
        writer.add_metadata("episode", _meta_strings(episode.meta))
        writer.add_metadata("export", {"recording": str(episode.path), "split": source.split, "task": source.task()})

        def channel(topic: str, schema: dict[str, Any], metadata: dict[str, str]) -> int:
            schema_id = writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            return writer.register_channel(topic, "json", schema_id, metadata)

        def publish(channel_id: int, messages: Iterator[dict[str, Any]]) -> None:
            nonlocal count
            for ns, message in zip(times, messages):
                writer.add_message(channel_id, log_time=ns, publish_time=ns, data=json.dumps(message).encode(), sequence=count)
                count += 1

        for topic, names in topic_series(source).items():
            units = {name: "[{}] {}".format(*unit_and_frame(episode, name)) for name in names}
            publish(channel(topic, _schema(f"mico_board_twin{topic.replace('/', '.')}", source, names), units), _messages(source, names))
        reward, origin = source.reward
        reward_schema = {"title": "mico_board_twin.reward", "type": "object", "properties": {
            "timestamp": _TIME_SCHEMA, "t": {"type": "number"}, "reward": {"type": ["number", "null"], "description": "[1]"}},
            "required": ["timestamp", "t", "reward"]}
        publish(
            channel(REWARD_TOPIC, reward_schema, {"source": origin}),
            ({"timestamp": _stamp(ti), "t": ti, "reward": _number(r)} for ti, r in zip(t, reward.tolist())),
        )
        xy = episode["ball_position"].tolist()
        publish(channel(POSE_TOPIC, POSE_IN_FRAME, {"frame": "board"}), (
            {"timestamp": _stamp(ti), "frame_id": "board",
             "pose": {"position": {"x": p[0], "y": p[1], "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
            for ti, p in zip(t, xy)
        ))
        writer.finish()
    return count


def write_mcaps(sources: Sequence[Source], root: Path) -> list[Path]:
    """Writes each recording as ``root/episode_NNNN.mcap`` (NNNN: its place in the export)."""
    paths = []
    for index, source in enumerate(sources):
        path = root / f"episode_{index:04d}.mcap"
        write_mcap(source, path)
        paths.append(path)
    return paths


def read_series(path: Path) -> dict[str, np.ndarray]:
    """The series an MCAP log of :func:`write_mcap` holds, read back with the mcap reader
    (``null`` back to NaN): series name -> (N, columns), and ``reward`` (N,)."""
    from mcap.reader import make_reader

    rows: dict[str, list[list[float]]] = {}
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            if channel.topic == POSE_TOPIC:
                continue
            data = json.loads(message.data)
            for name, value in data.items():
                if name == "timestamp" or (name == "t" and channel.topic != "/ball"):
                    continue
                row = [value] if not isinstance(value, dict) else list(value.values())
                rows.setdefault(name, []).append([np.nan if v is None else v for v in row])
    return {name: np.array(r, dtype=float) for name, r in rows.items()}
