"""The root of the project's errors and the two every package area shares.

:class:`ProjectError` is the one base class of every error the project raises on purpose:
each package area's own base (``MicoError``, ``ControlError``, ``TwinError``,
``LearningError``) derives from it, and the command line turns any of them into one line
through it. :class:`UnknownNameError` (a name that is not one of the known ones) and
:class:`ParameterError` (a value outside its valid range) are shared by every area; they
live in the lowest room that raises them, and the other areas re-export them from their
own ``errors`` module.
"""

from __future__ import annotations

from typing import Iterable


class ProjectError(Exception):
    """Base class of every error the project raises; its message says what was wrong and
    what is valid, and the command line prints it as one line."""


class ParameterError(ProjectError, ValueError):
    """An argument outside its valid range; the message names the range.

    The one parameter error of the project: each area raises it or its own subclass
    (``robots.mico.errors.ConfigError``, ``learning.errors.InvalidParameterError``), so
    ``except ParameterError`` catches a bad value from any of them.
    """


class UnknownNameError(ProjectError, ValueError):
    """A name (board, method, joint, fault, camera, ...) that is not one of the known ones.

    Attributes:
        kind: What was named, e.g. ``"board"``.
        name: The name given.
        valid: The known names, sorted.
    """

    def __init__(self, kind: str, name: object, valid: Iterable[str], plural: str | None = None) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(str(v) for v in valid)
        plural = plural or (f"{kind[:-1]}ies" if kind.endswith("y") else f"{kind}s")
        super().__init__(f"Unknown {kind} {name!r}. Valid {plural}: {', '.join(self.valid)}.")
