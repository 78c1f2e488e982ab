"""``twin emulate-arm``: the twin answers the MICO's CAN protocol as the arm would."""

from __future__ import annotations

import argparse

from cli.commands.common import int_in_range, non_negative_float, positive_float, seed_int
from robots.mico.bus import MAX_BITRATE, MIN_BITRATE
from robots.mico.config import MAX_FAULT_DELAY
from twin.humans import HUMANS
from twin.scene import BOARDS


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


def main(args: argparse.Namespace) -> int:
    from robots.mico.bus import bus_config
    from robots.mico.config import EmulatorConfig, FaultPlan
    from twin.hardware.emulator_supervisor import EmulatorRun, emulate

    faults = FaultPlan.parse(args.fault)
    emulate(EmulatorRun(
        bus=bus_config(args.can_interface, args.can_channel, args.bitrate),
        emulation=EmulatorConfig(seed=args.seed, realtime=args.realtime),
        faults=faults,
        fault_after=args.fault_after,
        board=args.world,
        human=args.human,
        duration=args.duration,
        exit_with_parent=args.exit_with_parent,
    ))
    return 0
