"""``twin run --backend can``: checks the hardware arguments and runs :mod:`twin.hardware.episode`."""

from __future__ import annotations

import argparse
import signal
import sys

from cli.commands.common import make_viewer
from twin.errors import TwinError
from twin.policies import make_policy
from twin.recording import open_recording_folder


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


# How long the run waits for the emulator's world before saying it heard none [s].
WORLD_WAIT = 15.0


def run_can(args: argparse.Namespace) -> int:
    import twin
    from robots.mico.bus import bus_config, favour_io_threads
    from robots.mico.can_arm import CanMico
    from twin.camera.calibration import CameraCalibration
    from twin.camera.sources import open_source, parse_source
    from twin.camera.tracker import BallTracker
    from twin.hardware.episode import LatestFrame, Mirror, run_hardware_episode
    from twin.hardware.emulator_process import EmulatorProcess
    from twin.hardware.world import RemoteWorld, world_address

    check_args(args)
    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    policy = make_policy(args.robot, args.seed)
    folder = open_recording_folder(args.record)  # a bad --record DIR stops here, before the arm moves
    source = parse_source(args.camera)
    world = None
    emulator = None
    interface, channel = args.can_interface, args.can_channel
    if args.emulate_arm:
        # The stand-in is hardware the PC does not run: always a process of its own.
        emulator = EmulatorProcess.start(
            interface, channel, args.can_bitrate, args.board, args.human, args.seed, args.realtime,
        )
        interface, channel = emulator.interface, emulator.channel
    can_config = bus_config(interface, channel, args.can_bitrate)
    if args.emulate_arm or source == "sim":
        world = RemoteWorld(twin.load(args.board), world_address(can_config), args.board)
    mirror = Mirror(twin.load(args.board, seed=args.seed, steps=args.steps))
    arm = CanMico(
        interface, channel, bitrate=args.can_bitrate,
        control_dt=mirror.env.control_timestep(), realtime=args.realtime,
    )
    # Everything that can fail without the arm fails here, one line each, before it is enabled.
    if source == "sim":
        model = world.physics.model.ptr
        fovy = float(model.cam_fovy[model.camera("overhead").id])
        calibration = (
            CameraCalibration.load(args.calibration) if args.calibration
            else CameraCalibration.from_fovy(fovy, 640, 480)
        )
        if isinstance(world, RemoteWorld):
            try:
                world.wait_first(WORLD_WAIT)
            except BaseException:
                if emulator is not None:
                    emulator.stop()
                raise
        camera = LatestFrame(world.camera)
    else:
        calibration = CameraCalibration.load(args.calibration)
        camera = LatestFrame(lambda: open_source(source))
    tracker = BallTracker.for_board(args.board, calibration)
    try:
        camera.wait_ready()
    except BaseException:
        camera.close()
        if world is not None:
            world.close()
        if emulator is not None:
            emulator.stop()
        raise
    # Ctrl-C must stop the arm at once, whatever the loop is doing; the loop then unwinds.
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum, frame):
        arm.stop()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    args.view_speed = 0.0  # the hardware loop keeps wall-clock time itself
    observers = make_viewer(args, mirror.env)
    try:
        with arm:
            if args.realtime and not arm.is_realtime:
                print("twin run: note: the CAN I/O thread runs at normal priority (real-time "
                      "needs root or CAP_SYS_NICE)", file=sys.stderr)
            for episode in range(args.episodes):
                summary = run_hardware_episode(
                    arm, camera, tracker, mirror, policy, args.steps, world=world, record_path=folder,
                    meta={"seed": args.seed, "robot": args.robot, "human": args.human if args.emulate_arm else "person"},
                    observers=observers, episode=episode,
                )
                print(summary.line())
    finally:
        signal.signal(signal.SIGINT, previous)
        for observer in observers:
            observer.close()
        camera.close()
        if world is not None:
            world.close()
        if emulator is not None:
            emulator.stop()
    return 0

