"""``twin emulate-arm``'s supervisor: the emulated MICO (or its whole world) on a bus, watched
until its duration, Ctrl-C or SIGTERM.

The emulator runs in threads of its own (:class:`~robots.mico.emulator.ArmEmulator`, or
:class:`~twin.hardware.world.WorldStandIn` for the whole world); :func:`emulate` only looks
at it every :data:`POLL`: it injects the faults when their time comes, warns once of another
arm on the same channel, and ends when the emulator stops, its duration is up or the process
that started it is gone. Ctrl-C and SIGTERM (:class:`~twin.errors.Terminated`, the handler
the command line installs for every command) end it as its duration does: the emulator is
closed and its counts are said on stderr.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import TYPE_CHECKING, Any

from robots.mico.bus import channel_name, favour_io_threads
from robots.mico.config import EmulatorConfig, FaultPlan
from robots.mico.emulator import ArmEmulator
from robots.mico.errors import EmulatorStopped
from twin.hardware.emulator_process import EmulatedWorld

if TYPE_CHECKING:  # the world's module loads dm_control: the arm alone does without it
    from twin.hardware.world import WorldStandIn

# How often the supervisor looks at the emulator and the clock [s].
POLL = 0.01
# Frames not its own an emulator hears before it warns: a tenth of a second of another
# arm's state frames (7 a cycle at 100 Hz).
FOREIGN_FRAMES = 70


@dataclasses.dataclass(frozen=True)
class EmulatorRun:
    """What ``twin emulate-arm`` emulates, and for how long.

    Attributes:
        bus: ``can.Bus`` keyword arguments of the bus the arm answers on
            (:func:`~robots.mico.bus.bus_config`).
        emulation: How the emulated arm runs; its ``seed`` is the world's person's too.
        faults: Faults to inject, ``fault_after`` into the run.
        fault_after: When the faults begin [s]; at 0 they are the emulator's from its first
            frame on (injected once the loop runs, the first cycle's frames would go out
            untouched).
        board: The board of the whole world to simulate, or None: the arm alone.
        human: The world's person (:data:`twin.humans.HUMANS`).
        duration: How long to run [s]; None: until Ctrl-C or SIGTERM.
        exit_with_parent: Stop when the process that started this one ends.
    """

    bus: dict[str, Any]
    emulation: EmulatorConfig = dataclasses.field(default_factory=EmulatorConfig)
    faults: FaultPlan = dataclasses.field(default_factory=FaultPlan)
    fault_after: float = 0.0
    board: str | None = None
    human: str = "subject"
    duration: float | None = None
    exit_with_parent: bool = False


def _open(run: EmulatorRun) -> tuple[ArmEmulator | WorldStandIn, ArmEmulator, str]:
    """What runs (the world or the arm alone), its emulated arm, and what it is, in words."""
    faults = run.faults if run.fault_after == 0 else FaultPlan()
    emulation = dataclasses.replace(run.emulation, faults=faults)
    if run.board is None:
        emulator = ArmEmulator(run.bus, emulation)
        return emulator, emulator, "the arm alone"
    seed = run.emulation.seed if run.emulation.seed is not None else 0
    world = EmulatedWorld(run.board, run.human, seed, emulation).stand_in(run.bus)
    host, port = world.stream.address[:2]
    return world, world.emulator, f"the {run.board} world ({run.human} {seed}), its state on {host}:{port}"


def _where(run: EmulatorRun) -> str:
    return f"{run.bus['interface']}:{channel_name(run.bus)}"


def _watch(run: EmulatorRun, running: ArmEmulator | WorldStandIn, emulator: ArmEmulator, start: float) -> None:
    """Returns when the emulator stopped, the duration is up or the parent is gone."""
    parent = os.getppid()
    injected, warned = run.fault_after == 0, False
    while run.duration is None or time.monotonic() - start < run.duration:
        if not injected and time.monotonic() - start >= run.fault_after:
            emulator.inject(run.faults)
            injected = True
        if not running.is_running or (run.exit_with_parent and os.getppid() != parent):
            return
        if not warned and emulator.foreign_frames > FOREIGN_FRAMES:
            warned = True
            print(
                f"twin emulate-arm: warning: another arm answers on {_where(run)} ({emulator.foreign_frames} "
                "frames this emulator did not send); a run on it hears both. Give each emulator a "
                "channel of its own.",
                file=sys.stderr, flush=True,
            )
        time.sleep(POLL)


def summary_line(emulator: ArmEmulator) -> str:
    """What the emulator did, in one line."""
    return (
        f"{emulator.cycles} cycles, {emulator.commands} position commands, "
        f"{emulator.rejected_frames} rejected frames, {emulator.saturated_frames} saturated readings, "
        f"longest gap between state cycles {emulator.longest_cycle_gap * 1e3:.1f} ms"
        + (", real-time" if emulator.is_realtime else "")
        + (f", {emulator.foreign_frames} frames of another arm" if emulator.foreign_frames else "")
    )


def emulate(run: EmulatorRun) -> None:
    """Runs the emulator until its duration, Ctrl-C or SIGTERM; says on stderr what it
    emulates and, at the end, what it did.

    Raises:
        EmulatorStopped: The emulator (or its world) stopped by an error of its own.
    """
    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    running, emulator, what = _open(run)
    start = time.monotonic()  # the duration counts from here: a world takes a while to load
    try:
        running.start()
        print(
            f"emulating the MICO on {_where(run)} at {1 / emulator.period:.0f} Hz, {what}; Ctrl-C to stop",
            file=sys.stderr,
        )
        _watch(run, running, emulator, start)
    except KeyboardInterrupt:  # Ctrl-C, and SIGTERM as Terminated: the emulation's end
        pass
    finally:
        running.close()
    print(summary_line(emulator), file=sys.stderr)
    error = emulator.error  # a world's error is its emulator's
    if error is not None:
        raise EmulatorStopped(f"the arm emulator stopped: {type(error).__name__}: {error}")
