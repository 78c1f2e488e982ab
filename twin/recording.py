"""Episode recordings: one self-describing ``.npz`` file per episode.

A recording holds equal-length time series (one row per control step) plus a ``meta``
entry: a JSON string (a 0-d unicode array, so ``numpy.load(path)`` reads it without
pickle) that names every series with its unit, frame and columns. Files are written to a
temporary name in the same folder and renamed into place, so a crash never leaves a
half-written file under the final name.

Reading a recording needs numpy alone::

    data = np.load("episode_0000.npz")
    meta = json.loads(str(data["meta"]))
    data["ball_position"]  # (N, 2) [m] in the board frame
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from twin.errors import RecordingError

FORMAT = "mico-board-twin/episode"
VERSION = 1

# name -> (unit, frame, column names). Extra series may be added by callers.
STANDARD_FIELDS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "t": ("s", "-", ("t",)),
    "ball_position": ("m", "board", ("x", "y")),
    "ball_velocity": ("m/s", "board", ("vx", "vy")),
    "board_angles": ("rad", "world", ("roll", "pitch")),
    "joint_positions": ("rad", "joint", tuple(f"joint_{i}" for i in range(1, 7))),
    "action": ("1", "-", ("roll_rate", "pitch_rate")),
    "human_action": ("1", "-", ("roll_rate", "pitch_rate")),
    "grip_force": ("N", "robot_grip_site", ("fx", "fy", "fz")),
}


@dataclasses.dataclass
class EpisodeRecorder:
    """Collects one episode's series step by step.

    Args:
        meta: Free-form description of the episode (board, seed, human, ...).
        fields: Per-series description; defaults to :data:`STANDARD_FIELDS`.
    """

    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    fields: dict[str, tuple[str, str, tuple[str, ...]]] = dataclasses.field(
        default_factory=lambda: dict(STANDARD_FIELDS)
    )
    _rows: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=dict)

    def append(self, **series: Any) -> None:
        """Adds one row to each named series (all series must get a row each step)."""
        for name, value in series.items():
            # A copy: callers pass live buffers such as MjData.qpos.
            self._rows.setdefault(name, []).append(np.array(value, dtype=float))

    def describe(self, name: str, unit: str, frame: str, columns: tuple[str, ...]) -> None:
        """Declares an extra series, so the file stays self-describing."""
        self.fields[name] = (unit, frame, tuple(columns))

    def __len__(self) -> int:
        """Complete rows: a run interrupted while appending leaves some series a row ahead."""
        return min((len(rows) for rows in self._rows.values()), default=0)

    def arrays(self) -> dict[str, np.ndarray]:
        """The complete rows collected so far, each series stacked to ``(N, ...)``."""
        n = len(self)
        return {
            name: np.stack(rows[:n]) if n else np.zeros((0,)) for name, rows in self._rows.items()
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes the episode atomically to ``path``; returns the final path."""
        return write_episode(path, self.arrays(), self.meta, self.fields)


def write_episode(
    path: str | os.PathLike[str],
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Any],
    fields: Mapping[str, tuple[str, str, tuple[str, ...]]] = STANDARD_FIELDS,
) -> Path:
    """Writes one episode atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise RecordingError(f"Series of unequal length cannot be recorded: {lengths}.")
    header = {
        "format": FORMAT,
        "version": VERSION,
        "steps": next(iter(lengths.values()), 0),
        **dict(meta),
        "fields": {
            name: {"unit": u, "frame": f, "columns": list(c)}
            for name, (u, f, c) in fields.items()
            if name in arrays
        },
    }
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".npz.tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(header)), **dict(arrays))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


@dataclasses.dataclass(frozen=True)
class Episode:
    """A recording read back: its series and its meta header."""

    path: Path
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise RecordingError(
                f"{self.path} has no series {name!r}. Available: {', '.join(sorted(self.arrays))}."
            ) from None


def read_episode(path: str | os.PathLike[str]) -> Episode:
    """Reads a recording written by :func:`write_episode`, checking its format."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"Recording {str(path)!r} does not exist.")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RecordingError(f"Recording {str(path)!r} is not a readable .npz file ({exc}).") from exc
    if "meta" not in arrays:
        raise RecordingError(f"Recording {str(path)!r} has no 'meta' entry; not a {FORMAT} file.")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except json.JSONDecodeError as exc:
        raise RecordingError(f"Recording {str(path)!r} has a corrupt 'meta' header ({exc}).") from exc
    if meta.get("format") != FORMAT:
        raise RecordingError(
            f"Recording {str(path)!r} has format {meta.get('format')!r}; expected {FORMAT!r}."
        )
    return Episode(path=path, meta=meta, arrays=arrays)


def episode_paths(directory: str | os.PathLike[str]) -> list[Path]:
    """The episode files in a recording folder, in episode order."""
    directory = Path(directory)
    if not directory.is_dir():
        raise RecordingError(f"Recording folder {str(directory)!r} does not exist.")
    paths = sorted(directory.glob("episode_*.npz"))
    if not paths:
        raise RecordingError(f"Recording folder {str(directory)!r} holds no episode_*.npz files.")
    return paths


def episode_filename(index: int) -> str:
    """The file name of episode ``index`` inside a recording folder."""
    return f"episode_{index:04d}.npz"
