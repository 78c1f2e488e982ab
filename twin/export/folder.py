"""An export's output folder: made whole under a temporary sibling, then renamed into place.

An export never replaces anything: an output path that exists is refused before a byte
is read or written. The folder is built as ``.NAME.PID.HEX.tmp`` beside it, every file
synced, and renamed onto ``NAME`` only when complete, so an error, Ctrl-C or a full disk
part way leaves nothing under the final name and the temporary folder is removed.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from pathlib import Path
from typing import Iterator

from twin.errors import OutputPathError
from twin.outputs import check_writable_folder, write_failures


def check_new_output(out: str | os.PathLike[str]) -> Path:
    """``out`` if nothing is there and its folder can be written.

    Raises:
        OutputPathError: If ``out`` exists (a file, a folder, a symlink) or its folder
            cannot be created or written.
    """
    out = Path(out)
    if os.fspath(out) in ("", "."):
        raise OutputPathError("Export output: the path is empty; give the path of a new folder.")
    if out.exists() or out.is_symlink():
        raise OutputPathError(
            f"Export output {str(out)!r} already exists; an export never replaces one: give a new path."
        )
    check_writable_folder(out.parent, what=f"Export output {str(out)!r}: its folder")
    return out


def _sync_tree(root: Path) -> None:
    for path in sorted(root.rglob("*")):
        if path.is_file():
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


@contextlib.contextmanager
def new_output_folder(out: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder to write the export into; renamed onto ``out`` when the block
    ends without an error, removed in every other case.

    Raises:
        OutputPathError: If ``out`` exists, before the block or when it ends.
        OutputWriteError: If a write fails (a full disk, a file-size limit).
    """
    out = check_new_output(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with write_failures(out, "Export"):
            tmp.mkdir()
            yield tmp
            _sync_tree(tmp)
            if out.exists() or out.is_symlink():  # another command took the name meanwhile
                raise OutputPathError(
                    f"Export output {str(out)!r} appeared while exporting; an export never replaces one: give a new path."
                )
            os.rename(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
