"""Exceptions raised by the control package (IK and the human side)."""

from __future__ import annotations

from robots.errors import UnknownNameError  # noqa: F401 (re-exported: the one shared class)


class ControlError(Exception):
    """Base class for errors raised by the control package."""


class IKError(ControlError):
    """The differential IK could not produce joint targets."""


class InputError(ControlError, ValueError):
    """A human input device or packet that cannot be used; the message says why."""


class ParameterError(ControlError, ValueError):
    """A constructor argument outside its valid range; the message names the range."""
