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
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from learning.errors import StudyFolderError
from twin.outputs import write_json_atomic

MARKERS: tuple[str, ...] = ("experiment.json", "sweep.json")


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
    if path.is_file():
        try:
            theirs = json.loads(path.read_text(encoding="utf-8"))["config"]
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
    if out.is_dir() and any(out.iterdir()):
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


def finished_session(folder: str | os.PathLike[str], config: Any) -> dict[str, Any] | None:
    """The ``session.json`` in ``folder`` if it is complete and ran ``config``, else None."""
    try:
        session = json.loads((Path(folder) / "session.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(session, dict) or "validation" not in session or "iterations" not in session:
        return None
    return session if session.get("config") == as_json(config) else None
