"""``KinovaProcess``: :class:`~robots.mico.kinova.arm.KinovaMico` in a process of its own.

The 100 Hz stream, its checks and its hold then run in an interpreter that does nothing
else: nothing the run's process does (a PPO update, rendering, the camera tracker, garbage
collection) delays a velocity point, and between a session's episodes the stream's process
holds the arm while the learner's works. The pattern is :mod:`robots.mico.io_process`'s for
CAN (:class:`~robots.mico.io_process.LinkProcess`, reused here): a fresh interpreter
(``python -m robots.mico.kinova.process``) owns Kinova's library and the arm, the run's process
sends it one request per call over a pipe, and :meth:`KinovaProcess.stop` is a SIGUSR1 (no
lock, safe in a signal handler).

The stream's process ends with its parent: when the pipe closes (the kernel closes it when the
parent dies, SIGKILL included) or its parent changes, it ramps the arm to rest, releases
control and closes the library. If it dies itself, the next call raises
:class:`~robots.mico.errors.IOProcessLost`; the base stops the arm once its points run out (a
point holds one 10 ms cycle).
"""

from __future__ import annotations

import signal
import sys
import threading
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from robots.mico.arm import Arm, JointState
from robots.mico.errors import IOProcessLost, NotConnectedError
from robots.mico.io_process import ANSWER_WAIT, LinkProcess, _pack_error, answer_requests
from robots.mico.kinova.config import KinovaArmConfig
from robots.mico.kinova.sdk import check_library

# What each answer carries of the arm, for KinovaProcess's attributes.
STATUS = ("points_sent", "fifo_count", "firmware", "shutdown_errors")
# Longest a connect may take in the stream's process [s]: InitAPI's retries and the first readings.
CONNECT_WAIT = 10.0


def _status(arm: Any) -> dict[str, Any]:
    return {name: getattr(arm, name) for name in STATUS}


class StreamProcess(LinkProcess):
    """The run's side of the stream's process: :class:`LinkProcess` on Kinova's arm."""

    module = "robots.mico.kinova.process"

    def __init__(self, config: KinovaArmConfig, answer_wait: float = ANSWER_WAIT) -> None:  # noqa: D107
        self.config = config  # type: ignore[assignment]
        self.answer_wait = answer_wait
        self.process = None
        self._conn = None
        self._lock = threading.Lock()
        self.status = {}
        self._lost = None

    def _lost_error(self, how: str, what: str) -> IOProcessLost:
        assert self.process is not None
        return IOProcessLost(
            f"the Kinova stream's process (pid {self.process.pid}) {how} ({what}); the base stops "
            "the arm once its points run out (a point holds 10 ms)."
        )


class KinovaProcess(Arm):
    """The real MICO through Kinova's USB command layer, streamed from a process of its own.

    Args:
        config: As :class:`~robots.mico.kinova.arm.KinovaMico`'s.

    Raises:
        KinovaSdkMissing: The library path is refused (at construction: before any arm moves).

    Attributes:
        points_sent, fifo_count, firmware, shutdown_errors: As KinovaMico's, from the stream
            process's last answer.
    """

    backend = "kinova"

    def __init__(self, config: KinovaArmConfig = KinovaArmConfig()) -> None:
        check_library(config.library)
        self.config = config
        self.feedback_timeout = config.feedback_timeout
        self.control_dt = config.control_dt
        self._process: StreamProcess | None = None
        self._status: dict[str, Any] = {"points_sent": 0, "fifo_count": 0, "firmware": "", "shutdown_errors": []}

    def __getattr__(self, name: str) -> Any:
        if name in STATUS:
            if self._process is not None and self._process.status:
                self._status = self._process.status
            return self._status[name]
        raise AttributeError(name)

    @property
    def pid(self) -> int | None:
        """The stream's process's pid while connected."""
        return None if self._process is None else self._process.pid

    @property
    def is_connected(self) -> bool:
        return self._process is not None

    def _call(self, method: str, *args: Any, timeout: float = 0.0) -> Any:
        if self._process is None:
            raise NotConnectedError("KinovaProcess is not connected; call connect() first.")
        return self._process.call(method, *args, timeout=timeout)

    def connect(self) -> None:
        """Starts the stream's process, and there connects the arm (KinovaMico.connect).

        Raises:
            IOProcessLost: The process did not start.
            MicoError: What KinovaMico's connect raised.
        """
        if self._process is not None:
            return
        process = StreamProcess(self.config)
        process.start()
        self._process = process
        try:
            self._call("connect", timeout=CONNECT_WAIT)
        except BaseException:
            self.disconnect()
            raise

    def read_state(self) -> JointState:
        return self._call("read_state")

    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        return self._call("send_targets", np.asarray(q_target))

    def stop(self) -> None:
        """Asks the stream's process to ramp the arm to rest; safe in a signal handler."""
        if self._process is not None:
            self._process.stop()

    def command_intervals(self) -> np.ndarray:
        return self._call("command_intervals")

    def recording_meta(self) -> dict[str, str]:
        return self._call("recording_meta")

    def disconnect(self) -> None:
        """Disconnects the arm in the stream's process and ends it; idempotent."""
        process = self._process
        if process is None:
            return
        try:
            process.call("disconnect", timeout=CONNECT_WAIT)
        except IOProcessLost:
            pass  # gone: the base stops the arm without points
        finally:
            self._status = dict(process.status) or self._status
            process.close()
            self._process = None


def serve(conn: Connection, parent_pid: int) -> None:
    """The stream's process: one request, one answer, until the parent is gone."""
    from robots.mico.kinova.arm import KinovaMico

    try:
        arm = KinovaMico(conn.recv())
    except Exception as exc:  # the library refused here: the caller's to raise
        conn.send(("error", _pack_error(exc), {}))
        return
    signal.signal(signal.SIGUSR1, lambda signum, frame: arm.stop())
    conn.send(("ok", None, _status(arm)))
    answer_requests(conn, parent_pid, arm, _status)


def main(argv: list[str]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's: it stops the arm itself
    serve(Connection(int(argv[0])), int(argv[1]))


if __name__ == "__main__":
    main(sys.argv[1:])
