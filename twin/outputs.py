"""Output paths, checked before the work: a folder that can be written, a file that can be made.

A command that writes its result at the end (a recording, a calibration, a figure) checks
its output path first, so a bad path costs one clear line instead of the work::

    folder = check_writable_folder("runs/today")        # created, probed, or OutputPathError
    png = check_output_file("fig.png", suffixes=(".png", ".pdf"))

A folder that one command fills as a whole (a session, an experiment) is held by
:func:`lock_folder` for the command's life, so a second command into it is refused with
one line naming the first; files are written whole or not at all (:func:`write_atomic`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import secrets
import stat
from pathlib import Path
from typing import Any, Iterator, Sequence

from twin.errors import FolderInUseError, OutputPathError, OutputWriteError

_PROBE_PREFIX = ".write-probe."
LOCK_NAME = ".twin.lock"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_writable_folder(directory: str | os.PathLike[str], what: str = "Output folder") -> Path:
    """Creates ``directory`` (and its parents) and proves it writable with a probe file.

    Raises:
        OutputPathError: If it is a file, lies under a file, or cannot be created or written.
    """
    if os.fspath(directory) == "":
        raise OutputPathError(f"{what}: the path is empty; give a folder path (. for this folder).")
    path = Path(directory)
    try:
        is_file = not stat.S_ISDIR(os.stat(path).st_mode)
    except (FileNotFoundError, NotADirectoryError):
        if path.is_symlink():
            raise OutputPathError(
                f"{what} {str(path)!r} is a symlink to {os.readlink(path)!r}, which does not exist; give a folder path."
            ) from None
        is_file = False  # made below, or refused by mkdir with the reason
    except OSError as exc:  # a parent that cannot be searched; a symlink loop
        loop = exc.errno == errno.ELOOP
        raise OutputPathError(
            f"{what} {str(path)!r} " + ("is a symlink loop; give a folder path." if loop else f"cannot be reached: {_reason(exc)}.")
        ) from None
    if is_file:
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


@contextlib.contextmanager
def write_failures(path: str | os.PathLike[str], what: str = "File") -> Iterator[None]:
    """Turns an ``OSError`` of the block (a full disk, a file-size limit) into one
    :class:`OutputWriteError` naming ``path``."""
    try:
        yield
    except OSError as exc:
        raise OutputWriteError(
            f"{what} {str(path)!r} could not be written: {_reason(exc)}; nothing half written "
            "was left under that name (free some space or choose another folder)."
        ) from exc


def write_atomic(path: str | os.PathLike[str], data: bytes, what: str = "File") -> Path:
    """Writes ``data`` to ``path`` whole or not at all (:func:`atomic_path`, synced before
    the rename); the folder is created, the file gets the mode any new file would.

    Raises:
        OutputWriteError: If the write fails (no file, whole or half, is left).
    """
    path = Path(path)
    with write_failures(path, what):
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
    return path


def write_json_atomic(path: str | os.PathLike[str], data: Any, what: str = "File") -> Path:
    """:func:`write_atomic` of ``data`` as indented JSON."""
    return write_atomic(path, json.dumps(data, indent=1).encode("utf-8"), what)


class FolderLock:
    """The advisory lock of one output folder: ``fcntl.flock`` on ``FOLDER/.twin.lock``,
    which holds the owner's pid. The kernel drops the lock when its process ends however
    it ends (SIGKILL too), so a lock file left by a dead owner is simply taken over; a
    clean end removes the file.

    Attributes:
        path: The lock file.
    """

    def __init__(self, path: Path, fd: int) -> None:
        self.path, self._fd = path, fd

    def release(self) -> None:
        """Removes the lock file, then unlocks (in that order: a next owner who opened
        the old file finds it unlinked and opens anew, see :func:`lock_folder`)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()
            os.close(self._fd)
            self._fd = None

    def remove_folder_if_unused(self) -> None:
        """Releases the lock and removes the folder if nothing else is in it (a command
        that wrote nothing leaves no folder)."""
        self.release()
        with contextlib.suppress(OSError):  # not empty, or a next owner's lock file came in
            self.path.parent.rmdir()

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lock_folder(directory: str | os.PathLike[str], what: str = "Output folder") -> FolderLock:
    """Checks ``directory`` (:func:`check_writable_folder`) and takes its lock before the
    first write; held until :meth:`FolderLock.release` or the process's end.

    Raises:
        FolderInUseError: If a live process holds it; the message names its pid.
        OutputPathError: If the lock file cannot be made or locked.
    """
    folder = check_writable_folder(directory, what)
    path = folder / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise OutputPathError(f"{what} {str(folder)!r} cannot be locked: {_reason(exc)}.") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            owner = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise OutputPathError(f"{what} {str(folder)!r} cannot be locked: {_reason(exc)}.") from None
            raise FolderInUseError(
                f"{what} {str(folder)!r} is in use by process {owner} (lock file {str(path)!r}); "
                "wait for that command to end or choose another folder."
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # locked a file its owner removed on release: open the new one
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
    return FolderLock(path, fd)


@contextlib.contextmanager
def holding_folder(directory: str | os.PathLike[str], what: str = "Output folder") -> Iterator[FolderLock]:
    """:func:`lock_folder` for the life of a ``with`` block. A folder the block made and
    left empty when it fails is removed: a command refused or stopped before its first
    write leaves no trace."""
    new_folder = not Path(directory).exists()
    lock = lock_folder(directory, what)
    try:
        yield lock
    except BaseException:
        if new_folder:
            lock.remove_folder_if_unused()
        raise
    finally:
        lock.release()  # a no-op after remove_folder_if_unused
