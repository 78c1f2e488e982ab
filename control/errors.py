"""Exceptions raised by the control package (IK and the human side)."""

from __future__ import annotations


class ControlError(Exception):
    """Base class for errors raised by the control package."""


class IKError(ControlError):
    """The differential IK could not produce joint targets."""


class InputError(ControlError, ValueError):
    """A human input device or packet that cannot be used; the message says why."""
