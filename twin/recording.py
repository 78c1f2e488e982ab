"""Episode recordings: one self-describing ``.npz`` file per episode.

A recording holds equal-length time series (one row per control step) plus a ``meta``
entry: a JSON string (a 0-d unicode array, so ``numpy.load(path)`` reads it without
pickle) that names every series with its unit, frame and columns. Files are written to a
temporary name in the same folder and renamed into place, so a crash never leaves a
half-written file under the final name. A recording folder (:func:`open_recording_folder`)
numbers its episodes on after the highest one there and never replaces one; every
recording names the run (one command) that wrote it in ``meta["run"]``
(docs/recordings.md).

Reading a recording needs numpy alone::

    data = np.load("episode_0000.npz")
    meta = json.loads(str(data["meta"]))
    data["ball_position"]  # (N, 2) [m] in the board frame
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import re
import secrets
import time
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from robots.mico.limits import JOINT_NAMES
from twin.errors import OutputWriteError, RecordingError
from twin.inputs import MiB, check_input_file, check_input_folder, check_npz_members, path_kind
from twin.outputs import check_writable_folder, write_failures

if TYPE_CHECKING:
    from dm_control.rl import control

# An extra series' description: its unit (a scalar), or (unit, frame, column names).
SeriesSpec = str | tuple[str, str, tuple[str, ...]]

FORMAT = "mico-board-twin/episode"
# Goes up when an entry changes meaning, so an older reader refuses what it would misread;
# 2: ``stopped`` is the person's "done" only, a pause or a re-record has its own flag.
VERSION = 2
TEMP_SUFFIX = ".npz.tmp"
# Larger files are refused before reading: a 24 h teleop session is about 0.5 GiB.
MAX_RECORDING_BYTES = 2048 * MiB
# What a recording's members may inflate to together, checked from the zip directory
# before any is read (a zip bomb is small on disk): 24 h at 25 Hz inflate to about 1 GiB.
MAX_INFLATED_BYTES = 2048 * MiB
# Rows of a series (about 110 h at 25 Hz) and columns (qpos has 20).
MAX_ROWS = 10_000_000
MAX_COLUMNS = 1024
# Members: the meta header and the series (13 of a twin run, 19 of a hardware run).
MAX_MEMBERS = 64
# The meta header's text (numpy stores 4 bytes a character).
MAX_META_BYTES = 16 * MiB
# No quantity a recording holds (positions [m], angles [rad], times [s]) is this large:
# a larger value is a damaged or tampered file, not a measurement.
MAX_MAGNITUDE = 1e6
# Series the twin computes itself: finite in every row, or the file is damaged.
FINITE_SERIES = ("t", "ball_position", "ball_velocity", "board_angles", "joint_positions", "qpos", "mocap_pose")
# Zip headers and the JSON meta on top of the rows, in a reservation (RecordingFolder.reserve).
_RESERVE_SLACK = 256 * 1024
_EPISODE_NAME = re.compile(r"episode_(\d{4,})\.npz")
# .episode_NNNN.PID.HEX.npz.tmp; older versions wrote .episode_NNNN.RANDOM.npz.tmp (no pid).
_TEMP_NAME = re.compile(r"\.episode_\d{4,}\.(?:(?P<pid>\d+)\.[0-9a-f]+|[^.]+)\.npz\.tmp")

# name -> (unit, frame, column names). Extra series may be added by callers.
STANDARD_FIELDS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "t": ("s", "-", ("t",)),
    "ball_position": ("m", "board", ("x", "y")),
    "ball_velocity": ("m/s", "board", ("vx", "vy")),
    "board_angles": ("rad", "world", ("roll", "pitch")),
    "joint_positions": ("rad", "joint", JOINT_NAMES),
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

    def row_bytes(self) -> int:
        """The size of one row of all series [bytes], uncompressed: the latest row's, or
        before the first row the described columns' as float64."""
        if any(self._rows.values()):
            return sum(rows[-1].nbytes for rows in self._rows.values() if rows)
        return 8 * sum(len(columns) for _, _, columns in self.fields.values())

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


def _header(
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Any],
    fields: Mapping[str, tuple[str, str, tuple[str, ...]]],
) -> dict[str, Any]:
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise RecordingError(f"Series of unequal length cannot be recorded: {lengths}.")
    return {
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


def _temp_name(directory: Path, stem: str) -> Path:
    return directory / f".{stem}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}"


def _write_temp(
    directory: Path, stem: str, arrays: Mapping[str, np.ndarray], header: dict, reserved: Path | None = None
) -> Path:
    """Writes the file under a hidden temporary name (``.STEM.PID.HEX.npz.tmp``) in
    ``directory``, created with the umask's permissions, or into the ``reserved`` one
    (:meth:`RecordingFolder.reserve`); returns that name.

    Raises:
        OutputWriteError: If the disk is full (or a file-size limit is hit); the
            temporary file is removed.
    """
    tmp = reserved or _temp_name(directory, stem)
    try:
        with write_failures(directory / f"{stem}.npz", "Recording"):
            if reserved is None:
                fh = os.fdopen(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666), "wb")
            else:
                fh = open(tmp, "r+b")  # writes into the space set aside, then cuts the rest
            with fh:
                np.savez_compressed(fh, meta=np.array(json.dumps(header)), **dict(arrays))
                fh.truncate()
                fh.flush()
                os.fsync(fh.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_episode(
    path: str | os.PathLike[str],
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Any],
    fields: Mapping[str, tuple[str, str, tuple[str, ...]]] = STANDARD_FIELDS,
) -> Path:
    """Writes one episode atomically to ``path`` (temporary file, then rename); a file
    already there is replaced. Folders of episodes use :class:`RecordingFolder`, which
    never replaces one."""
    path = Path(path)
    with write_failures(path, "Recording"):
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _write_temp(path.parent, path.stem, arrays, _header(arrays, meta, fields))
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _writer_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # OverflowError: no pid is that large
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def remove_stale_temps(directory: str | os.PathLike[str]) -> list[Path]:
    """Removes this project's temporary episode files (``.episode_NNNN.*.npz.tmp``) that no
    live process is writing, e.g. left by a SIGKILL mid-write; returns those removed."""
    removed = []
    for tmp in Path(directory).glob(f".episode_*{TEMP_SUFFIX}"):
        match = _TEMP_NAME.fullmatch(tmp.name)
        if match is None:
            continue
        pid = match.group("pid")
        if pid is not None and _writer_alive(int(pid)):
            continue
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
            removed.append(tmp)
    return removed


def new_run_id() -> str:
    """A name for one command's recordings: its start time and a random tag."""
    return f"{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(3)}"


class RecordingFolder:
    """A folder of episode recordings that never loses one.

    Opening it (:func:`open_recording_folder`) creates the folder, proves it writable and
    removes stale temporary files. Each :meth:`save` writes the next
    ``episode_NNNN.npz`` after the highest one there, never replacing a file (a second
    writer in the same folder takes the next free number), and stamps the recording's
    meta with :attr:`run`, the id shared by every episode this folder object saves.

    Attributes:
        path: The folder.
        run: The run id written to each recording's ``meta["run"]``.
        removed: Stale temporary files removed on opening.
    """

    def __init__(self, path: str | os.PathLike[str], run: str | None = None) -> None:
        self.path = check_writable_folder(path, what="Recording folder")
        self.run = run or new_run_id()
        self.removed = remove_stale_temps(self.path)
        self._reserved: Path | None = None

    def reserve_episode(self, recorder: EpisodeRecorder, rows: float) -> None:
        """:meth:`reserve` of ``rows`` rows like ``recorder``'s latest, uncompressed (a
        compressed file is never much larger), with room for the header."""
        if math.isfinite(rows):
            self.reserve(recorder.row_bytes() * int(rows) + len(json.dumps(recorder.meta)) + _RESERVE_SLACK)

    def reserve(self, nbytes: int) -> None:
        """Sets aside ``nbytes`` [bytes] of the folder's disk for the next :meth:`save`,
        which writes into it: a full disk is found before an episode starts, not after
        it ran (a teleop session would be lost).

        Raises:
            OutputWriteError: If the disk lacks the space (nothing is left behind).
        """
        self.release()
        tmp = _temp_name(self.path, Path(episode_filename(self.next_index())).stem)
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            try:
                os.posix_fallocate(fd, 0, max(1, int(nbytes)))
            finally:
                os.close(fd)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputWriteError(
                f"Recording folder {str(self.path)!r} has no room for the next episode "
                f"({nbytes / MiB:.1f} MiB): {exc.strerror or exc}; nothing was recorded "
                "(free some space or choose another folder)."
            ) from exc
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._reserved = tmp

    def release(self) -> None:
        """Gives back space :meth:`reserve` set aside and no save used."""
        if self._reserved is not None:
            self._reserved.unlink(missing_ok=True)
            self._reserved = None

    def next_index(self) -> int:
        """The number after the highest ``episode_NNNN.npz`` in the folder (0 if none)."""
        indices = [
            int(m.group(1)) for p in self.path.glob("episode_*.npz")
            if (m := _EPISODE_NAME.fullmatch(p.name))
        ]
        return max(indices, default=-1) + 1

    def save(self, recorder: EpisodeRecorder) -> Path:
        """Writes ``recorder``'s episode as the folder's next episode; returns its path."""
        recorder.meta["run"] = self.run
        arrays = recorder.arrays()
        index = self.next_index()
        reserved, self._reserved = self._reserved, None
        tmp = _write_temp(
            self.path, Path(episode_filename(index)).stem, arrays,
            _header(arrays, recorder.meta, recorder.fields), reserved,
        )
        try:
            return self._link(tmp, index)
        finally:
            tmp.unlink(missing_ok=True)

    def move_in(self, recording: str | os.PathLike[str]) -> Path:
        """Moves the file ``recording`` (of another folder on the same file system) in as
        the folder's next episode, never replacing one; returns its new path."""
        recording = Path(recording)
        path = self._link(recording, self.next_index())
        recording.unlink(missing_ok=True)
        return path

    def _link(self, source: Path, index: int) -> Path:
        """Gives ``source`` the first free name ``episode_NNNN.npz`` from ``index`` on."""
        while True:
            path = self.path / episode_filename(index)
            try:
                os.link(source, path)  # fails if the name is taken: never replaces
                return path
            except FileExistsError:
                index += 1
            except OSError:  # a file system without hard links
                if path.exists():
                    index += 1
                    continue
                with write_failures(path, "Recording"):
                    os.replace(source, path)
                return path


def open_recording_folder(directory: str | os.PathLike[str] | None) -> RecordingFolder | None:
    """The recording folder every recording command opens before its first step (None
    for None): created, proved writable, stale temporary files removed.

    Raises:
        OutputPathError: If ``directory`` is a file, under a file, or not writable.
    """
    return None if directory is None else RecordingFolder(directory)


def save_recording(recorder: EpisodeRecorder, target: RecordingFolder | str | os.PathLike[str]) -> Path:
    """Saves ``recorder`` as the next episode of a :class:`RecordingFolder`, or to a file path."""
    if isinstance(target, RecordingFolder):
        return target.save(recorder)
    return recorder.save(target)


def record_row(
    recorder: EpisodeRecorder, env: control.Environment, observation, **measured: object
) -> None:
    """Appends one step of ``env`` to ``recorder``; ``measured`` series replace the twin's own
    (the hardware run records the arm's measured joints) or add extra ones."""
    task, physics = env.task, env.physics
    d = physics.data.ptr
    row = dict(
        t=d.time,
        ball_position=observation["ball_position"],
        ball_velocity=observation["ball_velocity"],
        board_angles=observation["board_angles"],
        joint_positions=physics.joint_positions(),
        action=task.action,
        human_action=task.human_action,
        grip_force=observation["grip_force"],
        robot_target=task.robot_target,
        human_target=task.human_target,
        joint_targets=task.joint_targets,
        qpos=d.qpos,
        mocap_pose=np.concatenate([d.mocap_pos[0], d.mocap_quat[0]]),
    )
    row.update(measured)
    recorder.append(**row)


def new_recorder(env: control.Environment, meta: dict) -> EpisodeRecorder:
    """A recorder whose header describes this environment's series."""
    info = env.task.info
    recorder = EpisodeRecorder(
        meta={
            "board": info.name,
            "control_timestep": env.control_timestep(),
            "board_extent": info.ball_extent.tolist(),
            "plate_extent": info.plate_extent.tolist(),
            "ball_start": info.p_board_ball_start[:2].tolist(),
            "rate_limit": env.task.rate_limit,
            "max_tilt": env.task.max_tilt,
            **meta,
        }
    )
    recorder.describe("robot_target", "rad", "world", ("roll", "pitch"))
    recorder.describe("human_target", "rad", "world", ("roll", "pitch"))
    recorder.describe("joint_targets", "rad", "joint", JOINT_NAMES)
    model = env.physics.model.ptr
    recorder.describe("qpos", "mixed", "mujoco", tuple(f"qpos_{i}" for i in range(model.nq)))
    recorder.describe("mocap_pose", "m, quat", "world", ("x", "y", "z", "qw", "qx", "qy", "qz"))
    return recorder


class EpisodeRecording:
    """A step observer that records an episode of ``env`` and saves it when it ends.

    Every recording loop uses it: :func:`twin.run.run_episode`, the sessions' gym
    episodes (:class:`learning.study.session.EpisodeLog`), realtime teleoperation and the
    hardware episode (:func:`twin.hardware.episode.run_hardware_episode`). Its
    :meth:`on_reset` starts a new recording (:meth:`start`) with the state at reset as
    its first row, each :meth:`on_step` adds the step's row (:func:`record_row`, the
    observation the policy saw), and :meth:`end` stamps how the episode ended and saves
    it, also when the loop was interrupted. A loop that measures its rows itself (the
    hardware episode) calls :meth:`start` and :meth:`record_step` instead.

    Args:
        env: An environment from :func:`twin.load`.
        target: Where :meth:`end` saves: the next episode of a :class:`RecordingFolder`,
            a file path, or None to keep the episode in memory only (:attr:`recorder`).
        meta: Extra meta entries of every recording.
        series: Extra series of every row: name to unit for a scalar (the hardware run's
            gaps), or to (unit, frame, column names) for a vector (the arm's torques).
        measured: Returns the latest step's values of ``series`` for :meth:`on_reset` and
            :meth:`on_step` (a session's environment on the arm measures them).
    """

    def __init__(
        self,
        env: control.Environment,
        target: RecordingFolder | str | os.PathLike[str] | None = None,
        meta: Mapping[str, Any] | None = None,
        series: Mapping[str, SeriesSpec] | None = None,
        measured: Callable[[], Mapping[str, Any]] | None = None,
    ) -> None:
        self.env = env
        self.target = target
        self.meta = dict(meta or {})
        self.series = dict(series or {})
        self.measured = measured or dict
        self.recorder: EpisodeRecorder | None = None
        self.steps_run = 0

    def start(self) -> None:
        """Begins a new, empty recording."""
        self.recorder = new_recorder(self.env, dict(self.meta))
        for name, spec in self.series.items():
            self.recorder.describe(name, *((spec, "-", (name,)) if isinstance(spec, str) else spec))
        self.steps_run = 0

    def on_reset(self, physics: Any) -> None:
        self.start()
        self.append(**self.measured())

    def on_step(self, physics: Any) -> None:
        self.steps_run += 1
        self.append(**self.measured())

    def record_step(self, observation: Mapping[str, Any], **measured: Any) -> None:
        """Adds one step's row from an observation the loop measured itself."""
        self.steps_run += 1
        record_row(self.recorder, self.env, observation, **measured)

    def reserve(self) -> None:
        """Sets aside the disk space of a whole episode in the target folder, so that a full
        disk stops a run before the episode, not after it (:meth:`RecordingFolder.reserve_episode`)."""
        if isinstance(self.target, RecordingFolder):
            # dm_control keeps the episode's length private; the first row and the rest.
            self.target.reserve_episode(self.recorder, 1 + getattr(self.env, "_step_limit", float("inf")))

    def append(self, **measured: Any) -> None:
        """Adds the environment's current state; ``measured`` as in :func:`record_row`."""
        record_row(self.recorder, self.env, self.env.task.latest_observation(self.env.physics), **measured)

    def end(self, episode: int, fell: bool | None = None) -> Path | None:
        """Stamps the episode's end (fell; stopped, paused or re-record; steps run, its
        index) into the meta and saves it to :attr:`target`; returns the file's path (None
        without a target, or if the episode was interrupted before it started). ``fell``
        overrides the task's own (the hardware run knows the fall from the world, not from
        its twin)."""
        if self.recorder is None:
            return None
        task = self.env.task
        interruption = task.human.interruption
        self.recorder.meta.update(
            fell=bool(task.fell if fell is None else fell),
            stopped=bool(task.human.wants_to_stop) and interruption is None,
            paused=interruption == "paused", re_record=interruption == "re-record",
            steps_run=self.steps_run, episode=episode,
        )
        return None if self.target is None else save_recording(self.recorder, self.target)

    def close(self) -> None:
        """Nothing to release: :meth:`end` has saved the episode."""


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


def read_episode(path: str | os.PathLike[str], required: Sequence[str] = ()) -> Episode:
    """Reads a recording written by :func:`write_episode`: the one reader of recordings,
    which every command goes through (replay, evl-plot, the viewer's HUD, the sessions).

    Before anything is inflated, the file and each member's declared shape, dtype and size
    are checked against :data:`MAX_RECORDING_BYTES`, :data:`MAX_MEMBERS`,
    :data:`MAX_ROWS`, :data:`MAX_COLUMNS` and :data:`MAX_INFLATED_BYTES`; then the format,
    one row per step in every series, the columns the header (and
    :data:`STANDARD_FIELDS`) names, finite values of :data:`FINITE_SERIES` within
    :data:`MAX_MAGNITUDE`, a time that never runs backwards and a known board.

    Args:
        required: Series the caller reads (``("t", "ball_position")``); a recording without
            one is refused.

    Raises:
        RecordingError: Naming the file and what is wrong with it.
    """
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"Recording {str(path)!r} is a folder; give an episode_NNNN.npz file in it.")
    hint = "give an episode_NNNN.npz file"
    check_input_file(path, "Recording", MAX_RECORDING_BYTES, hint, RecordingError)
    check_npz_members(
        path, "Recording", max_members=MAX_MEMBERS, max_inflated=MAX_INFLATED_BYTES, max_rows=MAX_ROWS,
        max_columns=MAX_COLUMNS, text_members={"meta": MAX_META_BYTES}, hint=hint, error=RecordingError,
    )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        # zlib.error: a flipped byte inside a compressed member.
        raise RecordingError(f"Recording {str(path)!r} is not a readable .npz file ({exc}).") from exc
    if "meta" not in arrays:
        raise RecordingError(f"Recording {str(path)!r} has no 'meta' entry; not a {FORMAT} file.")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise RecordingError(f"Recording {str(path)!r} has a corrupt 'meta' header ({exc}).") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise RecordingError(f"Recording {str(path)!r} has format {found!r}; expected {FORMAT!r}.")
    _check_version(path, meta)
    lengths = {name: len(a) if a.ndim else 0 for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        common = max(set(lengths.values()), key=list(lengths.values()).count)
        odd = ", ".join(f"{name} {n}" for name, n in lengths.items() if n != common)
        raise RecordingError(
            f"Recording {str(path)!r} has series of unequal length: {odd} rows, the others {common}; "
            "every series must have one row per step."
        )
    _check_counts(path, meta, next(iter(lengths.values()), 0))
    _check_series(path, meta, arrays, required)
    return Episode(path=path, meta=meta, arrays=arrays)


def _declared_columns(path: Path, meta: Mapping[str, Any]) -> dict[str, int]:
    """Columns per series as the header's ``fields`` names them, :data:`STANDARD_FIELDS`
    taking precedence (a header can be edited, the format cannot)."""
    fields = meta.get("fields", {})
    if not isinstance(fields, dict):
        raise RecordingError(
            f"Recording {str(path)!r} has fields {type(fields).__name__} in its meta; expected an object "
            "naming each series' unit, frame and columns."
        )
    columns = {
        name: len(entry["columns"]) for name, entry in fields.items()
        if isinstance(entry, dict) and isinstance(entry.get("columns"), list)
    }
    columns.update({name: len(c) for name, (_, _, c) in STANDARD_FIELDS.items()})
    return columns


def _check_series(path: Path, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray], required: Sequence[str]) -> None:
    """The series' columns, values and time, and the board, as every reader expects them."""
    where = f"Recording {str(path)!r}"
    missing = [name for name in required if name not in arrays]
    if missing:
        raise RecordingError(
            f"{where} has no series {', '.join(missing)}; this needs {', '.join(required)}. "
            f"It holds: {', '.join(sorted(arrays)) or 'none'}."
        )
    declared = _declared_columns(path, meta)
    for name, a in arrays.items():
        found = 1 if a.ndim == 1 else a.shape[1]
        if name in declared and found != declared[name]:
            raise RecordingError(
                f"{where} has {name} of shape {a.shape}; its {declared[name]} columns need "
                f"(N, {declared[name]})."
            )
    for name in FINITE_SERIES:
        a = arrays.get(name)
        if a is None or not a.size:
            continue
        flat = a.reshape(len(a), -1)
        bad = ~np.isfinite(flat) | (np.abs(flat) > MAX_MAGNITUDE)
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size:
            value = float(flat[rows[0]][bad[rows[0]]][0])
            raise RecordingError(
                f"{where} has {name} {value!r} in row {rows[0]} ({rows.size} of {len(a)} rows like it); "
                f"every value of {name} is finite and at most {MAX_MAGNITUDE:g} in size."
            )
    t = arrays.get("t")
    if t is not None and t.size > 1:
        back = np.flatnonzero(np.diff(t.reshape(len(t), -1)[:, 0]) < 0)
        if back.size:
            raise RecordingError(
                f"{where} has t running backwards at row {int(back[0]) + 1} ({back.size} times); "
                "each row is a later step."
            )
    board = meta.get("board")
    if board is not None:
        from twin.scene import BOARDS

        if board not in BOARDS:
            raise RecordingError(f"{where} has board {board!r} in its meta; valid boards: {', '.join(BOARDS)}.")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_version(path: Path, meta: Mapping[str, Any]) -> None:
    version = meta.get("version")
    if not (_is_int(version) and 1 <= version <= VERSION):
        newer = " (written by a newer twin)" if _is_int(version) and version > VERSION else ""
        raise RecordingError(
            f"Recording {str(path)!r} has meta version {version!r}{newer}; this twin reads version 1..{VERSION}."
        )


def _check_counts(path: Path, meta: Mapping[str, Any], rows: int) -> None:
    """The header's numbers that readers use: of the right type and agreeing with the rows."""
    where = f"Recording {str(path)!r}"
    dt = meta.get("control_timestep", 1.0)
    if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and np.isfinite(dt) and dt > 0):
        raise RecordingError(f"{where} has control_timestep {dt!r} in its meta; expected a number of seconds > 0.")
    steps = meta.get("steps", rows)
    if not (_is_int(steps) and steps == rows):
        raise RecordingError(f"{where} has meta steps {steps!r} but {rows} rows; expected the two to agree.")
    steps_run = meta.get("steps_run", 0)
    if not (_is_int(steps_run) and 0 <= steps_run <= rows):
        raise RecordingError(
            f"{where} has steps_run {steps_run!r} in its meta; expected an integer in 0..{rows} (its rows)."
        )


def one_run(episodes: Sequence[Episode], run: str | None = None) -> list[Episode]:
    """The episodes of one run (``meta["run"]``): all of them if they are one run, else those
    of ``run``.

    Raises:
        RecordingError: If they are several runs and ``run`` is None, or ``run`` is not one
            of them; the message lists the runs with their episode files.
    """
    runs: dict[str, list[Episode]] = {}
    for episode in episodes:
        runs.setdefault(str(episode.meta.get("run", "none")), []).append(episode)
    if run is None and len(runs) <= 1:
        return list(episodes)
    if run in runs:
        return runs[run]
    listed = "; ".join(
        f"{name} ({len(eps)} episodes, {eps[0].path.name}..{eps[-1].path.name})" for name, eps in runs.items()
    )
    folder = str(episodes[0].path.parent)
    if run is None:
        raise RecordingError(
            f"Recording folder {folder!r} holds {len(runs)} runs: {listed}. Choose one (twin evl-plot --run RUN)."
        )
    raise RecordingError(f"Recording folder {folder!r} has no run {run!r}. Its runs: {listed}.")


def episode_paths(directory: str | os.PathLike[str]) -> list[Path]:
    """The episode files in a recording folder, in episode order."""
    directory = Path(directory)
    if path_kind(directory)[0] == "a regular file":
        raise RecordingError(f"Recording folder {str(directory)!r} is a file; give the folder of episode_*.npz files.")
    check_input_folder(directory, "Recording folder", "give the folder of episode_*.npz files", RecordingError)
    paths = sorted(
        (p for p in directory.glob("episode_*.npz") if _EPISODE_NAME.fullmatch(p.name)),
        key=lambda p: int(_EPISODE_NAME.fullmatch(p.name).group(1)),
    )
    if not paths:
        raise RecordingError(f"Recording folder {str(directory)!r} holds no episode_*.npz files.")
    return paths


def episode_filename(index: int) -> str:
    """The file name of episode ``index`` inside a recording folder."""
    return f"episode_{index:04d}.npz"
