"""The emulated setup of ``--emulate-arm``: the stand-in world in a process (and session) of
its own, as ``twin emulate-arm --world`` runs it in another terminal.

The stand-in world (arm, board, ball, person; :class:`~twin.hardware.world.WorldStandIn`)
plays hardware that the PC does not run, so it never shares the run's interpreter: a PPO
update, the tracker or rendering in the run cannot delay the emulated gateway's frames, as
they could not delay the real one's. The emulated arm answers on a bus that crosses
processes, and its world reaches the run through the world stream
(:class:`~twin.hardware.world.RemoteWorld`). python-can's virtual bus does not cross
processes, so a run asked for ``--can-interface virtual`` talks to its emulator over a
private ``udp_multicast`` bus instead (:func:`emulated_bus`: TTL 0, a port of its own, so no
frame leaves this machine and no other run hears it). The emulator's process ends with the
run, SIGKILL included, and says what stopped it if it failed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import random
import signal
import sys
import time
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from robots.mico.bus import UDP_MULTICAST
from robots.mico.config import EmulatorConfig
from twin.errors import Terminated, raise_terminated
from twin.hardware.errors import HardwareError

if TYPE_CHECKING:
    from twin.hardware.world import WorldStandIn

# How long the emulator's process has to end after SIGTERM before it is killed [s].
STOP_WAIT = 10.0
# How often the emulator's process looks whether its world still runs and its run lives [s].
POLL = 0.05
# The multicast group of the private buses (the CAN bus's group of docs/hardware.md).
PRIVATE_GROUP = "239.74.163.2"
# Even ports only: the world's stream takes the port above the bus's.
PRIVATE_PORTS = range(40000, 60000, 2)
# The interface whose bus reaches only the process that opened it.
ONE_PROCESS_INTERFACE = "virtual"
# The feedback timeout a run gives the stand-in world [s], twice the real arm's 50 ms: the
# stand-in steps a whole twin (arm, board, ball, person) in each 10 ms cycle on the same cores
# as the learner and the camera's renderer, and a cycle of it that slips past 50 ms is the
# stand-in's lateness, not the link's (docs/hardware.md measures both).
STAND_IN_FEEDBACK_TIMEOUT = 0.1


def emulated_bus(interface: str, channel: str) -> tuple[str, str]:
    """The bus a run and its emulator's process share: the one asked for, or for
    ``virtual`` (one process only) a private ``udp_multicast`` channel."""
    if interface != ONE_PROCESS_INTERFACE:
        return interface, channel
    return UDP_MULTICAST, f"{PRIVATE_GROUP}:{random.SystemRandom().choice(PRIVATE_PORTS)}"


@dataclasses.dataclass(frozen=True)
class EmulatedWorld:
    """What stands in for the real setup: the board, the person and the emulated arm.

    Attributes:
        board: The board's name.
        human: The person's name (:data:`twin.humans.HUMANS`).
        seed: Seed of the person (a simulated subject's number) and the fault injection.
        emulation: How the emulated arm runs.
    """

    board: str
    human: str
    seed: int
    emulation: EmulatorConfig = dataclasses.field(default_factory=EmulatorConfig)

    def stand_in(self, can_bus: dict[str, Any]) -> "WorldStandIn":
        """The world, not yet started, its arm answering on ``can_bus`` and its state
        streamed beside it (:func:`~twin.hardware.world.world_address`)."""
        import twin
        from twin.hardware.world import WorldStandIn, WorldStream, world_address
        from twin.humans import make_human

        env = twin.load(self.board, seed=self.seed, human=make_human(self.human, self.seed, self.board))
        return WorldStandIn(env, can_bus, self.board, self.emulation, stream=WorldStream(world_address(can_bus), self.board))


def serve_world(world: EmulatedWorld, can_bus: dict[str, Any], report: Connection, parent: int) -> None:
    """The emulator's process: the world on ``can_bus`` until SIGTERM or until its run
    (pid ``parent``) is gone; what stopped it goes to ``report`` as one line."""
    os.setsid()  # a session of its own: Linux's autogroup shares the cores by session
    signal.signal(signal.SIGTERM, raise_terminated)  # an interrupt, as Ctrl-C is
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run stops it, after stopping the arm
    try:
        from robots.mico.bus import favour_io_threads

        favour_io_threads()
        stand_in = world.stand_in(can_bus)
        with contextlib.closing(stand_in.start()):
            while stand_in.is_running and os.getppid() == parent:
                time.sleep(POLL)
        if stand_in.error is not None:
            report.send(f"{type(stand_in.error).__name__}: {stand_in.error}")
    except Terminated:
        pass
    except BaseException as exc:  # any: its one line reaches the run
        report.send(f"{type(exc).__name__}: {exc}")
    finally:
        report.close()


class EmulatorProcess:
    """Starts :func:`serve_world` in a fresh interpreter; a context manager that stops it.

    Args:
        world: What to emulate.
        can_bus: ``can.Bus`` keyword arguments of the bus (one that crosses processes:
            :func:`emulated_bus`).

    Raises:
        HardwareError: ``can_bus`` is python-can's virtual bus, which the run would not hear.
    """

    def __init__(self, world: EmulatedWorld, can_bus: dict[str, Any]) -> None:
        if can_bus.get("interface") == ONE_PROCESS_INTERFACE:
            raise HardwareError(
                "the emulated world runs in a process of its own, which python-can's virtual bus "
                "does not reach; use emulated_bus() for a private udp_multicast bus"
            )
        context = multiprocessing.get_context("spawn")  # no copy of this process's threads
        self._report, child = context.Pipe(duplex=False)
        self._process = context.Process(
            target=serve_world, args=(world, can_bus, child, os.getpid()), name="twin-emulator", daemon=True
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
