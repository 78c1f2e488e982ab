"""Where frames come from: a real camera or video file, or the twin's own rendering.

Every source returns BGR ``uint8`` frames of shape (height, width, 3), OpenCV's layout,
from :meth:`FrameSource.read`, or None when no frame could be had (end of a video, a
camera that dropped out). Sources are context managers.
"""

from __future__ import annotations

import abc
import contextlib
import os
import sys
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
from dm_control import mujoco as dm_mujoco

from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CameraError
from twin.errors import UnknownNameError
from twin.inputs import check_input_file
from twin.opengl import rendering_failed, require_rendering


@contextlib.contextmanager
def _quiet_opencv() -> Iterator[None]:
    """OpenCV's own log at errors only while the block runs."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


class FrameSource(abc.ABC):
    """A stream of BGR frames."""

    @abc.abstractmethod
    def read(self) -> np.ndarray | None:
        """The next frame (H, W, 3) uint8 BGR, or None if there is none."""

    def close(self) -> None:
        """Releases the device; reading afterwards returns None."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class VideoSource(FrameSource):
    """A camera device (by index) or a video file, read with :class:`cv2.VideoCapture`.

    Raises:
        CameraError: if the device or file cannot be opened.
    """

    def __init__(self, device_or_path: int | str | os.PathLike) -> None:
        if isinstance(device_or_path, (int, np.integer)):
            what = f"camera device {int(device_or_path)}"
            with _quiet_opencv():  # a missing device is reported once, below, not by OpenCV's warnings
                self.capture = cv2.VideoCapture(int(device_or_path))
            hint = "is it connected, and is it /dev/video* readable by this user?"
        else:
            path = Path(device_or_path)
            what = f"video file {str(path)!r}"
            # Named for what it is (a FIFO, a device, a loop) and never opened if not a file:
            # OpenCV would block on a FIFO and read /dev/zero for ever.
            check_input_file(path, "Video file", sys.maxsize, "give a video file, a camera index or sim", CameraError)
            self.capture = cv2.VideoCapture(str(path))
            hint = "is it a video OpenCV can decode?"
        if not self.capture.isOpened():
            self.capture.release()
            raise CameraError(f"Cannot open {what}; {hint}")
        self.name = what
        self._hint = hint
        self._is_file = not isinstance(device_or_path, (int, np.integer))
        self._frames = 0

    def read(self) -> np.ndarray | None:
        """The next frame, or None while a device has none yet.

        Raises:
            CameraError: A video file that gives not even a first frame (broken).
        """
        ok, frame = self.capture.read()
        if not ok and self._is_file and self._frames == 0:
            raise CameraError(f"Cannot read a first frame from {self.name}; {self._hint}")
        self._frames += bool(ok)
        return frame if ok else None

    def close(self) -> None:
        self.capture.release()


class SimCamera(FrameSource):
    """Renders a camera of the twin (headless with ``MUJOCO_GL=egl``) from ``physics``.

    Each :meth:`read` shows the physics' current state. Shadows are off by default: with
    software OpenGL they triple the rendering time, and the tracker does not need them.

    Args:
        physics: The twin's physics (``env.physics``).
        camera: Name of a camera of the model.
        width, height: Frame size [px]; at most the model's offscreen buffer
            (``<visual><global offwidth offheight>``).
        shadows: Whether to render shadows.

    Raises:
        UnknownNameError: (a ValueError) if the model has no camera of that name.
        CameraError: if the frame is larger than the offscreen buffer.
    """

    def __init__(
        self,
        physics: dm_mujoco.Physics,
        camera: str = "overhead",
        width: int = 640,
        height: int = 480,
        shadows: bool = False,
    ) -> None:
        require_rendering("The simulated camera")
        model = physics.model.ptr
        names = [model.camera(i).name for i in range(model.ncam)]
        if camera not in names:
            raise UnknownNameError("camera", camera, names)
        buffer = (model.vis.global_.offwidth, model.vis.global_.offheight)
        if width > buffer[0] or height > buffer[1]:
            raise CameraError(
                f"A {width}x{height} frame does not fit the model's {buffer[0]}x{buffer[1]} offscreen "
                "buffer; raise <visual><global offwidth offheight> or ask for a smaller frame."
            )
        self.physics = physics
        self.camera_id = names.index(camera)
        self.width, self.height = int(width), int(height)
        self._camera = dm_mujoco.Camera(physics, height=self.height, width=self.width, camera_id=camera)
        self._flags = {"shadow": bool(shadows)}

    def calibration(self) -> CameraCalibration:
        """The exact intrinsics of the rendered camera (from its fovy; no distortion)."""
        fovy = float(self.physics.model.ptr.cam_fovy[self.camera_id])
        return CameraCalibration.from_fovy(fovy, self.width, self.height)

    def read(self) -> np.ndarray | None:
        if self._camera is None:
            return None
        try:
            rgb = self._camera.render(render_flag_overrides=self._flags)
        except (RuntimeError, ImportError, AttributeError) as exc:  # dm_control's and PyOpenGL's
            raise rendering_failed("The simulated camera", exc) from exc
        return np.ascontiguousarray(rgb[:, :, ::-1])

    def close(self) -> None:
        if self._camera is not None:
            self._camera._scene.free()  # dm_control's Physics.render frees it the same way
            self._camera = None


SIM = "sim"


def parse_source(text: str) -> str | int | Path:
    """A command-line source: ``"sim"`` (the twin's rendering), a device index, or a video path."""
    text = text.strip()
    if text == SIM:
        return SIM
    if text.isdigit():
        return int(text)
    return Path(text)


def open_source(
    source: str | int | Path, physics: dm_mujoco.Physics | None = None, **sim_kwargs
) -> FrameSource:
    """The :class:`FrameSource` for a parsed ``source``; ``"sim"`` renders ``physics``.

    Raises:
        CameraError: if the device or file cannot be opened, or ``"sim"`` has no physics.
    """
    if source == SIM:
        if physics is None:
            raise CameraError("The 'sim' camera renders the twin and needs its physics.")
        return SimCamera(physics, **sim_kwargs)
    return VideoSource(source)
