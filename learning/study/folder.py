"""A study's folder holds one configuration, so a second run into it resumes the first.

A study (an experiment, or a sweep of experiments over seeds) writes its configuration
into a marker file (``experiment.json``, ``sweep.json``) before any session starts. A
later run into the same folder compares its configuration with the marker's, field by
field (every field of the configuration, whatever fields it has), and continues the
study if they agree; a session whose folder holds a complete ``session.json`` of the
same session configuration is finished and is not run again::

    check_folder(out, "experiment.json", config_json)   # raises if another study is there
    claim_folder(out, "experiment.json", config_json)   # writes the marker if new
    finished_session(out / "sessions/open/evl/subject_00", session_config)

A session folder that is not finished (interrupted, or its ``session.json`` broken) is
run again from the start in a fresh folder; the old one is kept beside it as
``subject_00.unfinished-N`` (:func:`set_aside`), since its recordings are whole.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from learning.errors import StudyFolderError
from twin.errors import InputFileError
from twin.inputs import MiB, read_input_file
from twin.outputs import LOCK_NAME, write_json_atomic

MARKERS: tuple[str, ...] = ("experiment.json", "sweep.json")
STUDY_FILE = "study.json"  # a participant study's marker (learning.study.participants)
PROGRESS_FILE = "progress.json"  # a live session's, beside its recordings (learning.study.live)
# A marker holds one configuration (a few kB); a session.json a few kB per episode.
MAX_MARKER_BYTES = MiB
MAX_SESSION_BYTES = 64 * MiB


def as_json(config: Any) -> Any:
    """A dataclass (or dict, list, tuple) as the JSON value it is written as."""
    if dataclasses.is_dataclass(config):
        config = dataclasses.asdict(config)
    return json.loads(json.dumps(config))


def differences(ours: dict[str, Any], theirs: dict[str, Any]) -> list[str]:
    """Each field whose value differs, as ``"name: X here, Y there"`` ("absent" if missing)."""
    absent = object()
    lines = []
    for name in dict.fromkeys([*ours, *theirs]):
        here, there = ours.get(name, absent), theirs.get(name, absent)
        if here != there:
            show = lambda v: "absent" if v is absent else json.dumps(v)  # noqa: E731
            lines.append(f"{name}: {show(here)} here, {show(there)} there")
    return lines


def check_folder(out: str | os.PathLike[str], marker: str, config: dict[str, Any]) -> bool:
    """Whether ``out`` holds an earlier run of ``config`` (False: new or empty folder).

    Raises:
        StudyFolderError: If ``out`` is a file, holds another study or another
            configuration (the message names every differing field), or holds files
            but no ``marker``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise StudyFolderError(f"{out} is a file; give a new folder or an earlier run's folder.")
    path = out / marker
    if path.exists():
        try:
            text = read_input_file(path, marker, MAX_MARKER_BYTES, "a study's marker file", StudyFolderError)
            theirs = json.loads(text)["config"]
        except StudyFolderError:
            raise
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise StudyFolderError(f"{path} is not a {marker} this project wrote: {exc!r}") from exc
        changed = differences(as_json(config), theirs)
        if changed:
            raise StudyFolderError(
                f"{out} holds a run of another configuration ({'; '.join(changed)}): give the "
                f"same options to resume it, or another folder."
            )
        return True
    others = [m for m in MARKERS if m != marker and (out / m).is_file()]
    if others:
        kind = "a seed sweep (run it with --seeds)" if others[0] == "sweep.json" else "one experiment (run it without --seeds)"
        raise StudyFolderError(f"{out} holds {kind}, not this study; give another folder.")
    if out.is_dir() and any(p.name != LOCK_NAME for p in out.iterdir()):
        raise StudyFolderError(
            f"{out} holds files but no {marker} (not an earlier run of this study): give a "
            f"new or empty folder."
        )
    return False


def claim_folder(out: str | os.PathLike[str], marker: str, config: dict[str, Any]) -> None:
    """Writes ``marker`` with ``config`` into ``out`` (created) unless it is there already."""
    path = Path(out) / marker
    if not path.is_file():
        write_json_atomic(path, {"config": as_json(config)})


def set_aside(folder: str | os.PathLike[str]) -> Path | None:
    """Renames ``folder`` to ``FOLDER.unfinished-N`` (the first free N >= 1), so a session
    that runs again there starts empty and loses nothing; returns the new name, or None
    if ``folder`` does not exist or is empty (an empty one is removed)."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    if not any(folder.iterdir()):
        folder.rmdir()
        return None
    n = 1
    while True:
        aside = folder.with_name(f"{folder.name}.unfinished-{n}")
        try:
            # os.rename would replace an empty folder of that name; mkdir first refuses any.
            aside.mkdir()
        except FileExistsError:
            n += 1
            continue
        os.replace(folder, aside)
        return aside


def finished_session(folder: str | os.PathLike[str], config: Any) -> dict[str, Any] | None:
    """The ``session.json`` in ``folder`` if it is complete and ran ``config``, else None."""
    try:
        text = read_input_file(Path(folder) / "session.json", "Session file", MAX_SESSION_BYTES)
        session = json.loads(text)
    except (InputFileError, ValueError):  # missing, a FIFO, cut off: not finished
        return None
    if not isinstance(session, dict) or "validation" not in session or "iterations" not in session:
        return None
    return session if session.get("config") == as_json(config) else None


def check_session_folder(out: str | os.PathLike[str], config: Any, live: bool) -> None:
    """Refuses ``out`` for one session (``twin train``) unless it is new, or holds this same
    session (``config``, simulated or ``live``) to run again or continue.

    Raises:
        StudyFolderError: If ``out`` is a file, lies in a study's folder (an experiment, a
            sweep, a participant study: their sessions are the study's), or holds a session of
            another configuration or of the other kind (live or simulated).
    """
    out = Path(out).absolute()
    if out.exists() and not out.is_dir():
        raise StudyFolderError(f"{out} is a file; give a new folder or this session's folder.")
    for folder in (out, *out.parents):
        marker = next((m for m in (*MARKERS, STUDY_FILE) if (folder / m).is_file()), None)
        if marker is not None:
            owner = "twin participant" if marker == STUDY_FILE else "twin experiment"
            raise StudyFolderError(
                f"{out} is in the study at {folder} ({marker}): its sessions are written by "
                f"{owner} alone; give a folder outside it."
            )
    kind = "a live session" if live else "a simulated session"
    if not live and (out / PROGRESS_FILE).is_file():
        raise StudyFolderError(f"{out} holds a live session (twin train --human), not {kind}; give another folder.")
    try:
        text = read_input_file(out / "session.json", "Session file", MAX_SESSION_BYTES)
    except InputFileError:
        return  # none yet (or unreadable: a run into it writes a new one)
    try:
        session = json.loads(text)
        theirs = session["config"]
    except (ValueError, KeyError, TypeError) as exc:
        raise StudyFolderError(f"{out / 'session.json'} is not a session.json this project wrote: {exc!r}; give another folder.") from exc
    changed = differences(as_json(config), theirs) if isinstance(theirs, dict) else ["config: not a mapping"]
    if changed:
        raise StudyFolderError(
            f"{out} holds a session of another configuration ({'; '.join(changed)}): give the "
            f"same options to run it again, or another folder."
        )
    if ("discarded" in session) != live:
        other = "a simulated session" if live else "a live session (twin train --human)"
        raise StudyFolderError(f"{out} holds {other}, not {kind}; give another folder.")
