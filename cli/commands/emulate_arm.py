"""``twin emulate-arm``: the twin answers the MICO's CAN protocol as the arm would."""

from __future__ import annotations

import argparse
import sys
import time

from cli.commands.common import non_negative_float, non_negative_int, positive_float, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "emulate-arm",
        help="answer the MICO CAN protocol from the simulated arm",
        description=(
            "Answer robots/mico/PROTOCOL.md on a CAN bus from the simulated MICO: apply position "
            "commands within the limits, send the joint state at 100 Hz, hold after 100 ms "
            "without commands. The 'virtual' interface reaches only the same process; to "
            "drive it from another process use e.g. socketcan on a vcan device."
        ),
    )
    p.add_argument(
        "--can-interface", required=True, help="python-can interface, e.g. virtual, socketcan"
    )
    p.add_argument("--can-channel", required=True, help="channel on that interface, e.g. vcan0")
    p.add_argument(
        "--bitrate", type=positive_int, default=1_000_000, help="bus bitrate [bit/s] (default: 1000000)"
    )
    p.add_argument(
        "--duration", type=positive_float, default=None, help="stop after this long [s] (> 0); default: Ctrl-C"
    )
    p.add_argument(
        "--fault", action="append", default=[], metavar="KEY=VALUE",
        help="inject a fault (repeatable): drop=RATE (0..1), delay=SECONDS (finite, >= 0), "
        "corrupt=RATE (0..1), actuator=JOINT[:CODE] (joint 1-6, code 0-65535), bus-gone[=yes|no]",
    )
    p.add_argument(
        "--fault-after", type=non_negative_float, default=0.0,
        help="inject the faults after this long [s] (default: 0)",
    )
    p.add_argument("--seed", type=non_negative_int, default=None, help="seed of the fault injection (>= 0)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from robots.mico.emulator import ArmEmulator, FaultPlan

    faults = FaultPlan.parse(args.fault)
    emulator = ArmEmulator(
        {"interface": args.can_interface, "channel": args.can_channel, "bitrate": args.bitrate},
        seed=args.seed,
    )
    start = time.monotonic()
    injected = False
    with emulator:
        print(
            f"emulating the MICO on {args.can_interface}:{args.can_channel} "
            f"at {1 / emulator.period:.0f} Hz; Ctrl-C to stop",
            file=sys.stderr,
        )
        while args.duration is None or time.monotonic() - start < args.duration:
            if not injected and time.monotonic() - start >= args.fault_after:
                emulator.inject(faults)
                injected = True
            if not emulator.is_running:
                break
            time.sleep(0.01)
    print(
        f"{emulator.cycles} cycles, {emulator.commands} position commands, "
        f"{emulator.rejected_frames} rejected frames",
        file=sys.stderr,
    )
    if emulator.error is not None:
        print(f"twin emulate-arm: error: bus failed: {emulator.error}", file=sys.stderr)
        return 2
    return 0
