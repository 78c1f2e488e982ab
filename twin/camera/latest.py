"""``LatestFrame``: a camera read in a thread of its own, handing a loop only fresh frames."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from twin.camera.errors import CameraError
from twin.camera.sources import FrameSource
from twin.errors import TwinError

# Sleep of the reader between looks at a source that had no new frame [s].
POLL = 0.005


def _reason(error: BaseException) -> str:
    """A camera error says what is wrong itself; anything else is named by its type."""
    return str(error) if isinstance(error, TwinError) else repr(error)


class LatestFrame:
    """Reads a camera in its own thread and hands the control loop only fresh frames.

    The source is opened in the reader thread. A camera delivers frames at its own pace (a
    webcam at 30 Hz, the rendered stand-in as fast as it renders); a 20 Hz loop must not
    wait for one. :meth:`take` returns the newest frame once, and None when no new frame
    came since the last take, so the loop never tracks the same picture twice (never a
    stale ball).

    Args:
        open_source: Opens the camera (called in the reader thread).
    """

    def __init__(self, open_source: Callable[[], FrameSource]) -> None:
        self._open = open_source
        self.source: FrameSource | None = None
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._fresh = False
        self._running = True
        self.frames = 0
        self.error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="LatestFrame", daemon=True)
        self._thread.start()

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Waits for the first frame. Opening a camera (an OpenGL context, a device) can
        hold the interpreter for a while, so a loop with timing of its own waits first.

        Raises:
            CameraError: The camera did not open or gave no frame; one line says why.
        """
        if not self._ready.wait(timeout) and self.error is None:
            raise CameraError(f"the camera gave no frame within {timeout:g} s")
        if self.error is not None:
            raise CameraError(f"the camera did not open: {_reason(self.error)}") from self.error

    def _run(self) -> None:
        try:
            # Opened here: an OpenGL context belongs to the thread that made it.
            self.source = self._open()
            while self._running:
                frame = self.source.read()
                if frame is None:
                    time.sleep(POLL)
                    continue
                with self._lock:
                    self._frame, self._fresh = frame, True
                    self.frames += 1
                self._ready.set()
        except BaseException as exc:  # reported by the loop that takes frames
            self.error = exc
            self._ready.set()
        finally:
            if self.source is not None:
                self.source.close()  # in this thread, which owns its OpenGL context

    def wait_new(self, frames: int = 1, timeout: float = 2.0) -> bool:
        """Waits until ``frames`` more frames came (not taking them); False after ``timeout``
        [s]. A loop that just changed the scene waits so for a frame that shows it (a
        frame read now may have been taken before the change)."""
        end = time.monotonic() + timeout
        target = self.frames + frames
        while self.frames < target and self.error is None:
            if time.monotonic() > end:
                return False
            time.sleep(POLL)
        return self.error is None

    def take(self) -> np.ndarray | None:
        """The newest frame once, or None while none is new.

        Raises:
            CameraError: The camera stopped; the message says why.
        """
        if self.error is not None:
            raise CameraError(f"the camera stopped: {_reason(self.error)}") from self.error
        with self._lock:
            if not self._fresh:
                return None
            self._fresh = False
            return self._frame

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)

    def __enter__(self) -> "LatestFrame":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
