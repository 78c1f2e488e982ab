"""``twin emulate-arm``: the twin answers the MICO's CAN protocol as the arm would."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from cli.commands.common import int_in_range, non_negative_float, positive_float, seed_int
from robots.mico.bus import MAX_BITRATE, MIN_BITRATE
from robots.mico.config import MAX_FAULT_DELAY
from robots.mico.errors import EmulatorStopped
from twin.humans import HUMANS
from twin.scene import BOARDS

# How often the command looks at the emulator and the clock [s].
POLL = 0.01
# Frames not its own an emulator hears before it warns: a tenth of a second of another
# arm's state frames (7 a cycle at 100 Hz).
FOREIGN_FRAMES = 70


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "emulate-arm",
        help="answer the MICO CAN protocol from the simulated arm (or the whole world)",
        description=(
            "Answer robots/mico/PROTOCOL.md on a CAN bus from the simulated MICO: apply position "
            "commands within the limits, send the joint state at 100 Hz, hold after 100 ms "
            "without commands. With --world it simulates the whole setup (arm, board, ball, "
            "person) and publishes the world for `twin run --backend can --camera sim` in "
            "another process. Across processes use --can-interface udp_multicast (this "
            "machine only) or socketcan on a vcan device; 'virtual' reaches only this process."
        ),
    )
    p.add_argument(
        "--can-interface", required=True,
        help="python-can interface, e.g. udp_multicast, socketcan, virtual",
    )
    p.add_argument(
        "--can-channel", required=True,
        help="channel on that interface: udp_multicast GROUP[:PORT] (e.g. 239.74.163.2:43113), socketcan vcan0",
    )
    p.add_argument(
        "--can-bitrate", "--bitrate", dest="bitrate", type=int_in_range(MIN_BITRATE, MAX_BITRATE), default=MAX_BITRATE,
        help=f"bus bitrate [bit/s], {MIN_BITRATE}..{MAX_BITRATE} (default: {MAX_BITRATE})",
    )
    p.add_argument(
        "--world", choices=BOARDS, default=None, metavar="BOARD",
        help=f"simulate the whole world on this board ({', '.join(BOARDS)}); default: the arm alone",
    )
    p.add_argument(
        "--human", choices=sorted(HUMANS), default="subject",
        help="the person in the --world (default: subject, the simulated subject number --seed)",
    )
    p.add_argument(
        "--duration", type=positive_float, default=None, help="stop after this long [s] (> 0); default: Ctrl-C"
    )
    p.add_argument(
        "--fault", action="append", default=[], metavar="KEY=VALUE",
        help=f"inject a fault (each key once): drop=RATE (0..1), delay=SECONDS (0..{MAX_FAULT_DELAY:g}), "
        "corrupt=RATE (0..1), actuator=JOINT[:CODE] (joint 1-6, CODE the error bits of robots/mico/PROTOCOL.md), bus-gone[=yes|no], "
        "stuck=JOINT (its reading freezes), jump=JOINT[:DEG] (its reading jumps, default 30 deg), nan=JOINT (its reading is NaN)",
    )
    p.add_argument(
        "--fault-after", type=non_negative_float, default=0.0,
        help="inject the faults after this long [s] (default: 0)",
    )
    p.add_argument(
        "--realtime", action=argparse.BooleanOptionalAction, default=True,
        help="run the emulator's loop at real-time priority (SCHED_FIFO 10) where allowed "
        "(root or CAP_SYS_NICE): it stands in for the gateway's own microcontroller (default: on)",
    )
    p.add_argument(
        "--exit-with-parent", action="store_true",
        help="stop when the process that started this one ends (twin run --emulate-arm starts it so)",
    )
    p.add_argument(
        "--seed", type=seed_int, default=0,
        help="seed of the fault injection and the --world's person (>= 0; default: 0)",
    )
    p.set_defaults(func=main)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    from robots.mico.bus import bus_config, channel_name, favour_io_threads
    from robots.mico.config import EmulatorConfig, FaultPlan
    from robots.mico.emulator import ArmEmulator

    faults = FaultPlan.parse(args.fault)
    # Faults from the start are the emulator's from its first frame on (a delay included);
    # injected after the loop started, the first cycle's frames would go out untouched.
    from_start = args.fault_after == 0
    emulation = EmulatorConfig(seed=args.seed, realtime=args.realtime, faults=faults if from_start else FaultPlan())
    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    config = bus_config(args.can_interface, args.can_channel, args.bitrate)
    if args.world is not None:
        import twin
        from twin.hardware.world import WorldStandIn, WorldStream, world_address
        from twin.humans import make_human

        human = make_human(args.human, args.seed, args.world)
        env = twin.load(args.world, seed=args.seed, human=human)
        world = WorldStandIn(
            env, config, args.world, emulation, stream=WorldStream(world_address(config), args.world)
        )
        emulator = world.emulator
        what = f"the {args.world} world ({args.human} {args.seed}), its state on {world.stream.address[0]}:{world.stream.address[1]}"
    else:
        world = None
        emulator = ArmEmulator(config, emulation)
        what = "the arm alone"
    start = time.monotonic()
    parent = os.getppid()
    injected, warned = from_start, False
    running = world if world is not None else emulator
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops it as Ctrl-C does
    try:
        running.start()
        print(
            f"emulating the MICO on {args.can_interface}:{channel_name(config)} at "
            f"{1 / emulator.period:.0f} Hz, {what}; Ctrl-C to stop",
            file=sys.stderr,
        )
        while args.duration is None or time.monotonic() - start < args.duration:
            if not injected and time.monotonic() - start >= args.fault_after:
                emulator.inject(faults)
                injected = True
            if not running.is_running or (args.exit_with_parent and os.getppid() != parent):
                break
            if not warned and emulator.foreign_frames > FOREIGN_FRAMES:
                warned = True
                print(
                    f"twin emulate-arm: warning: another arm answers on {args.can_interface}:"
                    f"{channel_name(config)} ({emulator.foreign_frames} frames this emulator did not "
                    "send); a run on it hears both. Give each emulator a channel of its own.",
                    file=sys.stderr, flush=True,
                )
            time.sleep(POLL)
    except KeyboardInterrupt:
        pass
    finally:
        running.close()
    print(
        f"{emulator.cycles} cycles, {emulator.commands} position commands, "
        f"{emulator.rejected_frames} rejected frames, {emulator.saturated_frames} saturated readings, "
        f"longest gap between state cycles {emulator.longest_cycle_gap * 1e3:.1f} ms"
        + (", real-time" if emulator.is_realtime else "")
        + (f", {emulator.foreign_frames} frames of another arm" if emulator.foreign_frames else ""),
        file=sys.stderr,
    )
    error = emulator.error or (world.error if world is not None else None)
    if error is not None:
        raise EmulatorStopped(f"the arm emulator stopped: {type(error).__name__}: {error}")
    return 0
