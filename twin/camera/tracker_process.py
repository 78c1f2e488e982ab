"""``TrackerProcess``: the camera read and the ball tracked in a process of its own.

The tracker costs about as much per frame as a control step has to spare, and in the run's
interpreter it ran at most once per control step and behind whatever else held it (a PPO
update, the mirror, the IK). In a process (and session) of its own, at normal priority, it
tracks each frame as the camera gives it, and only the newest: a frame that came while
the last one was tracked is dropped, never tracked late. The run takes the newest result
(:meth:`TrackerProcess.take`), once, as :class:`~twin.camera.latest.LatestFrame` hands
frames: never a stale ball.

The source is opened in the tracker's process by a picklable opener (a camera device or a
video: ``functools.partial(open_source, source)``; the rendered stand-in:
``functools.partial(ProcessCamera, ...)``). Results cross in shared memory; the process's
last words, if it fails, cross a pipe. It ends with the run, SIGKILL included.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Callable

import numpy as np

from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CalibrationError, CameraError
from twin.camera.sources import FrameSource
from twin.camera.tracker import TrackResult

# Sleep between looks at a source without a new frame, and at the shared result [s].
POLL = 0.002
# The shared result's fields: a counter (odd while being written), then the newest result.
_COUNTER, _SEEN, _X, _Y, _MARKERS, _TRACKED = range(6)
_FIELDS = 6
_SHARED_DIR = "/dev/shm" if os.path.isdir("/dev/shm") else None


def _results(path: str | Path) -> np.ndarray:
    return np.memmap(path, dtype=np.float64, mode="r+", shape=(_FIELDS,))


def serve(
    opener: Callable[[], FrameSource], board: str, calibration: CameraCalibration, path: str,
    report: Connection, parent: int, name: str = "the camera",
) -> None:
    """The tracker's process: checks the source's first frame against ``calibration``, then
    tracks the newest frame until its run is gone."""
    os.setsid()  # a session of its own: Linux's autogroup shares the cores by session
    try:
        import cv2

        from twin.camera.tracker import BallTracker

        cv2.setNumThreads(1)  # one frame at a time, on one core: the cores are shared
        shared = _results(path)
        tracker = BallTracker.for_board(board, calibration)
        source = opener()
        checked = False
        try:
            while os.getppid() == parent:
                frame = source.read()
                if frame is None:
                    time.sleep(POLL)
                    continue
                if not checked:  # a calibration of another size would find the ball nowhere
                    calibration.check_frame(frame, name)
                    checked = True
                result = tracker.track(frame)
                shared[_COUNTER] += 1  # odd: being written
                shared[_SEEN] = float(result.seen)
                shared[_X], shared[_Y] = result.position_board if result.seen else (np.nan, np.nan)
                shared[_MARKERS] = result.n_markers
                shared[_TRACKED] += 1
                shared[_COUNTER] += 1  # even: whole
        finally:
            source.close()
    except KeyboardInterrupt:
        pass
    except CalibrationError as exc:  # a refusal, said as it is
        report.send((True, str(exc)))
    except BaseException as exc:  # any: its one line reaches the run
        report.send((False, f"{type(exc).__name__}: {exc}"))
    finally:
        report.close()


class TrackerProcess:
    """Opens a camera and tracks the ball in a process of its own; hands the newest result.

    Args:
        opener: Opens the frame source (called in the tracker's process; picklable).
        board: The board's name (its markers, ball and plate).
        calibration: The camera's intrinsics at the frames' resolution.
        source_name: How a refusal of the first frame names the source.
    """

    def __init__(
        self, opener: Callable[[], FrameSource], board: str, calibration: CameraCalibration,
        source_name: str = "the camera",
    ) -> None:
        handle, name = tempfile.mkstemp(prefix="twin-tracker-", dir=_SHARED_DIR)
        os.ftruncate(handle, _FIELDS * 8)
        os.close(handle)
        self._path = Path(name)
        self._shared = _results(self._path)
        context = multiprocessing.get_context("spawn")  # no copy of this process's threads
        self._report, child = context.Pipe(duplex=False)
        self._process = context.Process(
            target=serve, args=(opener, board, calibration, name, child, os.getpid(), source_name),
            name="twin-tracker", daemon=True,
        )
        self._process.start()
        child.close()
        self._taken = 0.0
        self._why: str | None = None
        self._refused = False

    @property
    def frames(self) -> int:
        """Frames tracked so far."""
        return int(self._shared[_TRACKED])

    def _check(self) -> None:
        if self._why is None and self._report.poll():
            try:
                self._refused, self._why = self._report.recv()
            except EOFError:
                pass
        if self._why is None and not self._process.is_alive():
            self._why = f"exit code {self._process.exitcode}"
        if self._why is not None:
            raise CameraError(f"the ball tracker's process stopped: {self._why}")

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Waits for the first tracked frame.

        Raises:
            CameraError: The camera did not open or gave no frame; one line says why.
        """
        end = time.monotonic() + timeout
        while self.frames == 0:
            try:
                self._check()
            except CameraError as exc:
                if self._refused:
                    raise CalibrationError(self._why) from exc
                raise CameraError(f"the camera did not open: {self._why}") from exc
            if time.monotonic() > end:
                raise CameraError(f"the camera gave no frame within {timeout:g} s")
            time.sleep(POLL)

    def wait_new(self, frames: int = 1, timeout: float = 2.0) -> bool:
        """Waits until ``frames`` more frames were tracked (not taking them); False after
        ``timeout`` [s] or if the process stopped."""
        end, target = time.monotonic() + timeout, self.frames + frames
        while self.frames < target:
            if time.monotonic() > end or not self._process.is_alive():
                return False
            time.sleep(POLL)
        return True

    def take(self) -> TrackResult | None:
        """The newest frame's result once, or None while no frame was tracked since.

        Raises:
            CameraError: The tracker's process stopped; the message gives its last words.
        """
        for _ in range(100):  # a result being written is whole a few microseconds later
            count = float(self._shared[_COUNTER])
            if count % 2 == 0:
                seen, x, y, markers = (float(v) for v in self._shared[_SEEN:_TRACKED])
                if float(self._shared[_COUNTER]) == count:
                    break
        else:
            return None
        if count == self._taken:
            self._check()
            return None
        self._taken = count
        if seen:
            return TrackResult(np.array([x, y]), True, "ok", int(markers))
        return TrackResult.not_seen("not seen", int(markers))

    def close(self) -> None:
        """Ends the process; idempotent."""
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5.0)
            if self._process.is_alive():
                self._process.kill()
                self._process.join()
        self._report.close()
        self._path.unlink(missing_ok=True)

    def __enter__(self) -> "TrackerProcess":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
