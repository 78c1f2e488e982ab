"""The recordings an export takes: episode files, recording folders and session folders.

Every path on the command line is one of

- an ``episode_NNNN.npz`` file (any recording: ``twin run``, ``twin teleop``, the
  hardware run);
- a recording folder (``twin run --record DIR``): its episodes in order;
- a session folder (``twin train --out DIR``): its ``recordings/`` (split ``train``) then
  its ``validation/`` (split ``validation``). Those two folders, or an episode in them,
  given on their own are known as the session's too (their split, its reward maps);
- a study folder (``twin experiment --out DIR``) or a part of it (``DIR/sessions/open``):
  every session below it, in path order, the set-aside ``subject_NN.unfinished-N`` left out.

A session's discarded training episodes (a pause, a re-record, input lost: the ``discarded``
rows of its ``session.json``, or of ``progress.json`` while it runs) are left out of a
folder's recordings unless ``include_discarded``; the learner never learned from them.
Each is read with :func:`twin.recording.read_episode`, so a recording of another version,
a corrupt one or a ragged one is refused with its own line before anything is written.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from twin.errors import RecordingError
from twin.recording import Episode, episode_paths, read_episode

# A session folder's recordings, by split, in the order a dataset lists them.
SESSION_SPLITS: tuple[tuple[str, str], ...] = (("recordings", "train"), ("validation", "validation"))


@dataclasses.dataclass(frozen=True)
class Source:
    """One recording to export.

    Attributes:
        episode: The recording, read back and checked.
        split: ``train`` or ``validation`` (a session's validation episodes), else ``train``.
        session: The session folder it came from, or None.
    """

    episode: Episode
    split: str = "train"
    session: Path | None = None

    @property
    def meta(self) -> dict[str, Any]:
        return self.episode.meta

    @property
    def method(self) -> str:
        """How the robot acted: a session's learning method, else the run's robot policy."""
        return str(self.meta.get("method", self.meta.get("robot", "unknown")))

    @property
    def backend(self) -> str:
        """``sim``, or the arm the hardware run drove (``can``, ``kinova``)."""
        return str(self.meta.get("backend", "sim"))

    @functools.cached_property
    def reward(self) -> tuple[np.ndarray, str]:
        """The reward of each row [1] and where it comes from, worked out once (:func:`_rewards`)."""
        return _rewards(self)

    def task(self) -> str:
        """The task in words, as LeRobot keeps it: the board and how the robot acted."""
        teleop = ", the person teleoperating" if self.meta.get("teleop") else ""
        return (
            f"Keep the ball on the {self.meta.get('board', 'unknown')} board together with a person"
            f"{teleop}; robot {self.method}"
        )


def _of_session(folder: Path) -> tuple[str, Path | None]:
    """(split, session folder) of a folder of episodes: a session's ``recordings/`` or
    ``validation/`` (beside its ``reward_maps/``), else ("train", None)."""
    for sub, split in SESSION_SPLITS:
        if folder.name == sub and (folder.parent / "reward_maps").is_dir():
            return split, folder.parent
    return "train", None


def _read(path: Path) -> Source:
    episode = read_episode(path)
    if len(episode["t"]) == 0:
        raise RecordingError(f"Recording {str(path)!r} has no rows (an episode stopped before its reset); leave it out.")
    return Source(episode, *_of_session(path.resolve().parent))


def _session_folders(folder: Path) -> list[Path]:
    """The finished-or-running session folders below ``folder`` (a study's
    ``sessions/BOARD/METHOD/subject_NN``), in path order; the copies a resumed study set
    aside (``subject_NN.unfinished-N``) are left out, as the study's results leave them out."""
    return sorted(
        maps.parent for maps in folder.rglob("reward_maps")
        if (maps.parent / "recordings").is_dir() and ".unfinished-" not in str(maps.parent.relative_to(folder))
    )


def discarded_recordings(session: Path) -> set[Path]:
    """The recordings a session folder lists as discarded (resolved paths); none for a
    folder without ``session.json`` or ``progress.json``.

    Raises:
        RecordingError: If that file is not a session's JSON.
    """
    for name in ("session.json", "progress.json"):
        path = session / name
        if path.is_file():
            try:
                rows = json.loads(path.read_text(encoding="utf-8")).get("discarded", [])
                return {(session / row["recording"]).resolve() for row in rows}
            except (ValueError, AttributeError, TypeError, KeyError) as exc:
                raise RecordingError(
                    f"Session file {str(path)!r} is not a session's JSON ({type(exc).__name__}: {exc}); "
                    "give the session folder twin train --out wrote."
                ) from exc
    return set()


def _folder_sources(folder: Path, include_discarded: bool) -> list[Source]:
    subs = [folder / sub for sub, _ in SESSION_SPLITS if (folder / sub).is_dir()]
    if not subs and not any(folder.glob("episode_*.npz")):
        subs = [s / sub for s in _session_folders(folder) for sub, _ in SESSION_SPLITS if (s / sub).is_dir()]
    subs = [sub for sub in subs if any(sub.glob("episode_*.npz"))] or subs or [folder]
    paths = [path for sub in subs for path in episode_paths(sub)]
    if not include_discarded:
        left_out: set[Path] = set()
        for session in {sub.parent for sub in subs if _of_session(sub)[1] is not None}:
            left_out |= discarded_recordings(session)
        paths = [path for path in paths if path.resolve() not in left_out]
    return [_read(path) for path in paths]


def collect_sources(paths: Sequence[str | os.PathLike[str]], include_discarded: bool = False) -> list[Source]:
    """The recordings ``paths`` name, in the order given (see the module's docstring).

    Raises:
        RecordingError: If a path is missing, an empty folder, or a recording that
            :func:`~twin.recording.read_episode` refuses; if the recordings are of several
            boards (one export is one board's task) or several control rates.
    """
    if not paths:
        raise RecordingError("No recordings to export; give episode_NNNN.npz files, recording folders or session folders.")
    sources: list[Source] = []
    for path in map(Path, paths):
        if path.is_dir():
            sources += _folder_sources(path, include_discarded)
        elif path.exists():
            sources.append(_read(path))
        else:
            raise RecordingError(
                f"Recording {str(path)!r} does not exist; give episode_NNNN.npz files, recording folders or session folders."
            )
    _check_one_value(sources, "board", "one export is one board's task: export each board on its own")
    _check_one_value(sources, "control_timestep", "one export has one frame rate: export each rate on its own")
    return sources


def _check_one_value(sources: Sequence[Source], key: str, why: str) -> None:
    found: dict[str, list[str]] = {}
    for source in sources:
        found.setdefault(repr(source.meta.get(key)), []).append(str(source.episode.path))
    if len(found) > 1:
        listed = "; ".join(
            f"{value} ({len(names)} episode{'s' * (len(names) != 1)}, e.g. {names[0]!r})" for value, names in found.items()
        )
        raise RecordingError(f"The recordings are of {len(found)} values of {key}: {listed}; {why}.")


def columns(episode: Episode, name: str) -> tuple[str, ...]:
    """The column names of series ``name`` as the recording's meta gives them."""
    described = episode.meta.get("fields", {}).get(name, {}).get("columns")
    width = int(np.prod(episode[name].shape[1:], dtype=int))
    if described and len(described) == width:
        return tuple(str(c) for c in described)
    return (name,) if width == 1 and episode[name].ndim == 1 else tuple(f"{name}_{i}" for i in range(width))


def unit_and_frame(episode: Episode, name: str) -> tuple[str, str]:
    """The unit and frame of series ``name`` as the recording's meta gives them (``-`` if none)."""
    field = episode.meta.get("fields", {}).get(name, {})
    return str(field.get("unit", "-")), str(field.get("frame", "-"))


def _rewards(source: Source) -> tuple[np.ndarray, str]:
    """The reward of each row [1] and where it comes from.

    A session's training episode ``i`` learned from the latest reward map saved before it
    (``reward_maps/map_i``; the ``fixed`` method's one map, ``map_0000``): its reward is
    that map's value at the ball. Any other recording, a session's validation episode too
    (played in the twin without a map), has the twin's own reward, 1 while the ball is on
    the board and 0 on the row it fell.
    """
    episode = source.episode
    if source.session is not None and source.split == "train":
        index = int(episode.meta.get("episode", 0))
        maps = sorted(
            (int(p.stem.split("_")[1]), p) for p in (source.session / "reward_maps").glob("map_*.npz")
            if p.stem.split("_")[1].isdigit() and int(p.stem.split("_")[1]) <= index
        )
        if maps:
            from twin.viewer.overlays import load_reward_map, reward_at

            chosen = maps[-1][1]
            values, extent = load_reward_map(str(chosen))
            reward = np.array([reward_at(values, extent, p) for p in episode["ball_position"]])
            return reward, f"reward map {chosen.relative_to(source.session)} at the ball"
    reward = np.ones(len(episode["t"]))
    if episode.meta.get("fell"):
        reward[-1] = 0.0
    return reward, "the twin's own: 1 while the ball is on the board, 0 on the row it fell"
