"""``twin run --backend can``: checks the hardware arguments and runs :mod:`twin.hardware.episode`."""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile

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
    from twin.hardware.world import RemoteWorld, WorldStandIn, world_address

    check_args(args)
    # A bad calibration file ends the run before any bus is opened (python-can warns of an
    # open bus at exit, after the error line).
    calibration = CameraCalibration.load(args.calibration) if args.calibration else None
    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    policy = make_policy(args.robot, args.seed)
    folder = open_recording_folder(args.record)  # a bad --record DIR stops here, before the arm moves
    can_config = bus_config(args.can_interface, args.can_channel, args.can_bitrate)
    source = parse_source(args.camera)
    world = None
    emulator = None
    if args.emulate_arm and args.can_interface != "virtual":
        # The bus crosses processes: the stand-in runs as `twin emulate-arm --world` in a
        # process (and session) of its own, as in the two-terminal way.
        emulator = _start_emulator_process(args)
        world = RemoteWorld(twin.load(args.board), world_address(can_config), args.board)
    elif args.emulate_arm:
        human = make_human(args.human, args.seed, args.board)
        world = WorldStandIn(
            twin.load(args.board, seed=args.seed, human=human), can_config, args.board,
            realtime=args.realtime,
        )
    elif source == "sim":
        world = RemoteWorld(twin.load(args.board), world_address(can_config), args.board)
    mirror = Mirror(twin.load(args.board, seed=args.seed, steps=args.steps))
    arm = CanMico(
        args.can_interface, args.can_channel, bitrate=args.can_bitrate,
        control_dt=mirror.env.control_timestep(), realtime=args.realtime,
    )
    # Everything that can fail without the arm fails here, one line each, before it is enabled.
    if source == "sim":
        model = world.physics.model.ptr
        fovy = float(model.cam_fovy[model.camera("overhead").id])
        calibration = calibration or CameraCalibration.from_fovy(fovy, 640, 480)
        if isinstance(world, RemoteWorld):
            try:
                world.wait_first(WORLD_WAIT)
            except BaseException:
                _stop_emulator_process(emulator)
                raise
        camera = LatestFrame(world.camera)
    else:
        camera = LatestFrame(lambda: open_source(source))
    tracker = BallTracker.for_board(args.board, calibration)
    try:
        if isinstance(world, WorldStandIn):
            world.start()  # the stand-in renders once it steps
        camera.wait_ready()
    except BaseException:
        camera.close()
        if world is not None:
            world.close()
        _stop_emulator_process(emulator)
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
        _stop_emulator_process(emulator)
    return 0


def _start_emulator_process(args: argparse.Namespace) -> subprocess.Popen:
    """``twin emulate-arm --world BOARD`` for this run, in a session of its own."""
    log = tempfile.TemporaryFile(mode="w+")
    argv = [
        sys.executable, "-m", "cli.main", "emulate-arm", "--can-interface", args.can_interface,
        "--can-channel", args.can_channel, "--bitrate", str(args.can_bitrate), "--world", args.board,
        "--human", args.human, "--seed", str(args.seed), "--realtime" if args.realtime else "--no-realtime",
    ]
    process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True)
    process.log = log  # type: ignore[attr-defined]
    return process


def _stop_emulator_process(process: subprocess.Popen | None) -> None:
    """Stops the emulator's process; says on stderr what stopped it if it failed."""
    if process is None:
        return
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    log = process.log  # type: ignore[attr-defined]
    log.seek(0)
    lines = log.read().strip().splitlines()
    log.close()
    if process.returncode not in (0, -signal.SIGTERM) and lines:
        print(f"twin run: the emulator's process: {lines[-1]}", file=sys.stderr)
