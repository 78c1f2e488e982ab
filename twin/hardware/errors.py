"""Exceptions raised by the hardware run."""

from __future__ import annotations

from twin.errors import TwinError


class HardwareError(TwinError, RuntimeError):
    """A part of the hardware run (the camera, the stand-in world) that stopped or never started."""
