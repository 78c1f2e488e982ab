"""Ray as the engine beyond one machine: each session one Ray task on one CPU.

``address`` is where the sessions run:

* ``"local"`` starts a Ray instance on this machine with ``workers`` CPUs (shut down at the end);
* ``"auto"`` joins the cluster this machine belongs to (``ray start --head`` / ``--address``);
* ``"ray://HOST:10001"`` connects to a remote cluster's Ray Client server, and
  ``"HOST:6379"`` to a cluster's head directly.

A task runs its session in a temporary folder of the worker's machine and returns the
folder's files (their bytes); the driver writes them under the experiment folder,
``session.json`` last, so workers need no disk shared with the driver. Every node needs
this project installed (``pip install 'mico-board-twin[cluster]'``), at the same version.
Episodes are counted by a small actor the tasks tell as each episode ends. Ctrl-C on the
driver cancels (kills) the tasks in flight and leaves the folder resumable.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable, Sequence

from learning.errors import StudyEngineError
from learning.study.session import SessionConfig, run_session
from twin.outputs import write_atomic

ADDRESSES = "local, auto, ray://HOST:10001 or HOST:6379"
INSTALL = "pip install 'mico-board-twin[cluster]'"


def import_ray():
    """The ``ray`` module.

    Raises:
        StudyEngineError: If Ray is not installed; the message says how to install it.
    """
    try:
        import ray
    except ImportError as exc:
        raise StudyEngineError(f"--ray needs Ray, an optional extra: {INSTALL}") from exc
    return ray


def connect(address: str, cpus: int | None) -> int:
    """Connects this process to Ray at ``address``; returns the cluster's CPUs.

    Args:
        address: See the module docstring.
        cpus: CPUs of the instance ``"local"`` starts (default: all cores).

    Raises:
        StudyEngineError: If Ray is missing or not reachable at ``address``.
    """
    ray = import_ray()
    options: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address == "local":
        options.update(num_cpus=cpus, include_dashboard=False)
    try:
        ray.init(address=address, **options)
        return int(ray.cluster_resources().get("CPU", 0))
    except Exception as exc:  # ray raises ConnectionError, ValueError, RuntimeError, ...
        raise StudyEngineError(
            f"Cannot reach Ray at {address!r} (valid: {ADDRESSES}; for auto, start the cluster "
            f"first with `ray start --head`): {type(exc).__name__}: {exc}"
        ) from exc


def run_on_ray(
    jobs: Sequence[tuple[SessionConfig, Path]],
    workers: int,
    on_episodes: Callable[[int], None],
    on_session: Callable[[int], None],
    viewer_for: Callable[[SessionConfig], Any] = lambda config: None,
) -> None:
    """Runs each ``(config, folder)`` of ``jobs`` as a Ray task, ``workers`` at a time.

    This process must be connected (:func:`connect`). The arguments are those of
    :func:`learning.study.processes.run_in_pool`.
    """
    ray = import_ray()
    counter = ray.remote(num_cpus=0)(_EpisodeCounter).remote()
    task = ray.remote(num_cpus=1)(_session_files)
    waiting = list(range(len(jobs)))[::-1]
    running: dict[Any, int] = {}
    try:
        while waiting or running:
            while waiting and len(running) < workers:
                i = waiting.pop()
                running[task.remote(jobs[i][0], counter, viewer_for(jobs[i][0]))] = i
            done, _ = ray.wait(list(running), num_returns=len(running), timeout=0.5)
            on_episodes(ray.get(counter.take.remote()))
            for ref in done:
                i = running.pop(ref)
                write_session(jobs[i][1], ray.get(ref))
                on_session(i)
        on_episodes(ray.get(counter.take.remote()))
    except BaseException:
        for ref in running:
            ray.cancel(ref, force=True)
        raise


def disconnect() -> None:
    """Disconnects from Ray (and stops the instance ``connect("local", ...)`` started)."""
    import_ray().shutdown()


def write_session(folder: Path, files: dict[str, bytes]) -> None:
    """Writes a session's files into ``folder`` (emptied first), ``session.json`` last and whole."""
    if folder.exists():
        shutil.rmtree(folder)
    for name, data in files.items():
        if name != "session.json":
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    write_atomic(folder / "session.json", files["session.json"])


def _session_files(config: SessionConfig, counter, viewer_factory=None) -> dict[str, bytes]:
    """One session in a Ray worker: its folder's files by path relative to the folder."""
    with tempfile.TemporaryDirectory(prefix="twin-session-") as tmp:
        run_session(config, tmp, on_episode=lambda row: counter.add.remote(), viewer_factory=viewer_factory)
        return {
            path.relative_to(tmp).as_posix(): path.read_bytes()
            for path in sorted(Path(tmp).rglob("*")) if path.is_file()
        }


class _EpisodeCounter:
    """Episodes finished (a Ray actor: tasks add, the driver takes)."""

    def __init__(self) -> None:
        self.episodes = 0

    def add(self) -> None:
        self.episodes += 1

    def take(self) -> int:
        episodes, self.episodes = self.episodes, 0
        return episodes
