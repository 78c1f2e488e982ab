"""``twin run --backend can``: checks the hardware arguments and runs :mod:`twin.hardware.episode`."""

from __future__ import annotations

import argparse
import signal

from cli.commands.common import make_viewer
from twin.errors import TwinError
from twin.humans import make_human
from twin.policies import make_policy
from twin.recording import open_recording_folder


class HardwareArgumentError(TwinError, ValueError):
    """A combination of hardware arguments that cannot work; the message says which."""


def check_args(args: argparse.Namespace) -> None:
    missing = [f"--{n.replace('_', '-')}" for n in ("can_interface", "can_channel", "camera") if not getattr(args, n)]
    if missing:
        raise HardwareArgumentError(
            f"--backend can needs {', '.join(missing)} (e.g. --can-interface socketcan "
            "--can-channel can0 --camera 0, or --can-interface virtual --can-channel twin "
            "--emulate-arm --camera sim)."
        )
    if args.camera == "sim" and not args.emulate_arm:
        raise HardwareArgumentError(
            "--camera sim renders the stand-in twin and needs --emulate-arm; with a real arm "
            "give a camera device index or a video file."
        )
    if args.camera != "sim" and not args.calibration:
        raise HardwareArgumentError(
            f"--camera {args.camera} needs --calibration FILE (make one with twin calibrate-camera)."
        )


def run_can(args: argparse.Namespace) -> int:
    import twin
    from robots.mico.can_arm import CanMico
    from twin.camera.calibration import CameraCalibration
    from twin.camera.sources import open_source, parse_source
    from twin.camera.tracker import BallTracker
    from twin.hardware.episode import (
        LatestFrame,
        Mirror,
        WorldStandIn,
        run_hardware_episode,
    )

    check_args(args)
    policy = make_policy(args.robot, args.seed)
    folder = open_recording_folder(args.record)  # a bad --record DIR stops here, before the arm moves
    can_config = {"interface": args.can_interface, "channel": args.can_channel, "bitrate": args.can_bitrate}
    world = None
    if args.emulate_arm:
        human = make_human(args.human, args.seed, args.board)
        world = WorldStandIn(twin.load(args.board, seed=args.seed, human=human), can_config)
    mirror = Mirror(twin.load(args.board, seed=args.seed, steps=args.steps))
    source = parse_source(args.camera)
    if source == "sim":
        model = world.physics.model.ptr
        fovy = float(model.cam_fovy[model.camera("overhead").id])
        calibration = (
            CameraCalibration.load(args.calibration) if args.calibration
            else CameraCalibration.from_fovy(fovy, 640, 480)
        )
        camera = LatestFrame(world.snapshot_camera)
    else:
        calibration = CameraCalibration.load(args.calibration)
        camera = LatestFrame(lambda: open_source(source))
    try:
        camera.wait_ready()  # no camera: one line, before the arm is enabled
    except BaseException:
        camera.close()
        if world is not None:
            world.close()
        raise
    if world is not None:
        world.start()
    arm = CanMico(
        args.can_interface, args.can_channel, bitrate=args.can_bitrate,
        control_dt=mirror.env.control_timestep(),
    )
    tracker = BallTracker.for_board(args.board, calibration)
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
            for episode in range(args.episodes):
                summary = run_hardware_episode(
                    arm, camera, tracker, mirror, policy, args.steps, world=world, record_path=folder,
                    meta={"seed": args.seed, "robot": args.robot, "human": args.human if world else "person"},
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
    return 0
