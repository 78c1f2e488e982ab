"""The ``sim`` camera of a hardware run, in a process of its own.

Rendering a frame with software OpenGL holds the interpreter for longer than the CAN link's
50 ms feedback timeout (the figures: docs/speed.md). In the run's process that would stall
the run's loop and its calls to the CAN link, so the camera renders in its own process, as
a real camera's driver works beside the run: it receives the world's state stream
(:class:`~twin.hardware.world.WorldStream`), renders each new state once into shared memory,
and :class:`ProcessCamera` hands the frames to the run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from twin.camera.sources import FrameSource
from twin.hardware.errors import HardwareError

# Sleep of the camera process between looks at the stream [s].
POLL = 0.002
# Where the shared frame lives: memory, where the machine has it.
_SHARED_DIR = "/dev/shm" if os.path.isdir("/dev/shm") else None


def _frame_file(path: str | Path, width: int, height: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """The shared file's views: a frame counter (odd while a frame is being written) and the frame."""
    memory = np.memmap(path, dtype=np.uint8, mode=mode, shape=(8 + width * height * 3,))
    return memory[:8].view(np.uint64), memory[8:].reshape(height, width, 3)


def main(argv: list[str] | None = None) -> None:
    """The camera process: renders each new world state of the stream into the shared file."""
    parser = argparse.ArgumentParser(prog="python -m twin.hardware.camera_process")
    parser.add_argument("board")
    parser.add_argument("host")
    parser.add_argument("port", type=int)
    parser.add_argument("frame_file")
    parser.add_argument("width", type=int)
    parser.add_argument("height", type=int)
    parser.add_argument("parent", type=int, help="the run's pid: the camera ends with it")
    args = parser.parse_args(argv)
    import mujoco

    import twin
    from twin.camera.sources import SimCamera
    from twin.hardware.world import RemoteWorld

    counter, frame = _frame_file(args.frame_file, args.width, args.height, "r+")
    env = twin.load(args.board)
    world = RemoteWorld(env, (args.host, args.port), args.board)
    camera = SimCamera(env.physics, width=args.width, height=args.height)
    step = -1
    while os.getppid() == args.parent:
        if world.error is not None:
            raise world.error
        copied = world.copy_state(env.physics.data.ptr, step)
        if copied is None:
            time.sleep(POLL)
            continue
        step = copied
        mujoco.mj_kinematics(env.physics.model.ptr, env.physics.data.ptr)
        image = camera.read()
        counter[0] += 1  # odd: being written
        frame[:] = image
        counter[0] += 1  # even: whole
    # The run is gone (killed: it did not close this camera), and with it the frame's reader.
    Path(args.frame_file).unlink(missing_ok=True)


class ProcessCamera(FrameSource):
    """Frames rendered by a camera process from the world stream at ``address``.

    Args:
        board: The board of the world (the process loads its own copy to render).
        address: The world stream's (host or group, port).
        width, height: Frame size [px].
    """

    def __init__(self, board: str, address: tuple[str, int], width: int = 640, height: int = 480) -> None:
        self.width, self.height = width, height
        handle, name = tempfile.mkstemp(prefix="twin-camera-", dir=_SHARED_DIR)
        os.ftruncate(handle, 8 + width * height * 3)
        os.close(handle)
        self._path = Path(name)
        self._counter, self._frame = _frame_file(self._path, width, height, "r+")
        # Its words go to a file, not a pipe: a pipe nobody reads fills and stops the process.
        self._log = tempfile.TemporaryFile(mode="w+")
        # At normal priority, in a session of its own (Linux's autogroup shares the cores
        # between sessions first): the renderer stands in for a camera, which a busy PC
        # does not slow down; a lowered priority starved it beside busy processes
        # (docs/hardware.md).
        self._process = subprocess.Popen(
            [sys.executable, "-m", "twin.hardware.camera_process", board, address[0],
             str(address[1]), name, str(width), str(height), str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._log, text=True,
            start_new_session=True,
        )
        self._seen = 0

    def read(self) -> np.ndarray | None:
        """The newest frame once, or None while none is new.

        Raises:
            HardwareError: The camera process ended; the message gives its last words.
        """
        count = int(self._counter[0])
        if count == self._seen or count % 2:
            if self._process.poll() is not None:
                self._log.seek(0)
                lines = self._log.read().strip().splitlines()
                why = lines[-1] if lines else f"exit code {self._process.returncode}"
                raise HardwareError(f"the sim camera's process stopped: {why}")
            return None
        frame = self._frame.copy()
        if int(self._counter[0]) != count:
            return None  # overwritten while copying: the next one is whole
        self._seen = count
        return frame

    def close(self) -> None:
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
        self._log.close()
        self._path.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
