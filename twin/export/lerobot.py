"""Recordings as a LeRobot v3.0 dataset, written with pyarrow alone (no lerobot, no torch).

The layout follows lerobot's own source at huggingface/lerobot@7427f31:
``src/lerobot/datasets/utils.py`` (path templates, chunk and file sizes, ``DatasetInfo``),
``src/lerobot/datasets/dataset_metadata.py`` (the episode rows: ``dataset_from_index``,
``data/chunk_index``, ``meta/episodes/...``; the tasks table indexed by the task string),
``src/lerobot/datasets/compute_stats.py`` (min, max, mean, std, count, q01..q99 per feature),
``src/lerobot/utils/constants.py`` (``DEFAULT_FEATURES``) and
``docs/source/lerobot-dataset-v3.mdx``::

    meta/info.json                          schema, fps, path templates, splits
    meta/stats.json                         per feature statistics over every frame
    meta/tasks.parquet                      task string (the index) -> task_index
    meta/episodes/chunk-000/file-000.parquet  one row per episode, with the twin's meta
    meta/twin.json                          the recordings' units, frames and meta headers
    data/chunk-000/file-000.parquet         the frames, many episodes per file

``observation.state`` (ball, board, joints) and ``action`` (the robot's roll and pitch
rates) are float32 as LeRobot's policies take them; every other series is kept as a
float64 ``observation.NAME`` so that nothing recorded is lost or rounded.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from twin.errors import RecordingError
from twin.export.source import Source, columns, unit_and_frame

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "kinova_mico"
# lerobot's DEFAULT_CHUNK_SIZE, DEFAULT_DATA_FILE_SIZE_IN_MB, DEFAULT_VIDEO_FILE_SIZE_IN_MB.
CHUNKS_SIZE = 1000
DATA_FILE_SIZE_IN_MB = 100
VIDEO_FILE_SIZE_IN_MB = 200
CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE_PATTERN + ".parquet"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE_PATTERN + ".parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
# The recording's series that make up observation.state, in order; "action" is the robot's.
STATE_SERIES: tuple[str, ...] = ("ball_position", "ball_velocity", "board_angles", "joint_positions")
ACTION_SERIES = "action"
INDEX_FEATURES: tuple[str, ...] = ("frame_index", "episode_index", "index", "task_index")


def _feature(dtype: str, width: int, names: Sequence[str] | None) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [width], "names": list(names) if names is not None else None}


def _extra_series(source: Source) -> list[str]:
    return [name for name in source.episode.arrays if name not in (*STATE_SERIES, ACTION_SERIES)]


def features(source: Source) -> dict[str, dict[str, Any]]:
    """The dataset's features, as info.json lists them, from the first recording."""
    episode = source.episode
    state_names = [f"{name}.{c}" for name in STATE_SERIES for c in columns(episode, name)]
    out = {
        "observation.state": _feature("float32", len(state_names), state_names),
        "action": _feature("float32", len(columns(episode, ACTION_SERIES)), columns(episode, ACTION_SERIES)),
    }
    for name in _extra_series(source):
        out[f"observation.{name}"] = _feature("float64", len(columns(episode, name)), columns(episode, name))
    out["next.reward"] = _feature("float32", 1, None)
    out["next.done"] = _feature("bool", 1, None)
    out["timestamp"] = _feature("float32", 1, None)
    for name in INDEX_FEATURES:
        out[name] = _feature("int64", 1, None)
    return out


def check_same_series(sources: Sequence[Source]) -> None:
    """One dataset has one set of features.

    Raises:
        RecordingError: If a recording lacks a series the first has, or has another.
    """
    first = sources[0].episode
    missing = [name for name in (*STATE_SERIES, ACTION_SERIES) if name not in first.arrays]
    if missing:
        raise RecordingError(f"Recording {str(first.path)!r} lacks {', '.join(missing)}; a dataset needs the ball, board, joints and action.")
    shapes = {name: a.shape[1:] for name, a in first.arrays.items()}
    for source in sources[1:]:
        other = {name: a.shape[1:] for name, a in source.episode.arrays.items()}
        if other != shapes:
            odd = sorted(set(shapes) ^ set(other)) or sorted(n for n in shapes if shapes[n] != other[n])
            raise RecordingError(
                f"Recordings {str(first.path)!r} and {str(source.episode.path)!r} differ in series {', '.join(odd)}; "
                "one dataset has one set of features: export each kind of recording (run, teleop, hardware) on its own."
            )


def fps_of(source: Source) -> int:
    """The integer frame rate [Hz] LeRobot's info.json needs, from the control timestep.

    Raises:
        RecordingError: If 1 / control_timestep is not (within 1e-6) an integer.
    """
    dt = float(source.meta.get("control_timestep", 0.0))
    fps = round(1.0 / dt)
    if fps < 1 or abs(1.0 / dt - fps) > 1e-6:
        raise RecordingError(
            f"Recording {str(source.episode.path)!r} has control_timestep {dt} s, {1.0 / dt:.4g} Hz; "
            "a LeRobot dataset needs an integer frame rate (0.05 s: 20 Hz, 0.1 s: 10 Hz)."
        )
    return fps


def frame_columns(
    source: Source, feats: dict[str, dict[str, Any]], episode_index: int, start: int, task_index: int, fps: int
) -> dict[str, np.ndarray]:
    """One episode's frames, feature name -> array (N, width) or (N,): its first frame is
    the dataset's frame ``start``, its frame rate ``fps`` [Hz]."""
    episode = source.episode
    n = len(episode["ball_position"])
    frames = np.arange(n, dtype=np.int64)
    out: dict[str, np.ndarray] = {
        "observation.state": np.concatenate(
            [episode[name].reshape(n, -1) for name in STATE_SERIES], axis=1
        ).astype(np.float32),
        "action": episode[ACTION_SERIES].reshape(n, -1).astype(np.float32),
    }
    for name in _extra_series(source):
        out[f"observation.{name}"] = episode[name].reshape(n, -1).astype(np.float64)
    out["next.reward"] = source.reward[0].astype(np.float32)
    out["next.done"] = frames == n - 1
    # LeRobot's own writer stamps frame i at i / fps (dataset_writer.add_frame).
    out["timestamp"] = (frames / fps).astype(np.float32)
    out["frame_index"] = frames
    out["episode_index"] = np.full(n, episode_index, dtype=np.int64)
    out["index"] = start + frames
    out["task_index"] = np.full(n, task_index, dtype=np.int64)
    return {name: out[name] for name in feats}


_ARROW = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}


def _column(values: np.ndarray, ft: dict[str, Any]) -> pa.Array:
    """A shape (1,) feature is a plain column (datasets.Value), a wider one a fixed-size
    list (datasets.Sequence(length=n)), as lerobot's get_hf_features_from_features maps them."""
    kind = _ARROW[ft["dtype"]]
    if ft["shape"] == [1]:
        return pa.array(values.reshape(-1), type=kind)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=kind), ft["shape"][0])


def frame_table(frames: dict[str, np.ndarray], feats: dict[str, dict[str, Any]]) -> pa.Table:
    return pa.table({name: _column(frames[name], feats[name]) for name in feats})


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """min, max, mean, std, count and q01..q99 of one feature over its frames, per column
    (NaN, a current the CAN arm does not report, left out). Quantiles are exact, where
    lerobot's RunningQuantileStats approximates them by histogram."""
    x = values.reshape(len(values), -1).astype(np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: its stats are NaN
        stats = {
            "min": np.nanmin(x, axis=0), "max": np.nanmax(x, axis=0),
            "mean": np.nanmean(x, axis=0), "std": np.nanstd(x, axis=0),
            "count": np.array([len(x)]),
        }
        quantile = np.nanquantile if np.isnan(x).any() else np.quantile  # the first is slow
        for q, value in zip(QUANTILES, quantile(x, QUANTILES, axis=0)):
            stats[f"q{int(q * 100):02d}"] = value
    return stats


def _json_stats(stats: dict[str, np.ndarray]) -> dict[str, list]:
    return {key: value.tolist() for key, value in stats.items()}


def _tasks_table(tasks: Sequence[str]) -> pa.Table:
    """meta/tasks.parquet as pandas writes it: the task string is the frame's index
    (lerobot reads it with pandas.read_parquet and looks tasks up by that index)."""
    table = pa.table({"task_index": pa.array(range(len(tasks)), type=pa.int64()), "task": pa.array(list(tasks), type=pa.string())})
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def _splits(sources: Sequence[Source]) -> dict[str, str]:
    out, start = {}, 0
    for split in ("train", "validation"):
        n = sum(1 for s in sources if s.split == split)
        if n:
            out[split] = f"{start}:{start + n}"
            start += n
    return out


def _meta_columns(source: Source) -> dict[str, Any]:
    """The twin's meta of an episode, as columns of the episodes table."""
    meta = source.meta
    return {
        "twin/board": str(meta.get("board")),
        "twin/method": source.method,
        "twin/backend": source.backend,
        "twin/seed": int(meta["seed"]) if isinstance(meta.get("seed"), int) else -1,
        "twin/split": source.split,
        "twin/run": str(meta.get("run", "none")),
        "twin/recording": str(source.episode.path),
        "twin/reward": source.reward[1],
        "twin/meta": json.dumps({k: v for k, v in meta.items() if k != "fields"}),
    }


def write_lerobot(sources: Sequence[Source], root: Path, file_rows: int | None = None) -> dict[str, Any]:
    """Writes ``sources`` as a LeRobot v3.0 dataset into the (new, empty) folder ``root``;
    returns its info.json. The training episodes come first, then a session's validation
    ones (``splits`` in info.json).

    Args:
        sources: The recordings (:func:`twin.export.source.collect_sources`).
        root: The dataset's folder.
        file_rows: Most frames per data file, whole episodes each (an episode longer
            than that has a file of its own); default those of ``data_files_size_in_mb``.

    Raises:
        RecordingError: If the recordings differ in their series or their rate is not an
            integer number of frames per second.
    """
    sources = [s for s in sources if s.split == "train"] + [s for s in sources if s.split == "validation"]
    check_same_series(sources)
    fps = fps_of(sources[0])
    feats = features(sources[0])
    tasks = list(dict.fromkeys(s.task() for s in sources))
    row_bytes = sum(np.dtype(ft["dtype"]).itemsize * ft["shape"][0] for ft in feats.values())
    rows_per_file = file_rows or max(1, DATA_FILE_SIZE_IN_MB * 2**20 // row_bytes)

    episode_rows: list[dict[str, Any]] = []
    all_stats: dict[str, list[np.ndarray]] = {name: [] for name in feats}
    chunk, file, rows_in_file, start = 0, 0, 0, 0
    writer: pq.ParquetWriter | None = None
    try:
        for episode_index, source in enumerate(sources):
            frames = frame_columns(source, feats, episode_index, start, tasks.index(source.task()), fps)
            n = len(frames["index"])
            if writer is not None and rows_in_file + n > rows_per_file:
                writer.close()
                writer, rows_in_file = None, 0
                chunk, file = (chunk + 1, 0) if file == CHUNKS_SIZE - 1 else (chunk, file + 1)
            table = frame_table(frames, feats)
            if writer is None:
                path = root / DATA_PATH.format(chunk_index=chunk, file_index=file)
                path.parent.mkdir(parents=True, exist_ok=True)
                writer = pq.ParquetWriter(path, table.schema, compression="snappy")
            writer.write_table(table)  # one row group per episode, as lerobot writes
            row = {
                "episode_index": episode_index, "tasks": [source.task()], "length": n,
                "data/chunk_index": chunk, "data/file_index": file,
                "dataset_from_index": start, "dataset_to_index": start + n,
                "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                **_meta_columns(source),
            }
            for name, values in frames.items():
                all_stats[name].append(values)
                for key, value in feature_stats(values).items():
                    row[f"stats/{name}/{key}"] = value.tolist()
            episode_rows.append(row)
            rows_in_file += n
            start += n
    finally:
        if writer is not None:
            writer.close()

    episodes = pa.Table.from_pylist(episode_rows)
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(episodes, path)
    pq.write_table(_tasks_table(tasks), root / "meta" / "tasks.parquet")
    stats = {name: _json_stats(feature_stats(np.concatenate(parts))) for name, parts in all_stats.items()}
    (root / "meta" / "stats.json").write_text(json.dumps(stats, indent=1))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "fps": fps,
        "features": feats,
        "total_episodes": len(sources),
        "total_frames": start,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILE_SIZE_IN_MB,
        "data_path": DATA_PATH,
        "video_path": None,
        "robot_type": ROBOT_TYPE,
        "splits": _splits(sources),
    }
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    twin_meta = {
        "followed": "huggingface/lerobot@7427f31801f944f5ec9ce53cda02862ce7d1638b src/lerobot/datasets/utils.py",
        "units": {
            "observation.state": {name: dict(zip(("unit", "frame"), unit_and_frame(sources[0].episode, name))) for name in STATE_SERIES},
            "action": dict(zip(("unit", "frame"), unit_and_frame(sources[0].episode, ACTION_SERIES))),
            **{f"observation.{name}": dict(zip(("unit", "frame"), unit_and_frame(sources[0].episode, name))) for name in _extra_series(sources[0])},
            "timestamp": {"unit": "s", "frame": "-"},
        },
        "episodes": [{"recording": str(s.episode.path), "split": s.split, "meta": s.meta} for s in sources],
    }
    (root / "meta" / "twin.json").write_text(json.dumps(twin_meta, indent=1))
    return info

