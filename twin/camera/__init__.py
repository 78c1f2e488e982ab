"""The ball camera: ArUco markers on the board, a colour ball tracker, calibration, sources.

``BallTracker.for_board(board, calibration).track(frame)`` gives the ball position in the
board frame [m] or "not seen"; ``SimCamera`` renders the twin's overhead camera,
``VideoSource`` reads a camera device or a video file; ``twin calibrate-camera`` writes the
:class:`CameraCalibration` file.
"""

from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CalibrationError, CameraError
from twin.camera.markers import MarkerLayout, board_layout
from twin.camera.sources import (
    FrameSource,
    SimCamera,
    VideoSource,
    open_source,
    parse_source,
)
from twin.camera.tracker import BallColour, BallTracker, TrackResult

__all__ = [
    "BallColour",
    "BallTracker",
    "CalibrationError",
    "CameraCalibration",
    "CameraError",
    "FrameSource",
    "MarkerLayout",
    "SimCamera",
    "TrackResult",
    "VideoSource",
    "board_layout",
    "open_source",
    "parse_source",
]
