"""Output paths, checked before the work: a folder that can be written, a file that can be made.

A command that writes its result at the end (a recording, a calibration, a figure) checks
its output path first, so a bad path costs one clear line instead of the work::

    folder = check_writable_folder("runs/today")        # created, probed, or OutputPathError
    png = check_output_file("fig.png", suffixes=(".png", ".pdf"))
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from pathlib import Path
from typing import Any, Iterator, Sequence

from twin.errors import OutputPathError

_PROBE_PREFIX = ".write-probe."


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_writable_folder(directory: str | os.PathLike[str], what: str = "Output folder") -> Path:
    """Creates ``directory`` (and its parents) and proves it writable with a probe file.

    Raises:
        OutputPathError: If it is a file, lies under a file, or cannot be created or written.
    """
    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{what} {str(path)!r} is a file, not a folder; give a folder path.")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{what} {str(path)!r} cannot be created: {_reason(exc)}.") from None
    probe = path / f"{_PROBE_PREFIX}{secrets.token_hex(4)}"
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        try:
            os.write(fd, b"probe")
        finally:
            os.close(fd)
    except OSError as exc:
        raise OutputPathError(f"{what} {str(path)!r} is not writable: {_reason(exc)}.") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    return path


def check_output_file(
    path: str | os.PathLike[str], what: str = "Output file", suffixes: Sequence[str] = ()
) -> Path:
    """Checks that ``path`` can be written as a file: not a folder, one of ``suffixes``
    (if given, case-insensitive), in a folder that can be created and written.

    Raises:
        OutputPathError: Naming what is wrong and what is valid.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{what} {str(path)!r} is a folder; give a file path.")
    if suffixes and path.suffix.lower() not in suffixes:
        raise OutputPathError(
            f"{what} {str(path)!r} has suffix {path.suffix or 'none'!r}; valid suffixes: {', '.join(suffixes)}."
        )
    check_writable_folder(path.parent, what=f"{what} {str(path)!r}: its folder")
    return path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary name next to ``path`` to write to; renamed onto ``path`` when the block
    ends without an error, removed in every other case (no half file, no temp file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Writes ``data`` to ``path`` whole or not at all (:func:`atomic_path`, synced before
    the rename); the folder is created, the file gets the mode any new file would."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """:func:`write_atomic` of ``data`` as indented JSON."""
    return write_atomic(path, json.dumps(data, indent=1).encode("utf-8"))
