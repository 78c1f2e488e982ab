"""The process pool that runs a study's sessions on this machine (the default engine).

Workers are spawned (torch and MuJoCo do not survive a fork well), each runs one
session at a time on one torch thread straight into its session folder, and reports
each finished episode on a queue. The driver alone answers Ctrl-C: workers ignore
SIGINT, and on an interrupt (or any error) the driver terminates them, so a session in
flight leaves a folder without ``session.json``, which a resumed study redoes. A worker's
SIGTERM unwinds its session before it exits, so a file it was writing leaves no
temporary file behind. On Linux a worker dies with the driver (SIGKILL of the driver
kills the workers too).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import multiprocessing
import multiprocessing.connection
import os
import queue
import signal
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from learning.errors import StudyEngineError
from learning.study.session import SessionConfig, run_session
from twin.errors import Terminated

_PR_SET_PDEATHSIG = 1  # prctl(2)
_ticks = None  # the worker's episode queue (set by _start_worker)
_in_session = False  # the worker is inside _run's session


def _on_sigterm(signum: int, frame: Any) -> None:
    # In a session: unwound, so every write in flight removes its temporary file.
    if _in_session:
        raise Terminated
    os._exit(128 + signum)


def run_in_pool(
    jobs: Sequence[tuple[SessionConfig, Path]],
    workers: int,
    on_episodes: Callable[[int], None],
    on_session: Callable[[int], None],
    viewer_for: Callable[[SessionConfig], Any] = lambda config: None,
) -> None:
    """Runs each ``(config, folder)`` of ``jobs`` in ``workers`` processes.

    Args:
        jobs: The sessions and the folder each writes.
        workers: Worker processes.
        on_episodes: Called with the number of episodes finished since the last call.
        on_session: Called with the index in ``jobs`` of each finished session, once
            its folder (with ``session.json``) is complete.
        viewer_for: The viewer factory of a session (``run_session``'s), or None.

    Raises:
        StudyEngineError: If a worker died (killed, out of memory); the finished
            sessions stay in their folders.
    """
    context = multiprocessing.get_context("spawn")
    ticks = context.Queue()
    pool = concurrent.futures.ProcessPoolExecutor(
        workers, mp_context=context, initializer=_start_worker, initargs=(ticks, os.getpid())
    )
    try:
        futures = {pool.submit(_run, config, str(folder), viewer_for(config)): i for i, (config, folder) in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = concurrent.futures.wait(pending, timeout=0.5)
            on_episodes(_drain(ticks))
            for future in done:
                future.result()
                on_session(futures[future])
        on_episodes(_drain(ticks))
    except concurrent.futures.process.BrokenProcessPool as exc:
        _stop(pool)
        raise StudyEngineError(
            f"A worker process died ({exc}); the finished sessions are kept: run the same "
            f"command again to resume."
        ) from exc
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown()


def _start_worker(ticks, parent_pid: int) -> None:
    global _ticks
    _ticks = ticks
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver stops the pool
    signal.signal(signal.SIGTERM, _on_sigterm)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the driver died before prctl
        os._exit(1)


def _run(config: SessionConfig, folder: str, viewer_factory=None) -> None:
    global _in_session
    try:
        _in_session = True
        run_session(config, folder, on_episode=lambda row: _ticks.put(1), viewer_factory=viewer_factory)
    except Terminated:
        # Exits here, not through the pool's worker loop, which would report the exception
        # as the session's result and take the next one.
        os._exit(128 + signal.SIGTERM)
    finally:
        _in_session = False


def _stop(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Cancels the queued sessions and terminates the workers (and their sessions)."""
    # Python 3.14 has pool.terminate_workers(); before it, the processes are private.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    # An interrupt can land inside the pool's own pipe handling and leave its wakeup
    # pipe closed (EBADF here): the workers are still terminated, the interrupt is what
    # the caller re-raises.
    with contextlib.suppress(OSError):
        pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    # The pool's own manager thread may reap a terminated worker concurrently, and
    # until it stores the exit code is_alive() still says True: a worker's sentinel
    # is ready once it has exited, whoever reaps it.
    for process in processes:
        if not _ended(process, timeout=10):
            process.kill()
            _ended(process, timeout=10)


def _ended(process: multiprocessing.process.BaseProcess, timeout: float) -> bool:
    """Whether the process has exited, waiting at most ``timeout`` [s]."""
    return bool(multiprocessing.connection.wait([process.sentinel], timeout))


def _drain(ticks) -> int:
    n = 0
    while True:
        try:
            n += ticks.get_nowait()
        except queue.Empty:
            return n
