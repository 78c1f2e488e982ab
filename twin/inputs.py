"""Input files, checked before they are read: a regular file of bounded size.

Every file a command reads (a recording, a reward map, a calibration, a policy, a
results.json) passes :func:`check_input_file` first, so a FIFO never blocks, ``/dev/zero``
is never read to the end of memory, and a symlink loop is named as one; every folder it
reads passes :func:`check_input_folder`. Both name what a refused path is
(:func:`path_kind`). An ``.npz`` is read only after :func:`check_npz_members` bounded what
its members inflate to, and JSON only after :func:`check_json_depth` bounded its nesting::

    data = read_input_file("cal.json", "Camera calibration", max_bytes=MiB)
    path = check_input_file("map.npz", "Reward map", max_bytes=64 * MiB)  # for np.load
"""

from __future__ import annotations

import errno
import os
import re
import stat
import zipfile
import zlib
from pathlib import Path
from typing import Mapping

import numpy as np

from twin.errors import InputFileError

MiB = 1 << 20

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device (as /dev/null or /dev/zero)"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _size(n: int) -> str:
    return f"{n / MiB:.1f} MiB" if n >= MiB else f"{n} bytes"


def path_kind(path: str | os.PathLike[str]) -> tuple[str, os.stat_result | None]:
    """What ``path`` is, as a phrase for a message, and its status (None where it has none):
    "missing", "a symlink to a missing file", "a symlink loop", "unreadable: REASON",
    "a folder", "a named pipe (FIFO)", a device, "a socket" or "a regular file". Nothing is
    opened, so a FIFO never blocks."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        return ("a symlink to a missing file" if path.is_symlink() else "missing"), None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "a symlink loop", None
        return f"unreadable: {exc.strerror or exc}", None
    for test, kind in _KINDS:
        if test(st.st_mode):
            return kind, st
    return "a regular file", st


def check_input_folder(
    path: str | os.PathLike[str], what: str, hint: str = "", error: type[Exception] = InputFileError,
) -> Path:
    """``path`` if it is a folder this user may list.

    Raises:
        InputFileError (or ``error``): Naming what the path is instead (missing, a file, a
            FIFO, a device, a symlink loop, not readable).
    """
    text = os.fspath(path)
    tail = f"; {hint}" if hint else ""
    if text == "":
        raise error(f"{what}: the path is empty{tail or '; give a folder'}.")
    kind, _ = path_kind(text)
    if kind == "missing":
        raise error(f"{what} {text!r} does not exist{tail}.")
    if kind.startswith("unreadable: "):
        raise error(f"{what} {text!r} cannot be read: {kind.removeprefix('unreadable: ')}{tail}.")
    if kind != "a folder":
        raise error(f"{what} {text!r} is {kind}, not a folder{tail}.")
    try:
        with os.scandir(text):
            pass
    except OSError as exc:
        raise error(f"{what} {text!r} cannot be listed: {exc.strerror or exc}{tail}.") from None
    if not os.access(text, os.R_OK | os.X_OK):
        raise error(f"{what} {text!r} cannot be listed: Permission denied{tail}.")
    return Path(text)


def check_input_file(
    path: str | os.PathLike[str], what: str, max_bytes: int, hint: str = "",
    error: type[Exception] = InputFileError,
) -> Path:
    """``path`` if it is a readable regular file of at most ``max_bytes`` [bytes].

    Args:
        what: What the file is, to start the message ("Camera calibration").
        hint: What a valid file is, appended to every message ("give the JSON file ...").
        error: The exception to raise, for a reader whose errors are of its own class.

    Raises:
        InputFileError (or ``error``): Naming what the path is instead (missing, a folder, a FIFO, a
            device, a symlink loop, unreadable, too large).
    """
    text = os.fspath(path)
    tail = f"; {hint}" if hint else ""
    if text == "":
        raise error(f"{what}: the path is empty{tail or '; give a file path'}.")
    path = Path(text)
    kind, st = path_kind(path)
    if st is None:
        if kind.startswith("unreadable: "):
            raise error(f"{what} {text!r} cannot be read: {kind.removeprefix('unreadable: ')}{tail}.")
        if kind == "a symlink loop":
            raise error(f"{what} {text!r} is a symlink loop{tail}.")
        dangling = " (a symlink to a missing file)" if kind != "missing" else ""
        raise error(f"{what} {text!r} does not exist{dangling}{tail}.")
    if kind != "a regular file":
        raise error(f"{what} {text!r} is {kind}, not a regular file{tail}.")
    if st.st_size > max_bytes:
        raise error(
            f"{what} {text!r} is {_size(st.st_size)}; at most {_size(max_bytes)} is read{tail}."
        )
    if not os.access(path, os.R_OK):
        raise error(f"{what} {text!r} cannot be read: Permission denied{tail}.")
    return path


def read_input_file(
    path: str | os.PathLike[str], what: str, max_bytes: int, hint: str = "",
    error: type[Exception] = InputFileError,
) -> bytes:
    """The bytes of ``path`` after :func:`check_input_file`; never more than ``max_bytes``
    (a file that grows while it is read is refused, not read on)."""
    path = check_input_file(path, what, max_bytes, hint, error)
    tail = f"; {hint}" if hint else ""
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}{tail}.") from None
    if len(data) > max_bytes:
        raise error(f"{what} {str(path)!r} grew past {_size(max_bytes)} while it was read{tail}.")
    return data


# A quoted JSON string, escapes included: its brackets are text, not nesting.
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_NOT_BRACKETS = bytes(range(256)).translate(None, b"[]{}")
_BRACKET_STEP = np.zeros(256, dtype=np.int8)
_BRACKET_STEP[[ord("["), ord("{")]], _BRACKET_STEP[[ord("]"), ord("}")]] = 1, -1


def check_json_depth(data: bytes, what: str, max_depth: int, error: type[Exception] = InputFileError) -> None:
    """Refuses JSON ``data`` whose arrays and objects nest deeper than ``max_depth``, before
    parsing: Python's parser recurses once per level and would fail with a RecursionError."""
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    depth = int(np.cumsum(_BRACKET_STEP[np.frombuffer(brackets, dtype=np.uint8)], dtype=np.int64).max(initial=0))
    if depth > max_depth:
        raise error(f"{what} nests {depth} levels of [ and {{; at most {max_depth} are read.")


def check_npz_members(
    path: str | os.PathLike[str], what: str, *, max_members: int, max_inflated: int,
    max_rows: int, max_columns: int, text_members: Mapping[str, int] = {},
    hint: str = "", error: type[Exception] = InputFileError,
) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Checks an ``.npz`` archive member by member from the zip directory and each ``.npy``
    header, before any array is inflated: at most ``max_members`` members, each an array of
    numbers (no pickled objects) of at most 2 dimensions, at most ``max_rows`` rows and
    ``max_columns`` columns, its declared size [bytes] (``ZipInfo.file_size``) that of its
    header's shape and dtype, and all of them at most ``max_inflated`` [bytes] together.
    ``text_members`` maps the names of 0-d text members (a JSON header) to their most bytes.

    Returns:
        Each array's name (without ``.npy``) with its declared (shape, dtype).

    Raises:
        InputFileError (or ``error``): Naming the member and the bound it breaks.
    """
    from numpy.lib import format as npy

    where = f"{what} {os.fspath(path)!r}"
    tail = f"; {hint}" if hint else ""
    declared: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if len(infos) > max_members:
                raise error(f"{where} holds {len(infos)} members; at most {max_members} are read{tail}.")
            total = sum(info.file_size for info in infos)
            if total > max_inflated:
                raise error(
                    f"{where} inflates to {_size(total)}; at most {_size(max_inflated)} is read{tail}."
                )
            for info in infos:
                name = info.filename.removesuffix(".npy")
                member = f"{where} member {info.filename!r}"
                if not info.filename.endswith(".npy"):
                    raise error(f"{member} is not an .npy array{tail}.")
                with archive.open(info) as fh:
                    try:
                        version = npy.read_magic(fh)
                        if version == (1, 0):
                            shape, _, dtype = npy.read_array_header_1_0(fh)
                        elif version == (2, 0):
                            shape, _, dtype = npy.read_array_header_2_0(fh)
                        else:
                            raise ValueError(f"npy format version {version[0]}.{version[1]}; this reads 1.0 and 2.0")
                    except ValueError as exc:
                        raise error(f"{member} has no readable .npy header ({exc}){tail}.") from None
                    offset = fh.tell()
                if name in text_members:
                    ok = shape == () and dtype.kind == "U" and dtype.itemsize <= text_members[name]
                    if not ok:
                        raise error(
                            f"{member} is {dtype} of shape {shape}; expected a text of at most "
                            f"{_size(text_members[name])}{tail}."
                        )
                elif dtype.kind not in "biuf":
                    # Object arrays would need pickle, which no reader of this project allows.
                    raise error(f"{where} has series that are not numbers: {name} ({dtype}); every series holds numbers{tail}.")
                elif len(shape) > 2:
                    raise error(f"{member} has shape {shape}; an array has at most 2 dimensions (rows, columns){tail}.")
                elif shape and (shape[0] > max_rows or (len(shape) == 2 and shape[1] > max_columns)):
                    raise error(
                        f"{member} claims shape {shape}; at most {max_rows} rows and {max_columns} "
                        f"columns are read{tail}."
                    )
                nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                if offset + nbytes != info.file_size:
                    raise error(
                        f"{member} declares {_size(info.file_size)} but its header's shape {shape} of "
                        f"{dtype} needs {_size(offset + nbytes)}; the file is damaged{tail}."
                    )
                declared[name] = (tuple(shape), dtype)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, zlib.error) as exc:
        # zlib.error: a flipped byte inside a compressed member's header.
        raise error(f"{where} is not a readable .npz file ({exc}){tail}.") from None
    except NotImplementedError as exc:  # a compression method numpy never writes
        raise error(f"{where} is an archive of another kind ({exc}){tail}.") from None
    return declared
