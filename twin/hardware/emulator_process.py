"""The stand-in world in a process (and session) of its own, as ``twin emulate-arm --world``
runs it in another terminal: the emulated arm answers on the bus there, and its world
reaches the run through the world stream (:class:`~twin.hardware.world.RemoteWorld`)."""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
import sys
import time
from multiprocessing.connection import Connection
from typing import Any

from robots.mico.config import EmulatorConfig
from twin.hardware.errors import HardwareError

# How long the emulator's process has to end after SIGTERM before it is killed [s].
STOP_WAIT = 10.0
# How often the emulator's process looks whether its world still runs [s].
POLL = 0.05


@dataclasses.dataclass(frozen=True)
class EmulatedWorld:
    """What stands in for the real setup: the board, the person and the emulated arm.

    Attributes:
        board: The board's name.
        human: The person's name (:data:`twin.humans.HUMANS`).
        seed: Seed of the person (a simulated subject's number) and the fault injection.
        emulation: How the emulated arm runs.
        own_process: Run it in a process of its own (any bus but ``virtual``).
    """

    board: str
    human: str
    seed: int
    emulation: EmulatorConfig = dataclasses.field(default_factory=EmulatorConfig)
    own_process: bool = True


class _Stop(Exception):
    """SIGTERM in the emulator's process."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Stop


def serve_world(world: EmulatedWorld, can_bus: dict[str, Any], report: Connection) -> None:
    """The emulator's process: the world on ``can_bus`` until SIGTERM; what stopped it
    goes to ``report`` as one line."""
    os.setsid()  # a session of its own: Linux's autogroup shares the cores by session
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run stops it, after stopping the arm
    try:
        import twin
        from robots.mico.bus import favour_io_threads
        from twin.hardware.world import WorldStandIn, WorldStream, world_address
        from twin.humans import make_human

        favour_io_threads()
        env = twin.load(world.board, seed=world.seed, human=make_human(world.human, world.seed, world.board))
        stand_in = WorldStandIn(
            env, can_bus, world.board, world.emulation, stream=WorldStream(world_address(can_bus), world.board)
        )
        with contextlib.closing(stand_in.start()):
            while stand_in.is_running:
                time.sleep(POLL)
        if stand_in.error is not None:
            report.send(f"{type(stand_in.error).__name__}: {stand_in.error}")
    except _Stop:
        pass
    except BaseException as exc:  # any: its one line reaches the run
        report.send(f"{type(exc).__name__}: {exc}")
    finally:
        report.close()


class EmulatorProcess:
    """Starts :func:`serve_world` in a fresh interpreter; a context manager that stops it.

    Args:
        world: What to emulate.
        can_bus: ``can.Bus`` keyword arguments of the bus (one that crosses processes).
    """

    def __init__(self, world: EmulatedWorld, can_bus: dict[str, Any]) -> None:
        context = multiprocessing.get_context("spawn")  # no copy of this process's threads
        self._report, child = context.Pipe(duplex=False)
        self._process = context.Process(
            target=serve_world, args=(world, can_bus, child), name="twin-emulator", daemon=True
        )
        self._process.start()
        child.close()

    def error(self) -> str | None:
        """What stopped the process, one line, or None while it runs (or ended cleanly)."""
        if self._report.poll():
            try:
                return self._report.recv()
            except EOFError:
                return None
        if not self._process.is_alive() and self._process.exitcode not in (0, -signal.SIGTERM):
            return f"exit code {self._process.exitcode}"
        return None

    def check(self) -> None:
        """Raises :class:`HardwareError` with the process's last words if it stopped."""
        why = self.error()
        if why is not None:
            raise HardwareError(f"the emulator's process stopped: {why}")

    def stop(self) -> None:
        """Stops the process; says on stderr what stopped it if it failed."""
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(STOP_WAIT)
            if self._process.is_alive():
                self._process.kill()
                self._process.join()
        why = self.error()
        if why is not None:
            print(f"twin: the emulator's process: {why}", file=sys.stderr)
        self._report.close()

    def __enter__(self) -> "EmulatorProcess":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
