"""Exceptions raised by the twin package.

Every error of the twin derives from :class:`TwinError` (and so from the project's root,
:class:`robots.errors.ProjectError`), except the two every area shares and re-exports:
:class:`~robots.errors.ParameterError` and :class:`~robots.errors.UnknownNameError`. Each
message says what was wrong and lists what is valid.
"""

from __future__ import annotations

from robots.errors import ProjectError
from robots.errors import ParameterError, UnknownNameError  # noqa: F401 (re-exported: shared)


class TwinError(ProjectError):
    """Base class for errors raised by the twin."""


class InvalidActionError(TwinError, ValueError):
    """An action that is NaN, infinite, or of the wrong shape."""


class AssetError(TwinError):
    """An MJCF or other asset file that is missing or does not compile."""


class RecordingError(TwinError):
    """A recording file that is missing, corrupt, or not of this format."""


class OutputPathError(TwinError, ValueError):
    """An output file or folder that cannot be written; found before the work starts."""
