"""Exceptions raised by the twin package.

Every error of the twin derives from :class:`TwinError` (and so from the project's root,
:class:`robots.errors.ProjectError`), except the two every area shares and re-exports:
:class:`~robots.errors.ParameterError` and :class:`~robots.errors.UnknownNameError`. Each
message says what was wrong and lists what is valid. :class:`Terminated` is the one
interrupt: SIGTERM, unwinding as Ctrl-C does, wherever a process answers it.
"""

from __future__ import annotations

from robots.errors import ProjectError
from robots.errors import ParameterError, UnknownNameError  # noqa: F401 (re-exported: shared)


class TwinError(ProjectError):
    """Base class for errors raised by the twin."""


class Terminated(KeyboardInterrupt):
    """SIGTERM as an interrupt, not an error: raised in the main thread
    (:func:`raise_terminated`) so that what runs unwinds as after Ctrl-C."""


def raise_terminated(signum: int, frame: object) -> None:
    """A SIGTERM handler: raises :class:`Terminated`."""
    raise Terminated


class InvalidActionError(TwinError, ValueError):
    """An action that is NaN, infinite, or of the wrong shape."""


class RenderingError(TwinError):
    """OpenGL rendering that the environment (``MUJOCO_GL``, ``PYOPENGL_PLATFORM``, a display)
    does not allow; the message names the values that work."""


class AssetError(TwinError):
    """An MJCF or other asset file that is missing or does not compile."""


class RecordingError(TwinError):
    """A recording file that is missing, corrupt, or not of this format."""


class OutputPathError(TwinError, ValueError):
    """An output file or folder that cannot be written; found before the work starts."""


class InputFileError(TwinError, ValueError):
    """An input file that is missing, not a regular file, unreadable or too large."""


class FolderInUseError(TwinError):
    """An output folder another live process holds the lock of."""


class OutputWriteError(TwinError):
    """A write that failed part way (a full disk, a file-size limit); nothing half
    written is left under the final name."""
