"""Camera calibration from views of a ChArUco target (a chessboard with ArUco markers).

Every chessboard corner of a ChArUco target is identified by the markers around it, so a
view that shows only part of the target still counts; :func:`calibrate` runs
``cv2.calibrateCamera`` on the views in which enough corners were found.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

import cv2
import numpy as np

from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CalibrationError

MIN_VIEWS = 4
# More views add nothing to a calibration but minutes of corner finding.
MAX_VIEWS = 500


@dataclasses.dataclass(frozen=True)
class CharucoTarget:
    """A printed ChArUco target.

    Attributes:
        squares: (columns, rows) of chessboard squares.
        square_m: Side of one square [m].
        marker_m: Side of the marker inside each white square [m].
        dictionary_id: OpenCV's predefined dictionary of the markers; not the boards'
            4x4 one, so the target is never taken for a board.
    """

    squares: tuple[int, int] = (9, 6)
    square_m: float = 0.05
    marker_m: float = 0.037
    dictionary_id: int = cv2.aruco.DICT_5X5_100

    def __post_init__(self) -> None:
        if min(self.squares) < 3 or not 0 < self.marker_m < self.square_m:
            raise CalibrationError(
                f"A ChArUco target needs at least 3 x 3 squares and 0 < marker_m < square_m, got "
                f"squares={self.squares}, square_m={self.square_m}, marker_m={self.marker_m}."
            )
        # Every other square holds a marker, each a different one of the dictionary's.
        markers = self.squares[0] * self.squares[1] // 2
        available = cv2.aruco.getPredefinedDictionary(self.dictionary_id).bytesList.shape[0]
        if markers > available:
            raise CalibrationError(
                f"A ChArUco target of {self.squares[0]}x{self.squares[1]} squares needs {markers} markers; "
                f"its dictionary has {available} (at most {2 * available + 1} squares, e.g. 9x6 or 14x14)."
            )

    def board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(self.dictionary_id)
        return cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m, dictionary)

    def image(self, px_per_square: int = 64) -> np.ndarray:
        """The target to print or render, with a white margin of half a square (uint8)."""
        margin = px_per_square // 2
        cols, rows = self.squares
        size = (cols * px_per_square + 2 * margin, rows * px_per_square + 2 * margin)
        return self.board().generateImage(size, marginSize=margin)

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) [m] of :meth:`image`, margin included."""
        cols, rows = self.squares
        return ((cols + 1) * self.square_m, (rows + 1) * self.square_m)


def find_corners(
    frame: np.ndarray, target: CharucoTarget, min_corners: int = 8
) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points (N, 3) [m], image points (N, 2) [px]) of the target in ``frame``, or None."""
    board = target.board()
    gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None or len(ids) < min_corners:
        return None
    p_obj, p_img = board.matchImagePoints(corners, ids)
    return p_obj.reshape(-1, 3), p_img.reshape(-1, 2)


def calibrate(
    frames: Iterable[np.ndarray],
    target: CharucoTarget,
    min_corners: int = 8,
    max_views: int | None = None,
) -> CameraCalibration:
    """Intrinsics and distortion from frames (BGR or gray, all of one size) of ``target``.

    Frames are read until ``max_views`` of them show the target (all of them if None).

    Raises:
        CalibrationError: if fewer than :data:`MIN_VIEWS` frames show the target, or the
            frames differ in size.
    """
    p_obj, p_img, size, n = [], [], None, 0
    for frame in frames:
        if max_views is not None and len(p_obj) >= max_views:
            break
        n += 1
        frame_size = (frame.shape[1], frame.shape[0])
        if size is not None and frame_size != size:
            raise CalibrationError(f"All frames must have one size; got {size} and then {frame_size}.")
        size = frame_size
        found = find_corners(frame, target, min_corners)
        if found is not None:
            p_obj.append(found[0].astype(np.float32))
            p_img.append(found[1].astype(np.float32))
    if len(p_obj) < MIN_VIEWS:
        raise CalibrationError(
            f"Only {len(p_obj)} of {n} frames show the ChArUco target {target.squares} with at least "
            f"{min_corners} corners; calibration needs {MIN_VIEWS}. Show the target at several "
            "places and tilts, whole and sharp."
        )
    # k3 stays 0: a dozen views of an ordinary lens do not constrain it, and fitting it
    # puts several pixels of made-up distortion into the image corners.
    rms, K, dist, _, _ = cv2.calibrateCamera(p_obj, p_img, size, None, None, flags=cv2.CALIB_FIX_K3)
    return CameraCalibration(K, dist.reshape(-1), size, float(rms))
