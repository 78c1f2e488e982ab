"""The CAN I/O process: a :class:`~robots.mico.can_link.CanLink` in a small process of its own.

The link's loop (feedback, PC heartbeat, the feedback watch, the safety clamps) then runs in
an interpreter that does nothing else: nothing the run's process does (a PPO update,
rendering, the camera tracker, garbage collection, a thread holding the GIL) delays a frame.
The python-can bus lives in that process; the run's process talks to it over a pipe.

* :class:`LinkProcess` (the run's side) starts ``python -m robots.mico.io_process`` (a fresh
  interpreter, as multiprocessing's ``spawn`` makes: safe in a process with threads, OpenGL
  contexts or torch), sends it the link's arguments and then one request per call
  (``connect``, ``read_state``, ``send_targets``, ...); each answer carries the link's
  counters. :meth:`LinkProcess.stop` sends SIGUSR1: no lock, no pipe, safe in a signal
  handler while another call is under way.
* The I/O process ends with its parent: when the pipe closes (the kernel closes it when the
  parent dies, SIGKILL included) or its parent changes (:data:`PARENT_POLL`), it stops the
  arm and closes the bus. It ignores SIGINT: Ctrl-C is the run's to handle (it stops the
  arm through :meth:`LinkProcess.stop`).
* If the I/O process dies, the next call raises :class:`~robots.mico.errors.IOProcessLost`
  after the run's process has sent StopServo on a bus of its own (best effort; the gateway
  also stops the servos without the PC heartbeat).
"""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import threading
from multiprocessing.connection import Connection, Pipe
from pathlib import Path
from typing import Any

import can

from robots.mico import protocol as p
from robots.mico.bus import favour_io_threads, open_bus
from robots.mico.config import CanArmConfig
from robots.mico.errors import IOProcessLost, MicoError

# Longest wait for a new I/O process to import and say it is ready [s] (a fresh interpreter
# importing numpy and python-can on busy cores).
START_TIMEOUT = 30.0
# Longest wait for an answer beyond the call's own timeout [s]: an I/O process that does not
# answer in this long is taken for lost.
ANSWER_WAIT = 1.0
# How often the I/O process looks whether its parent is still the one that started it [s].
PARENT_POLL = 0.1
# The folder that holds the ``robots`` package.
_ROOT = Path(__file__).resolve().parents[2]
# The link's counters each answer carries, for CanMico's attributes.
STATUS = ("arm_holding", "replies", "saturated_readings", "is_realtime")


def _status(link: Any) -> dict[str, Any]:
    return {name: getattr(link, name) for name in STATUS}


def _pack_error(exc: BaseException) -> tuple[str, str, tuple, dict]:
    """An exception as picklable parts: an error with its own ``__init__`` arguments
    (CanConnectionError) would not unpickle from ``exc.args``."""
    return type(exc).__module__, type(exc).__qualname__, exc.args, dict(vars(exc))


def _unpack_error(packed: tuple[str, str, tuple, dict]) -> BaseException:
    module, name, args, attributes = packed
    try:
        cls = getattr(importlib.import_module(module), name)
        error = cls.__new__(cls)
    except (ImportError, AttributeError, TypeError):
        return MicoError(f"the CAN I/O process failed: {name}: {'; '.join(map(str, args))}")
    error.args = args
    vars(error).update(attributes)
    return error


class LinkProcess:
    """A :class:`~robots.mico.can_link.CanLink` in a process of its own, called over a pipe.

    Args:
        config: The link's configuration (sent to the I/O process; its bus is also the
            one this process stops the arm on when the I/O process is gone).
        answer_wait: Longest wait for an answer beyond a call's own timeout [s].
    """

    # The module the I/O process runs (``python -m``); a subclass serves another link.
    module = "robots.mico.io_process"

    def __init__(
        self, config: CanArmConfig, answer_wait: float = ANSWER_WAIT
    ) -> None:
        self.config = config
        self.bus_config = config.bus
        self.answer_wait = answer_wait
        self.process: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._lock = threading.Lock()  # one call at a time on the pipe; never taken by stop()
        self.status: dict[str, Any] = {}
        self._lost: IOProcessLost | None = None

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def start(self) -> None:
        """Starts the I/O process and waits until it is ready.

        Raises:
            IOProcessLost: It did not start within :data:`START_TIMEOUT`.
        """
        ours, theirs = Pipe()
        env = dict(os.environ)
        # The child imports this very package (a checkout run from its root, or installed).
        env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(_ROOT), env.get("PYTHONPATH"))))
        self.process = subprocess.Popen(
            [sys.executable, "-m", self.module, str(theirs.fileno()), str(os.getpid())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env,
            # A session of its own: Linux's autogroup shares the cores between sessions
            # first, so a learner busy in the run's session does not take the I/O's share.
            start_new_session=True,
        )
        theirs.close()
        self._conn = ours
        self._lost = None
        ours.send(self.config)
        self._answer("starting", START_TIMEOUT)

    def call(self, method: str, *args: Any, timeout: float = 0.0) -> Any:
        """Calls ``method`` of the link in the I/O process; returns its result.

        Args:
            timeout: How long the call itself may take [s] (``connect``: its
                ``connect_timeout``); :attr:`answer_wait` is added.

        Raises:
            IOProcessLost: The I/O process is dead or did not answer.
            MicoError: What the link raised.
        """
        with self._lock:
            if self._lost is not None:
                raise self._lost
            assert self._conn is not None, "start() first"
            try:
                self._conn.send((method, args))
            except OSError:
                self._fail_lost(f"calling {method}")
            return self._answer(method, timeout + self.answer_wait)

    def _answer(self, what: str, timeout: float) -> Any:
        assert self._conn is not None
        try:
            if not self._conn.poll(timeout):
                self._fail_lost(f"{what}: no answer within {timeout:g} s", kill=True)
            kind, value, status = self._conn.recv()
        except (EOFError, OSError):
            self._fail_lost(what)
        self.status = status
        if kind == "error":
            raise _unpack_error(value)
        return value

    def _fail_lost(self, what: str, kill: bool = False) -> None:
        """Stops the arm from this process and raises (and keeps) :class:`IOProcessLost`."""
        assert self.process is not None
        if kill:
            self.process.kill()
        try:
            code = self.process.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            how = "is alive but does not answer"
        elif code < 0:
            how = f"died (killed by {signal.Signals(-code).name})"
        else:
            how = f"ended (exit code {code})"
        self._lost = self._lost_error(how, what)
        raise self._lost

    def _lost_error(self, how: str, what: str) -> IOProcessLost:
        """The error of a lost I/O process, after stopping the arm from here if this can."""
        assert self.process is not None
        sent = self._stop_from_here()
        return IOProcessLost(
            f"the CAN I/O process (pid {self.process.pid}) {how} ({what}); "
            + ("StopServo was sent from the run's process" if sent else "StopServo could not be sent from the run's process")
            + ", and the gateway stops the servos without the PC heartbeat."
        )

    def _stop_from_here(self) -> bool:
        """Puts StopServo to all joints on a bus of this process's own; best effort."""
        try:
            bus = open_bus(self.bus_config)
        except MicoError:
            return False
        try:
            bus.send(p.encode(p.StopServo(None, 0)), timeout=0.05)
            return True
        except (can.CanError, OSError):
            return False
        finally:
            bus.shutdown()

    def stop(self) -> None:
        """Asks the I/O process to stop the arm; safe in a signal handler (no lock)."""
        process = self.process
        if process is None or process.returncode is not None:
            return
        try:
            os.kill(process.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass  # gone: the next call says so, after stopping the arm from here

    def close(self) -> None:
        """Ends the I/O process (it disconnects the link first); idempotent."""
        process, conn = self.process, self._conn
        if process is None or conn is None:
            return
        with self._lock:
            try:
                conn.send(("exit", ()))
            except OSError:
                pass
            try:
                process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            conn.close()
        self.process = self._conn = None


def serve(conn: Connection, parent_pid: int) -> None:
    """The I/O process's main loop: one request, one answer, until the parent is gone."""
    from robots.mico.can_link import CanLink

    link = CanLink(conn.recv())
    signal.signal(signal.SIGUSR1, lambda signum, frame: link.stop())
    conn.send(("ok", None, _status(link)))
    answer_requests(conn, parent_pid, link, _status)


def answer_requests(conn: Connection, parent_pid: int, link: Any, status: Any) -> None:
    """Calls ``link``'s methods as the pipe asks, each answer with ``status(link)``, until the
    parent says exit or is gone; then disconnects ``link``."""
    try:
        while True:
            if not conn.poll(PARENT_POLL):
                if os.getppid() != parent_pid:
                    return  # the parent died; the pipe is held open by someone else
                continue
            method, args = conn.recv()
            if method == "exit":
                return
            try:
                answer = ("ok", getattr(link, method)(*args))
            except Exception as exc:  # any: the caller's to raise, never lost here
                answer = ("error", _pack_error(exc))
            conn.send((*answer, status(link)))
    except (EOFError, OSError):
        return  # the parent died: its end of the pipe closed
    finally:
        link.disconnect()


def main(argv: list[str]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's: it stops the arm itself
    favour_io_threads()
    serve(Connection(int(argv[0])), int(argv[1]))


if __name__ == "__main__":
    main(sys.argv[1:])
