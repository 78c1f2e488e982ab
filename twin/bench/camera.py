"""The tracker against the twin's ground truth: ``tracker_frame_ms`` and ``tracker_error_mm``;
and its rate in a process of its own beside two busy processes: ``tracker_hz_loaded``.

The twin's overhead camera renders the board at random tilts (up to the task's largest,
15 deg on each axis) with the ball at random places on it; the tracker, given the
camera's exact intrinsics, reports the ball, and the figures are the median time per
640 x 480 frame (tracking only, one OpenCV thread on one core) and the median distance
to the true position in the board frame (a frame without the ball counts as infinitely
far). The frames have shadows, as a real room has.

``tracker_hz_loaded``: the same frames, rendered beforehand, given at a camera's 30 Hz to a
:class:`~twin.camera.tracker_process.TrackerProcess` while two processes spin at normal
priority (``python -c 'while True: pass'``); the figure is the frames tracked per second
over :data:`LOADED_SECONDS`. The renderer is left out: it stands in for a camera, which
gives its frames whatever the PC does.
"""

from __future__ import annotations

import contextlib
import functools
import subprocess
import sys
import time
from typing import Iterator

import cv2
import mujoco
import numpy as np
from dm_control.rl import control

from twin.camera.sources import FrameSource, SimCamera
from twin.camera.tracker import BallTracker
from twin.camera.tracker_process import TrackerProcess
from twin.scene import BOARDS

# A camera's frame rate [Hz] and how long the loaded rate is measured [s].
CAMERA_HZ = 30.0
LOADED_SECONDS = 10.0
# Busy processes beside the tracker (the load: two, at normal priority).
BUSY_PROCESSES = 2


def stage(env: control.Environment, angles: np.ndarray, p_board_ball: np.ndarray) -> None:
    """Puts the board at ``angles`` (roll, pitch) [rad] and the ball resting at ``p_board_ball``.

    Sets the state directly (board, ball and the human's hand, which holds the board's
    edge) and recomputes the kinematics; the arm keeps its pose, it is off the board.
    """
    physics, task = env.physics, env.task
    m, d = physics.model.ptr, physics.data.ptr
    p_wb, R_wb = task.geometry.T_world_board(np.asarray(angles, dtype=float))
    q_wb = np.zeros(4)
    mujoco.mju_mat2Quat(q_wb, R_wb.reshape(-1))
    board = m.jnt_qposadr[m.joint("board").id]
    ball = m.jnt_qposadr[m.joint("ball").id]
    d.qpos[board : board + 7] = np.concatenate([p_wb, q_wb])
    p_board = np.array([p_board_ball[0], p_board_ball[1], task.info.ball_radius])
    d.qpos[ball : ball + 7] = np.concatenate([p_wb + R_wb @ p_board, [1.0, 0.0, 0.0, 0.0]])
    d.mocap_pos[0] = p_wb + R_wb @ task.info.p_board_human_grip
    d.mocap_quat[0] = q_wb
    mujoco.mj_forward(m, d)


def random_views(
    board: str, n: int, seed: int = 0, margin: float = 0.01
) -> Iterator[tuple[control.Environment, np.ndarray]]:
    """(env, true (x, y) [m]) for ``n`` random board tilts and ball places on ``board``.

    The ball stays ``margin`` [m] inside the region its centre can reach on the board.
    """
    import twin

    env = twin.load(board, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    info = env.task.info
    lo = info.ball_extent[:, 0] + margin
    # The open board's ball extent runs to its open edges, where the ball falls.
    hi = np.minimum(info.ball_extent[:, 1], info.plate_extent[:, 1] - info.ball_radius) - margin
    for _ in range(n):
        angles = rng.uniform(-env.task.max_tilt, env.task.max_tilt, size=2)
        xy = rng.uniform(lo, hi)
        stage(env, angles, xy)
        yield env, xy


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def bench_tracker(
    frames_per_board: int = 20, shadows: bool = True, loaded_seconds: float = LOADED_SECONDS
) -> dict[str, float]:
    from twin.bench.loop import one_core

    times, errors = [], []
    for board in BOARDS:
        camera = None
        for env, xy in random_views(board, frames_per_board, seed=1):
            if camera is None:
                camera = SimCamera(env.physics, shadows=shadows)
                tracker = BallTracker.for_board(board, camera.calibration())
            frame = camera.read()
            with one_core(), one_thread():
                t0 = time.perf_counter()
                result = tracker.track(frame)
                times.append(time.perf_counter() - t0)
            errors.append(np.linalg.norm(result.position_board - xy) if result.seen else np.inf)
        camera.close()
    return {
        "tracker_frame_ms": 1e3 * float(np.median(times)),
        "tracker_error_mm": 1e3 * float(np.median(errors)),
        "tracker_hz_loaded": tracker_rate_loaded(seconds=loaded_seconds),
    }


class PacedFrames(FrameSource):
    """Frames given back at a camera's pace, the newest due one each read (older ones are
    dropped, as a camera's driver drops what nobody read); None until the next is due."""

    def __init__(self, frames: list[np.ndarray], rate_hz: float) -> None:
        self.frames, self.period = frames, 1.0 / rate_hz
        self._start = time.monotonic()
        self._given = -1

    def read(self) -> np.ndarray | None:
        due = int((time.monotonic() - self._start) / self.period)
        if due == self._given:
            return None
        self._given = due
        return self.frames[due % len(self.frames)]

    def close(self) -> None:
        pass


@contextlib.contextmanager
def busy_processes(n: int = BUSY_PROCESSES) -> Iterator[None]:
    """``n`` processes that spin at normal priority until the block ends."""
    spinning = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for process in spinning:
            process.kill()
            process.wait()


def tracker_rate_loaded(board: str = "walled", seconds: float = LOADED_SECONDS) -> float:
    """Frames a :class:`TrackerProcess` tracks per second beside :data:`BUSY_PROCESSES`
    busy processes, given rendered frames at :data:`CAMERA_HZ` [Hz]."""
    frames, camera = [], None
    for env, _ in random_views(board, 10, seed=1):
        camera = camera or SimCamera(env.physics, shadows=True)
        frames.append(camera.read())
    calibration = camera.calibration()
    camera.close()
    opener = functools.partial(PacedFrames, frames, CAMERA_HZ)
    with TrackerProcess(opener, board, calibration) as tracker, busy_processes():
        tracker.wait_ready()
        time.sleep(1.0)  # the busy processes under way
        start, t0 = tracker.frames, time.monotonic()
        time.sleep(seconds)
        return (tracker.frames - start) / (time.monotonic() - t0)
