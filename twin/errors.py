"""Exceptions raised by the twin package.

Every error of the twin derives from :class:`TwinError`; each message says what was
wrong and lists what is valid.
"""

from __future__ import annotations

from robots.errors import UnknownNameError  # noqa: F401 (re-exported: the one shared class)


class TwinError(Exception):
    """Base class for errors raised by the twin."""


class InvalidActionError(TwinError, ValueError):
    """An action that is NaN, infinite, or of the wrong shape."""


class AssetError(TwinError):
    """An MJCF or other asset file that is missing or does not compile."""


class RecordingError(TwinError):
    """A recording file that is missing, corrupt, or not of this format."""


class ParameterError(TwinError, ValueError):
    """An argument outside its valid range; the message names the range."""


class OutputPathError(TwinError, ValueError):
    """An output file or folder that cannot be written; found before the work starts."""


class InputFileError(TwinError, ValueError):
    """An input file that is missing, not a regular file, unreadable or too large."""


class FolderInUseError(TwinError):
    """An output folder another live process holds the lock of."""


class OutputWriteError(TwinError):
    """A write that failed part way (a full disk, a file-size limit); nothing half
    written is left under the final name."""
