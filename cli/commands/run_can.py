"""``twin run --backend can``: checks the hardware arguments, builds the run's configuration
and runs :mod:`twin.hardware.run`."""

from __future__ import annotations

import argparse
from pathlib import Path

from cli.commands.common import make_viewer, viewing
from twin.errors import TwinError
from twin.policies import make_policy
from twin.recording import open_recording_folder
from twin.task import CONTROL_TIMESTEP


class HardwareArgumentError(TwinError, ValueError):
    """A combination of hardware arguments that cannot work; the message says which."""


def check_args(args: argparse.Namespace) -> None:
    missing = [f"--{n.replace('_', '-')}" for n in ("can_interface", "can_channel", "camera") if not getattr(args, n)]
    if missing:
        raise HardwareArgumentError(
            f"--backend can needs {', '.join(missing)} (e.g. --can-interface socketcan "
            "--can-channel can0 --camera 0, or --can-interface udp_multicast --can-channel "
            "239.74.163.2 --camera sim next to twin emulate-arm --world BOARD)."
        )
    if args.camera == "sim" and not args.emulate_arm and args.can_interface == "virtual":
        raise HardwareArgumentError(
            "--camera sim renders the stand-in world, and the virtual bus reaches only this "
            "process: add --emulate-arm, or run twin emulate-arm --world BOARD in another "
            "terminal with --can-interface udp_multicast."
        )
    if args.camera != "sim" and not args.calibration:
        raise HardwareArgumentError(
            f"--camera {args.camera} needs --calibration FILE (make one with twin calibrate-camera)."
        )


def hardware_config(args: argparse.Namespace, control_timestep: float = CONTROL_TIMESTEP):
    """The run's :class:`~twin.hardware.run.HardwareConfig` from checked arguments."""
    from robots.mico.config import CanArmConfig, EmulatorConfig
    from twin.hardware.emulator_process import EmulatedWorld, emulated_bus
    from twin.hardware.run import HardwareConfig

    check_args(args)
    world = None
    interface, channel = args.can_interface, args.can_channel
    if args.emulate_arm:
        # The stand-in is hardware the PC does not run: always a process of its own, on a
        # bus that reaches it (a private udp_multicast one for --can-interface virtual).
        world = EmulatedWorld(args.board, args.human, args.seed, EmulatorConfig(seed=args.seed, realtime=args.realtime))
        interface, channel = emulated_bus(interface, channel)
    arm = CanArmConfig(interface, channel, args.can_bitrate, control_dt=control_timestep, realtime=args.realtime)
    return HardwareConfig(
        board=args.board, arm=arm, camera=args.camera,
        calibration=Path(args.calibration) if args.calibration else None,
        world=world, seed=args.seed, steps=args.steps,
    )


def run_can(args: argparse.Namespace) -> int:
    from robots.mico.bus import favour_io_threads
    from twin.hardware.run import hardware_rig, run_episodes

    config = hardware_config(args)
    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    policy = make_policy(args.robot, args.seed)
    folder = open_recording_folder(args.record)  # a bad --record DIR stops here, before the arm moves
    meta = {"seed": args.seed, "robot": args.robot, "human": args.human if args.emulate_arm else "person"}
    with hardware_rig(config) as rig:
        # The hardware loop keeps wall-clock time itself: the viewer does not pace it.
        with viewing(args, make_viewer(args, rig.mirror.env, pace=False)) as observers:
            run_episodes(
                rig, config, policy, args.episodes, record_path=folder, meta=meta, observers=observers,
                on_summary=lambda summary: print(summary.line(), flush=True),
            )
    return 0
