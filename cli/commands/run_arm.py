"""``twin run --backend can|kinova``: checks the hardware arguments, builds the run's
configuration and runs :mod:`twin.hardware.run`."""

from __future__ import annotations

import argparse

from cli.commands.common import finite_float, int_in_range, make_viewer, viewing
from robots.mico.arm_configs import ARM_CONFIGS
from robots.mico.bus import MAX_BITRATE, MIN_BITRATE
from twin.errors import TwinError
from twin.policies import make_policy
from twin.recording import open_recording_folder
from twin.task import CONTROL_TIMESTEP


# The start move's share of the joints' limits: more than none, at most all of them.
approach_share = finite_float("a share in (0, 1]", lambda value: 0 < value <= 1)
# The twin alone, or a registered real arm that the twin mirrors.
BACKENDS = ("sim", *ARM_CONFIGS)


def add_hardware_arguments(parser: argparse.ArgumentParser) -> None:
    """The hardware options of ``twin run`` and ``twin train``: ``--backend``, the CAN bus,
    Kinova's SDK, the emulated setup, the camera and the I/O's priority."""
    from robots.mico.kinova.sdk import DEFAULT_LIBRARY
    from twin.hardware.approach import DEFAULT_SPEED_FRACTION

    hw = parser.add_argument_group("hardware (--backend can|kinova)")
    hw.add_argument(
        "--backend", choices=BACKENDS, default="sim",
        help="sim: the twin alone (default); can: a MICO over CAN (robots/mico/PROTOCOL.md); "
        "kinova: a MICO on USB through Kinova's SDK; the twin mirrors the arm",
    )
    hw.add_argument(
        "--kinova-lib", metavar="PATH", default=DEFAULT_LIBRARY,
        help=f"the path of Kinova's USB command layer, loaded by that path only (default: ./{DEFAULT_LIBRARY}; "
        "kinova-ros ships it in kinova_driver/lib/x86_64-linux-gnu/)",
    )
    hw.add_argument("--kinova-serial", metavar="SERIAL", help="the serial number of the MICO to drive (default: the only one on USB)")
    hw.add_argument("--can-interface", metavar="NAME", help="python-can interface: socketcan, pcan, kvaser, slcan, udp_multicast (other processes on this machine), virtual (this process)")
    hw.add_argument("--can-channel", metavar="NAME", help="channel on that interface, e.g. can0; udp_multicast: GROUP[:PORT], e.g. 239.74.163.2:43113")
    hw.add_argument("--can-bitrate", type=int_in_range(MIN_BITRATE, MAX_BITRATE), default=MAX_BITRATE,
        help=f"bit rate [bit/s], {MIN_BITRATE}..{MAX_BITRATE} (default: {MAX_BITRATE})",)
    hw.add_argument(
        "--emulate-arm", action="store_true",
        help="stand a full twin (arm, board, ball, human) in for the real setup: always as twin emulate-arm --world in a process of its own (with --can-interface virtual: over a private udp_multicast bus)",
    )
    hw.add_argument(
        "--camera", metavar="SOURCE",
        help="ball camera: 'sim' (renders the stand-in world: --emulate-arm, or twin emulate-arm --world in another process), a device index, or a video file",
    )
    hw.add_argument(
        "--realtime", action=argparse.BooleanOptionalAction, default=True,
        help="also run the CAN I/O (only it) at real-time priority (SCHED_FIFO 10) where allowed (root or CAP_SYS_NICE; default: on); the I/O runs in a process of its own either way",
    )
    hw.add_argument("--calibration", metavar="FILE", help="camera calibration JSON (twin calibrate-camera); 'sim' knows its own")
    hw.add_argument(
        "--approach", action="store_true",
        help="move the arm to the grip pose at the start without asking (default: print each joint's travel and wait for Enter)",
    )
    hw.add_argument(
        "--approach-speed", type=approach_share, default=DEFAULT_SPEED_FRACTION, metavar="FRACTION",
        help=f"share of the joints' speed and acceleration limits for that move, in (0, 1] (default: {DEFAULT_SPEED_FRACTION:g})",
    )


class HardwareArgumentError(TwinError, ValueError):
    """A combination of hardware arguments that cannot work; the message says which."""


def _check_kinova_args(args: argparse.Namespace) -> None:
    if args.emulate_arm or args.camera == "sim" or args.can_interface or args.can_channel:
        raise HardwareArgumentError(
            "--backend kinova drives a real MICO on USB: --emulate-arm, --camera sim, "
            "--can-interface and --can-channel belong to --backend can; give --camera DEVICE|VIDEO "
            "and --calibration FILE."
        )
    if not args.camera or not args.calibration:
        raise HardwareArgumentError(
            "--backend kinova needs --camera (a device index or a video file) and --calibration "
            "FILE (make one with twin calibrate-camera)."
        )


def check_args(args: argparse.Namespace) -> None:
    if args.backend == "kinova":
        return _check_kinova_args(args)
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


def hardware_config(
    args: argparse.Namespace,
    control_timestep: float = CONTROL_TIMESTEP,
    person: tuple[str, int] | None = None,
    steps: int | None = None,
):
    """The run's :class:`~twin.hardware.run.HardwareConfig` from checked arguments.

    Args:
        control_timestep: The arm's control period [s].
        person: The emulated person's name and seed; default ``--human`` and ``--seed``.
        steps: Control steps per episode; default ``--steps``.
    """
    from robots.mico.arm_configs import arm_config
    from robots.mico.config import EmulatorConfig
    from twin.hardware.emulator_process import STAND_IN_FEEDBACK_TIMEOUT, EmulatedWorld, emulated_bus
    from twin.camera.calibration import CameraCalibration
    from twin.hardware.approach import StartConfig
    from twin.hardware.run import HardwareConfig

    check_args(args)
    start = StartConfig(ask=not args.approach, speed_fraction=args.approach_speed)
    steps = steps if steps is not None else args.steps
    # A bad calibration file ends the run here, before any bus, process or arm is opened.
    calibration = CameraCalibration.load(args.calibration) if args.calibration else None
    if args.backend == "kinova":
        arm = arm_config("kinova", library=args.kinova_lib, serial=args.kinova_serial, control_dt=control_timestep)
        return HardwareConfig(args.board, arm, args.camera, calibration, seed=args.seed, steps=steps, start=start)
    world = None
    interface, channel = args.can_interface, args.can_channel
    if args.emulate_arm:
        # The stand-in is hardware the PC does not run: always a process of its own, on a
        # bus that reaches it (a private udp_multicast one for --can-interface virtual).
        human, seed = person if person is not None else (args.human, args.seed)
        world = EmulatedWorld(args.board, human, seed, EmulatorConfig(seed=seed, realtime=args.realtime))
        interface, channel = emulated_bus(interface, channel)
    timeout = {"feedback_timeout": STAND_IN_FEEDBACK_TIMEOUT} if args.emulate_arm else {}
    arm = arm_config(
        "can", interface=interface, channel=channel, bitrate=args.can_bitrate, control_dt=control_timestep,
        realtime=args.realtime, **timeout,
    )
    return HardwareConfig(
        board=args.board, arm=arm, camera=args.camera,
        calibration=calibration, world=world, seed=args.seed, steps=steps, start=start,
    )


def run_arm(args: argparse.Namespace) -> int:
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
                on_summary=_print_summary,
            )
    return 0


def _print_summary(summary) -> None:
    """The episode's line, and a warning line when the camera rarely saw the ball."""
    import sys

    print(summary.line(), flush=True)
    if (warning := summary.warning()) is not None:
        print(f"twin run: warning: {warning}", file=sys.stderr, flush=True)
