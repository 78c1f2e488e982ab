"""Camera intrinsics: :class:`CameraCalibration`, saved and loaded as JSON.

Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0), u to the
right, v down. The file (written by ``twin calibrate-camera``) looks like::

    {"format": "twin-camera-calibration", "version": 1, "image_size": [640, 480],
     "camera_matrix": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "dist_coeffs": [k1, k2, p1, p2, k3],
     "rms_px": 0.12}
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np

from twin.camera.errors import CalibrationError
from twin.inputs import MiB, read_input_file
from twin.outputs import check_output_file, write_atomic

# A calibration is a few hundred bytes of JSON.
MAX_CALIBRATION_BYTES = MiB

FORMAT = "twin-camera-calibration"
VERSION = 1
# OpenCV's distortion coefficients of real lenses are of order 1 (k1 about -0.3 for a
# webcam, tens for a rational fisheye model); larger ones are a damaged file.
MAX_DISTORTION = 1e3


@dataclasses.dataclass(frozen=True, eq=False)  # arrays have no single truth value
class CameraCalibration:
    """Pinhole intrinsics and lens distortion of one camera at one resolution.

    Attributes:
        camera_matrix: (3, 3) ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` [px].
        dist_coeffs: OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...]).
        image_size: (width, height) [px] of the frames this calibration is for.
        rms_px: Reprojection error of the calibration [px], None if not calibrated.
    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int]
    rms_px: float | None = None

    def __post_init__(self) -> None:
        K = np.asarray(self.camera_matrix, dtype=float)
        dist = np.asarray(self.dist_coeffs, dtype=float).reshape(-1)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CalibrationError(
                f"camera_matrix must be a finite 3x3 matrix with positive focal lengths, got {K.tolist()}."
            )
        if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise CalibrationError(
                f"dist_coeffs must be 4, 5, 8, 12 or 14 finite numbers, got {dist.tolist()}."
            )
        if np.any(np.abs(dist) > MAX_DISTORTION):
            raise CalibrationError(
                f"dist_coeffs must each be at most {MAX_DISTORTION:g} in size (a lens, even a fisheye, "
                f"needs far less), got {dist.tolist()}; calibrate the camera again (twin calibrate-camera)."
            )
        size = tuple(int(s) for s in self.image_size)
        if len(size) != 2 or min(size) <= 0:
            raise CalibrationError(f"image_size must be (width, height) > 0 [px], got {self.image_size!r}.")
        if not (0 <= K[0, 2] <= size[0] and 0 <= K[1, 2] <= size[1]):
            raise CalibrationError(
                f"the principal point ({K[0, 2]:g}, {K[1, 2]:g}) px lies outside the {size[0]}x{size[1]} px "
                "image; camera_matrix and image_size are of different cameras or resolutions."
            )
        object.__setattr__(self, "camera_matrix", K)
        object.__setattr__(self, "dist_coeffs", dist)
        object.__setattr__(self, "image_size", size)

    def check_frame(self, frame: np.ndarray, source: str) -> None:
        """Refuses ``frame`` (height, width[, 3]) of another size than :attr:`image_size`:
        the tracker would find the ball in none of them.

        Raises:
            CalibrationError: Naming both sizes.
        """
        height, width = np.shape(frame)[:2]
        if (width, height) != self.image_size:
            w, h = self.image_size
            raise CalibrationError(
                f"the calibration is for {w}x{h} px frames but {source} gives {width}x{height} px; "
                f"calibrate this camera at {width}x{height} (twin calibrate-camera) or set it to {w}x{h}."
            )

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int) -> CameraCalibration:
        """The ideal pinhole of a MuJoCo camera: vertical field of view [deg], no distortion.

        MuJoCo's principal point is the image centre; OpenCV counts pixel centres from 0,
        so it sits at ((width - 1) / 2, (height - 1) / 2).
        """
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K, np.zeros(5), (width, height))

    @property
    def focal_px(self) -> tuple[float, float]:
        """(fx, fy) [px]."""
        return float(self.camera_matrix[0, 0]), float(self.camera_matrix[1, 1])

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "image_size": list(self.image_size),
            "camera_matrix": self.camera_matrix.tolist(),
            "dist_coeffs": self.dist_coeffs.tolist(),
            "rms_px": self.rms_px,
        }

    @classmethod
    def from_json(cls, data: object, source: str = "calibration") -> CameraCalibration:
        """Raises CalibrationError naming ``source`` and what is wrong with ``data``."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CalibrationError(f"{source} is not a camera calibration (expected \"format\": {FORMAT!r}).")
        if data.get("version") != VERSION:
            raise CalibrationError(
                f"{source} has version {data.get('version')!r}; this twin reads version {VERSION}."
            )
        missing = [k for k in ("image_size", "camera_matrix", "dist_coeffs") if k not in data]
        if missing:
            raise CalibrationError(f"{source} lacks {', '.join(missing)}.")
        rms = data.get("rms_px")
        try:
            return cls(
                np.array(data["camera_matrix"], dtype=float),
                np.array(data["dist_coeffs"], dtype=float),
                tuple(data["image_size"]),
                None if rms is None else float(rms),
            )
        except CalibrationError as exc:
            raise CalibrationError(f"{source}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise CalibrationError(f"{source} holds a value of the wrong type: {exc}.") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the JSON file atomically (a reader never sees half a file, and a failed
        write leaves no temporary file).

        Raises:
            OutputPathError: If ``path`` is a folder or its folder cannot be written.
        """
        path = check_output_file(path, "Camera calibration")
        return write_atomic(path, (json.dumps(self.to_json(), indent=2) + "\n").encode(), "Camera calibration")

    @classmethod
    def load(cls, path: str | os.PathLike) -> CameraCalibration:
        """Reads a file written by :meth:`save`.

        Raises:
            CalibrationError: if the file is missing, not JSON, or not a valid calibration.
        """
        data = read_input_file(
            path, "Camera calibration", MAX_CALIBRATION_BYTES,
            "give the JSON file `twin calibrate-camera` wrote", CalibrationError,
        )
        try:
            data = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CalibrationError(f"Camera calibration {str(path)!r} is not valid JSON: {exc}.") from None
        return cls.from_json(data, source=f"Camera calibration {str(path)!r}")
