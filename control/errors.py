"""Exceptions raised by the control package (IK and the human side).

Its errors derive from :class:`ControlError`; a bad argument raises the project's one
:class:`robots.errors.ParameterError`, re-exported here.
"""

from __future__ import annotations

from robots.errors import ProjectError
from robots.errors import ParameterError, UnknownNameError  # noqa: F401 (re-exported: shared)


class ControlError(ProjectError):
    """Base class for errors raised by the control package."""


class IKError(ControlError):
    """The differential IK could not produce joint targets."""


class InputError(ControlError, ValueError):
    """A human input device or packet that cannot be used; the message says why."""
