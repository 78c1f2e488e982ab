"""Input files, checked before they are read: a regular file of bounded size.

Every file a command reads (a recording, a reward map, a calibration, a policy, a
results.json) passes :func:`check_input_file` first, so a FIFO never blocks, ``/dev/zero``
is never read to the end of memory, and a symlink loop is named as one::

    data = read_input_file("cal.json", "Camera calibration", max_bytes=MiB)
    path = check_input_file("map.npz", "Reward map", max_bytes=64 * MiB)  # for np.load
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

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
    try:
        st = path.stat()
    except FileNotFoundError:
        dangling = " (a symlink to a missing file)" if path.is_symlink() else ""
        raise error(f"{what} {text!r} does not exist{dangling}{tail}.") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise error(f"{what} {text!r} is a symlink loop{tail}.") from None
        raise error(f"{what} {text!r} cannot be read: {exc.strerror or exc}{tail}.") from None
    for test, kind in _KINDS:
        if test(st.st_mode):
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
