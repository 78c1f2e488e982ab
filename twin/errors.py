"""Exceptions raised by the twin package.

Every error of the twin derives from :class:`TwinError`; each message says what was
wrong and lists what is valid.
"""

from __future__ import annotations

from typing import Iterable


class TwinError(Exception):
    """Base class for errors raised by the twin."""


class UnknownNameError(TwinError, ValueError):
    """A name (board, method, input, ...) that is not one of the known ones."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(
            f"Unknown {kind} {name!r}. Valid {kind}s: {', '.join(self.valid)}."
        )


class InvalidActionError(TwinError, ValueError):
    """An action that is NaN, infinite, or of the wrong shape."""


class AssetError(TwinError):
    """An MJCF or other asset file that is missing or does not compile."""


class RecordingError(TwinError):
    """A recording file that is missing, corrupt, or not of this format."""
