"""Recordings exported to the formats robotics tools open (docs/recordings.md, Export).

    twin export RECORDINGS... --format lerobot --out DATASET   # a LeRobot v3.0 dataset
    twin export RECORDINGS... --format mcap --out LOGS         # one MCAP log per episode

RECORDINGS are episode files, recording folders and session folders
(:mod:`twin.export.source`). The output is a new folder, written whole or not at all
(:mod:`twin.export.folder`); the recordings are only read.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from twin.errors import UnknownNameError

FORMATS: tuple[str, ...] = ("lerobot", "mcap")


def export(
    recordings: Sequence[str | os.PathLike[str]], fmt: str, out: str | os.PathLike[str],
    include_discarded: bool = False,
) -> tuple[Path, int, int]:
    """Exports ``recordings`` as ``fmt`` (one of :data:`FORMATS`) into the new folder ``out``;
    returns (the folder, episodes, frames). A session's discarded episodes are left out of
    its folder unless ``include_discarded`` (:mod:`twin.export.source`).

    Raises:
        UnknownNameError: If ``fmt`` is not one of :data:`FORMATS`.
        OutputPathError: If ``out`` exists or cannot be made (before any recording is read).
        RecordingError: If a recording is refused, or they are of several boards or rates.
    """
    from twin.export.folder import check_new_output, new_output_folder
    from twin.export.source import collect_sources

    if fmt not in FORMATS:
        raise UnknownNameError("export format", fmt, FORMATS)
    check_new_output(out)
    sources = collect_sources(recordings, include_discarded)
    frames = sum(len(s.episode["t"]) for s in sources)
    with new_output_folder(out) as folder:
        if fmt == "lerobot":
            from twin.export.lerobot import write_lerobot

            write_lerobot(sources, folder)
        else:
            from twin.export.mcap_log import write_mcaps

            write_mcaps(sources, folder)
    return Path(out), len(sources), frames
