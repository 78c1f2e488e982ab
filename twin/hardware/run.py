"""The hardware run composed: the emulator's process, the bus, the camera and the arm,
opened in order and closed in reverse by one :class:`contextlib.ExitStack`.

:func:`hardware_rig` opens everything that can fail without the arm first (the recording
folder is the caller's, the stand-in world, the camera's first frame), each failure one
line, and only then connects the arm; Ctrl-C stops the arm at once whatever the loop is
doing. On the way out the arm is stopped and disconnected before the camera, the world
and the emulator's process go.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import signal
import sys
from typing import Callable, Iterator, Sequence

import twin
from robots.mico.arm import Arm, ArmConfig
from robots.mico.arm_configs import open_arm
from robots.mico.bus import channel_name, frames_heard, open_bus
from robots.mico.errors import GatewayLost
from twin.camera.calibration import CameraCalibration
from twin.camera.errors import CameraError
from twin.camera.sources import FrameSource, open_source, parse_source
from twin.camera.tracker_process import TrackerProcess
from twin.hardware.approach import Approach, StartConfig, approach_grip_pose, confirm_approach
from twin.hardware.camera_process import ProcessCamera
from twin.hardware.emulator_process import EmulatedWorld, EmulatorProcess
from twin.hardware.episode import Rig, level_board, run_hardware_episode
from twin.hardware.errors import HardwareError
from twin.hardware.mirror import Mirror
from twin.hardware.summary import HardwareSummary
from twin.hardware.world import RemoteWorld, World, world_address
from twin.observers import StepObserver
from twin.policies import Policy
from twin.recording import RecordingFolder
from twin.task import EPISODE_STEPS

# How long a run with --emulate-arm listens on its channel before its emulator starts [s]:
# an arm answers every 10 ms, so a channel in use is heard many times over.
CHANNEL_LISTEN = 0.25
# The sim camera's frame [px] and the camera of the scene it renders.
SIM_FRAME = (640, 480)
SIM_CAMERA = "overhead"


@dataclasses.dataclass(frozen=True)
class HardwareConfig:
    """Everything a hardware run is, built once by the command line.

    Attributes:
        board: The board's name.
        arm: The arm: the config of a backend of :data:`~robots.mico.arm_configs.ARM_CONFIGS`
            (a MICO over CAN, or over Kinova's USB command layer); its ``control_dt`` is the
            run's control period.
        camera: Ball camera: ``"sim"`` (renders the stand-in world), a device index, a video.
        calibration: The camera's calibration (loaded from its file by the caller, so that a
            bad file ends the run before anything opens); ``sim`` knows its own.
        world: What stands in for the real setup, or None on the real setup (with
            ``camera="sim"``: a ``twin emulate-arm --world`` of another terminal).
        seed: Seed of the mirror's twin.
        steps: Control steps per episode.
        world_wait: Longest wait for the stand-in world's first state [s].
        ball_wait: Longest wait for the emulated person's ball at its start [s].
        level_seconds: Time the run levels the board after an episode [s].
        start: How the arm is brought to the grip pose before the first episode.
    """

    board: str
    arm: ArmConfig
    camera: str
    calibration: CameraCalibration | None = None
    world: EmulatedWorld | None = None
    seed: int = 0
    steps: int = EPISODE_STEPS
    world_wait: float = 15.0
    ball_wait: float = 60.0
    level_seconds: float = 1.0
    start: StartConfig = dataclasses.field(default_factory=StartConfig)

    @property
    def control_timestep(self) -> float:
        """The run's control period [s]."""
        return self.arm.control_dt


def _open_world(config: HardwareConfig, stack: contextlib.ExitStack) -> tuple[World | None, EmulatorProcess | None]:
    """The stand-in world (in the emulator's process, or another terminal's) and the
    emulator's process if this run started it."""
    emulated = config.world
    if emulated is None and config.camera != "sim":
        return None, None  # the real setup: the camera sees the real ball
    bus = config.arm.bus
    if bus is None:
        raise HardwareError(
            "a stand-in world (--emulate-arm, --camera sim) is the CAN emulator's: it needs "
            "an arm on a CAN bus (--backend can); with another backend give the real camera "
            "(a device index or a video file) and its --calibration."
        )
    if emulated is not None:
        _refuse_a_used_channel(bus)
    else:  # a missing interface is named as one, not as a world that never came (15 s later)
        open_bus(bus).shutdown()
    process = stack.enter_context(EmulatorProcess(emulated, bus)) if emulated is not None else None
    world = stack.enter_context(contextlib.closing(RemoteWorld(twin.load(config.board), world_address(bus), config.board)))
    try:
        world.wait_first(config.world_wait)
    except HardwareError:
        if process is not None:
            process.check()  # the process's own words say more than "nothing heard"
        raise
    return world, process


@contextlib.contextmanager
def _said_of_the_emulated_arm(process: EmulatorProcess | None) -> Iterator[None]:
    """A silent gateway of the run's own emulated arm, said as it is: not "is the emulator
    running" (the run started it), but its last words if it stopped, or a busy machine."""
    try:
        yield
    except GatewayLost as exc:
        if process is None:
            raise
        process.check()
        silence = str(exc).split(" on interface=")[0]
        raise HardwareError(
            f"the emulated arm (a process this run started, still running) fell silent: {silence}; "
            "this machine was too busy for its 10 ms cycle: stop other busy processes, or give it "
            "real-time priority (--realtime, as root or with CAP_SYS_NICE)"
        ) from exc


def _refuse_a_used_channel(bus: dict) -> None:
    """The run's own emulated arm needs a channel of its own: on one where another arm or PC
    already talks, the run would command both arms and read both arms' states."""
    heard = frames_heard(bus, CHANNEL_LISTEN)
    if heard:
        raise HardwareError(
            f"--emulate-arm: {heard} frames of another arm or PC heard on {bus['interface']}:"
            f"{channel_name(bus)} in {CHANNEL_LISTEN:g} s, before this run's emulated arm started; "
            "give --emulate-arm a --can-channel of its own, or leave out --emulate-arm to run on "
            "the arm already there"
        )


def _calibration(config: HardwareConfig, world: World | None) -> CameraCalibration:
    if config.calibration is not None:
        return config.calibration
    model = world.physics.model.ptr
    fovy = float(model.cam_fovy[model.camera(SIM_CAMERA).id])
    return CameraCalibration.from_fovy(fovy, *SIM_FRAME)


def _camera_opener(config: HardwareConfig, world: World | None) -> Callable[[], FrameSource]:
    """Opens the camera in the tracker's process (picklable: no lambda)."""
    if config.camera == "sim":
        return functools.partial(ProcessCamera, world.board, world.stream_address, *SIM_FRAME)
    return functools.partial(open_source, parse_source(config.camera))


@contextlib.contextmanager
def _arm_stops_on_ctrl_c(arm: Arm) -> Iterator[None]:
    """Ctrl-C stops the arm at once, whatever the loop is doing; the loop then unwinds."""

    def on_sigint(signum: int, frame: object) -> None:
        arm.stop()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _person_places_ball() -> None:
    """On the real setup the person places the ball on its start mark and says ready."""
    print("place the ball on its start mark, then press Enter", file=sys.stderr, flush=True)
    sys.stdin.readline()


def _ball_ready(config: HardwareConfig, world: World | None, person_ready: Callable[[], None]) -> Callable[[], None]:
    if world is None:
        return person_ready
    return lambda: world.wait_ball_at_start(config.ball_wait)


@contextlib.contextmanager
def hardware_rig(
    config: HardwareConfig,
    person_ready: Callable[[], None] = _person_places_ball,
    confirm: Callable[[Approach, StartConfig], None] = confirm_approach,
) -> Iterator[Rig]:
    """Opens the run's parts in order (world, camera, arm) and closes them in reverse; the
    arm, once connected, is brought to the twin's grip pose (:mod:`twin.hardware.approach`).

    Args:
        config: The run.
        person_ready: On the real setup (no stand-in world), returns once the person has
            placed the ball on its start mark: by default they press Enter; a live session
            asks for its own ready press before each episode instead. A stand-in world's
            ball is waited for at its start.
        confirm: Announces the start move and returns once the person confirmed it (by
            default Enter on the terminal, unless ``config.start.ask`` is off).

    Raises:
        HardwareError: A part that did not start (the world, the camera); the arm was not
            enabled. The arm's own errors are :class:`~robots.mico.errors.MicoError`.
    """
    with contextlib.ExitStack() as stack:
        world, process = _open_world(config, stack)
        stack.enter_context(_said_of_the_emulated_arm(process))
        mirror = Mirror(twin.load(config.board, seed=config.seed, steps=config.steps,
                                  control_timestep=config.control_timestep))
        camera = stack.enter_context(
            TrackerProcess(_camera_opener(config, world), config.board, _calibration(config, world),
                           f"the camera {config.camera!r}")
        )
        try:
            camera.wait_ready()  # its first frame checked against the calibration
        except CameraError as exc:
            raise HardwareError(f"{str(exc).rstrip('.')}; the arm was not enabled") from exc
        arm = open_arm(config.arm)
        stack.enter_context(_arm_stops_on_ctrl_c(arm))
        stack.enter_context(arm)
        if config.arm.realtime and not arm.is_realtime:
            print("twin: note: the arm's I/O runs at normal priority (real-time needs root or "
                  "CAP_SYS_NICE)", file=sys.stderr)
        mirror.env.reset()  # the twin at its grip pose: where the first episode starts
        approach_grip_pose(arm, mirror.physics.joint_positions(), config.start, config.control_timestep, confirm)
        yield Rig(arm, camera, mirror, world, _ball_ready(config, world, person_ready))


def run_episodes(
    rig: Rig,
    config: HardwareConfig,
    policy: Policy,
    episodes: int,
    *,
    record_path: RecordingFolder | None = None,
    meta: dict | None = None,
    observers: Sequence[StepObserver] = (),
    on_summary: Callable[[HardwareSummary], None] = lambda summary: None,
) -> list[HardwareSummary]:
    """``episodes`` episodes of ``policy`` on the rig, the board levelled between them."""
    summaries = []
    for episode in range(episodes):
        if episode:
            level_board(rig, config.level_seconds)
        summary = run_hardware_episode(
            rig, policy, config.steps, episode=episode, record_path=record_path, meta=meta, observers=observers
        )
        on_summary(summary)
        summaries.append(summary)
    return summaries
