"""Exceptions raised by the ball camera (calibration, sources, tracker)."""

from __future__ import annotations

from twin.errors import TwinError


class CameraError(TwinError, ValueError):
    """Base class for errors of the camera: a source that does not open, a bad frame."""


class CalibrationError(CameraError):
    """A camera calibration file that is missing, malformed, or does not fit the frames."""
