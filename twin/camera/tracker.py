"""The ball tracker: ball position in the board frame [m] from one camera frame.

Each frame is tracked on its own (nothing is carried over between frames, so a result is
never stale):

1. The board's ArUco markers give the board pose in the camera (SQPnP on all seen marker
   corners, refined to sub-pixel, with the calibrated intrinsics; at least 3 markers by
   default, as 2 leave the tilt about the line through them weak). The board tilts, so
   this is redone every frame.
2. The ball is found by colour instead of the paper's template matching: an HSV threshold,
   the largest blob, its outline's centroid. This is cheaper than sliding a template over
   the frame, gives a sub-pixel centre, ignores the specular highlight inside the ball,
   and the blob's area tells a whole ball from a half-hidden one or a red speck.
3. The camera ray through the blob's centre meets the plane one ball radius above the
   plate (the ball centre's plane, not the plate, which would add a parallax of up to
   several mm) in the ball's position in the board frame.

The result says "not seen" (with the reason) when the frame is unusable, too few markers
are visible, there is no ball-like blob, or the blob lies off the board.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CameraError
from twin.camera.markers import MarkerLayout, board_layout, dictionary

_COARSE_SCALE = 4  # downscaling of the first, coarse search for the ball
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)


@dataclasses.dataclass(frozen=True)
class BallColour:
    """The ball's colour as an HSV range (OpenCV scale: hue 0-179, saturation and value 0-255).

    Attributes:
        hue: (low, high); a range with low > high wraps through 0 (red).
        min_saturation: Excludes the board, the walls, skin and the ball's highlight.
        min_value: Excludes dark pixels whose hue is noise.
    """

    hue: tuple[int, int] = (170, 8)
    min_saturation: int = 130
    min_value: int = 50

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        lo, hi = self.hue
        if lo <= hi:
            return cv2.inRange(hsv, (lo, self.min_saturation, self.min_value), (hi, 255, 255))
        return cv2.bitwise_or(
            cv2.inRange(hsv, (lo, self.min_saturation, self.min_value), (179, 255, 255)),
            cv2.inRange(hsv, (0, self.min_saturation, self.min_value), (hi, 255, 255)),
        )


@dataclasses.dataclass(frozen=True, eq=False)  # arrays have no single truth value
class TrackResult:
    """What one frame showed.

    Attributes:
        position_board: Ball centre (x, y) in the board frame [m], None if not seen.
        seen: Whether the ball was found on the board in this frame.
        reason: "ok", or why the ball was not seen.
        n_markers: Board markers found in the frame.
    """

    position_board: np.ndarray | None
    seen: bool
    reason: str
    n_markers: int

    @classmethod
    def not_seen(cls, reason: str, n_markers: int = 0) -> TrackResult:
        return cls(None, False, reason, n_markers)


class BallTracker:
    """Finds the ball on the board in camera frames.

    Args:
        calibration: Intrinsics of the camera, at the frames' resolution.
        markers: The board's marker layout.
        ball_radius: [m].
        plate_extent: [[x_min, x_max], [y_min, y_max]] [m] in the board frame; a ball whose
            centre lies outside is not on the board. None: no check.
        colour: The ball's colour.
        min_markers: Markers needed for the board pose.
        area_range: Accepted ratio of the blob's area to a whole ball's image area.
        max_reprojection_px: Largest RMS marker-corner reprojection error of a pose [px].
    """

    def __init__(
        self,
        calibration: CameraCalibration,
        markers: MarkerLayout,
        ball_radius: float,
        *,
        plate_extent: np.ndarray | None = None,
        colour: BallColour = BallColour(),
        min_markers: int = 3,
        area_range: tuple[float, float] = (0.6, 1.5),
        max_reprojection_px: float = 2.0,
    ) -> None:
        if not ball_radius > 0:
            raise CameraError(f"ball_radius must be > 0 [m], got {ball_radius!r}.")
        if not 1 <= min_markers <= len(markers.ids):
            raise CameraError(
                f"min_markers must be in [1, {len(markers.ids)}] (the board's markers), got {min_markers!r}."
            )
        self.calibration = calibration
        self.markers = markers
        self.ball_radius = float(ball_radius)
        self.plate_extent = None if plate_extent is None else np.asarray(plate_extent, dtype=float)
        self.colour = colour
        self.min_markers = int(min_markers)
        self.area_range = area_range
        self.max_reprojection_px = float(max_reprojection_px)
        self._corners_by_id = dict(zip(markers.ids, markers.corners_board))
        parameters = cv2.aruco.DetectorParameters()
        # One adaptive-threshold window instead of three: a third of the detection time, and
        # the markers' size in the image varies little on a board under a fixed camera.
        parameters.adaptiveThreshWinSizeMin = 13
        parameters.adaptiveThreshWinSizeMax = 13
        # Skip candidates far smaller or larger than a board marker (side 19 to 80 px at 640 px).
        parameters.minMarkerPerimeterRate = 0.12
        parameters.maxMarkerPerimeterRate = 0.5
        self._detector = cv2.aruco.ArucoDetector(dictionary(), parameters)
        w, h = calibration.image_size
        self._frame_shape = (h, w, 3)

    @classmethod
    def for_board(cls, board: str, calibration: CameraCalibration, **kwargs) -> BallTracker:
        """A tracker for one of the twin's boards (markers, ball radius and plate from its scene)."""
        from twin.scene import load_model

        _, info = load_model(board)
        kwargs.setdefault("plate_extent", info.plate_extent)
        return cls(calibration, board_layout(board), info.ball_radius, **kwargs)

    def track(self, frame: np.ndarray | None) -> TrackResult:
        """The ball in ``frame`` (H, W, 3) uint8 BGR; never raises for a bad frame."""
        problem = self._check_frame(frame)
        if problem:
            return TrackResult.not_seen(problem)
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        pose, n_markers, why = self._board_pose(gray)
        if pose is None:
            return TrackResult.not_seen(why, n_markers)
        R_cam_board, p_cam_board = pose
        blob = self._ball_blob(frame)
        if blob is None:
            return TrackResult.not_seen("no ball-coloured blob in the frame", n_markers)
        centre_px, area_px = blob
        K, dist = self.calibration.camera_matrix, self.calibration.dist_coeffs
        ray = cv2.undistortPoints(centre_px.reshape(1, 1, 2), K, dist).reshape(2)
        d_board = R_cam_board.T @ np.array([ray[0], ray[1], 1.0])
        p_board_cam = -R_cam_board.T @ p_cam_board
        if abs(d_board[2]) < 1e-9:
            return TrackResult.not_seen("the camera looks along the board", n_markers)
        lam = (self.ball_radius - p_board_cam[2]) / d_board[2]
        p_board_ball = p_board_cam + lam * d_board
        depth = lam  # the ray's z in the camera frame is 1, so lam is the ball's depth [m]
        if depth <= 0:
            return TrackResult.not_seen("the blob lies behind the camera", n_markers)
        r_px = 0.5 * sum(self.calibration.focal_px) * self.ball_radius / depth
        ratio = area_px / (np.pi * r_px**2)
        if not self.area_range[0] <= ratio <= self.area_range[1]:
            return TrackResult.not_seen(
                f"the blob's area is {ratio:.2f} of a whole ball's there "
                f"(accepted {self.area_range[0]}-{self.area_range[1]}): hidden, or not the ball",
                n_markers,
            )
        xy = p_board_ball[:2]
        if self.plate_extent is not None and not (
            self.plate_extent[0, 0] <= xy[0] <= self.plate_extent[0, 1]
            and self.plate_extent[1, 0] <= xy[1] <= self.plate_extent[1, 1]
        ):
            return TrackResult.not_seen(
                f"the ball at {np.round(xy, 3).tolist()} m is off the board", n_markers
            )
        return TrackResult(xy, True, "ok", n_markers)

    def _check_frame(self, frame: object) -> str:
        if frame is None:
            return "no frame"
        if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.shape != self._frame_shape:
            got = (
                f"{frame.shape} {frame.dtype}" if isinstance(frame, np.ndarray) else type(frame).__name__
            )
            return (
                f"bad frame: expected a {self._frame_shape} uint8 BGR image (the calibration's "
                f"size), got {got}"
            )
        return ""

    def _board_pose(self, gray: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray] | None, int, str]:
        corners, ids, _ = self._detector.detectMarkers(gray)
        found = [] if ids is None else [
            (int(i), c) for i, c in zip(ids.ravel(), corners) if int(i) in self._corners_by_id
        ]
        if len(found) < self.min_markers:
            return None, len(found), (
                f"saw {len(found)} of the board's {len(self.markers.ids)} markers "
                f"(need {self.min_markers})"
            )
        p_img = np.concatenate([c.reshape(4, 2) for _, c in found]).astype(np.float32)
        cv2.cornerSubPix(gray, p_img, (3, 3), (-1, -1), _SUBPIX_CRITERIA)
        p_obj = np.concatenate([self._corners_by_id[i] for i, _ in found])
        K, dist = self.calibration.camera_matrix, self.calibration.dist_coeffs
        # SQPnP finds the global optimum; IPPE, made for planar targets, picked a pose 4 deg
        # off on a level board with one corner marker hidden (1 cm error at the ball).
        ok, rvec, tvec = cv2.solvePnP(p_obj, p_img, K, dist, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            return None, len(found), "no board pose fits the markers"
        projected, _ = cv2.projectPoints(p_obj, rvec, tvec, K, dist)
        rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - p_img) ** 2, axis=1))))
        if rms > self.max_reprojection_px:
            return None, len(found), (
                f"the markers do not fit one board pose (RMS {rms:.1f} px > {self.max_reprojection_px} px)"
            )
        return (cv2.Rodrigues(rvec)[0], tvec.reshape(3)), len(found), ""

    def _ball_blob(self, frame: np.ndarray) -> tuple[np.ndarray, float] | None:
        # Coarse to fine: the largest ball-coloured blob in a 1/4-scale copy, then its outline
        # at full resolution in a window around it (a tenth of the full-frame cost).
        s = _COARSE_SCALE
        small = cv2.resize(frame, None, fx=1.0 / s, fy=1.0 / s, interpolation=cv2.INTER_NEAREST)
        coarse = _largest_blob(self.colour.mask(cv2.cvtColor(small, cv2.COLOR_BGR2HSV)))
        if coarse is None:
            return None
        x, y, w, h = cv2.boundingRect(coarse)
        h_img, w_img = frame.shape[:2]
        x0, y0 = max(s * (x - 1), 0), max(s * (y - 1), 0)
        x1, y1 = min(s * (x + w + 1), w_img), min(s * (y + h + 1), h_img)
        window = np.ascontiguousarray(frame[y0:y1, x0:x1])
        fine = _largest_blob(self.colour.mask(cv2.cvtColor(window, cv2.COLOR_BGR2HSV)))
        if fine is None:
            return None
        m = cv2.moments(fine)
        if m["m00"] <= 0:
            return None
        return np.array([x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"]]), float(m["m00"])


def _largest_blob(mask: np.ndarray) -> np.ndarray | None:
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(contours, key=cv2.contourArea) if contours else None
