"""The hardware run, end to end on python-can's virtual bus with the arm emulated."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import twin
from cli.main import main
from control.human import ScriptedHuman
from twin.camera.calibration import CameraCalibration
from twin.hardware.mirror import Mirror
from twin.policies import level_command
from twin.recording import read_episode

from tests.ports import free_udp_channel

pytestmark = pytest.mark.realtime


def test_the_mirror_predicts_an_identical_twin_to_within_millimetres():
    human = ScriptedHuman(lambda t: np.array([0.5 * np.sin(1.5 * t), 0.4 * np.cos(t)]))
    world = twin.load("walled", seed=0, human=human)
    world.reset()
    mirror = Mirror(twin.load("walled", seed=0))
    mirror.reset(world.physics.joint_positions())
    dt = world.control_timestep()
    ball_gaps = []
    for step in range(60):
        gap = mirror.update(
            world.physics.joint_positions(),
            world.physics.joint_velocities(),
            world.physics.ball_in_board()[0][:2],
            dt,
        )
        if step > 5:
            ball_gaps.append(gap.ball)
        q = mirror.task.command_robot(level_command(mirror.observation))
        mirror.predict(q)
        world.task.command_human(world.physics)
        world.physics.data.ptr.ctrl[world.physics.arm_ctrl] = q
        world.physics.step(25)
        world.task.after_step(world.physics)
    assert np.median(ball_gaps) < 0.003
    # The mirror infers the board's pose from the arm's grip; the world's grip weld gives
    # a little under the human's pull, which the mirror does not see (a known gap).
    np.testing.assert_allclose(
        mirror.observation["board_angles"], world.physics.board_angles(), atol=np.deg2rad(2.5)
    )


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_twin_run_on_can_with_the_emulated_arm_and_the_rendered_camera_completes_an_episode(tmp_path):
    argv = [
        sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "udp_multicast",
        "--can-channel", free_udp_channel(), "--emulate-arm", "--camera", "sim", "--board", "walled",
        "--human", "sine", "--steps", "80", "--record", str(tmp_path),
    ]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr[-2000:]
    line = out.stdout.strip().splitlines()[-1]
    assert "80 steps" in line and "twin-vs-measured gap" in line
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert episode.meta["backend"] == "can" and episode.meta["steps_run"] == 80
    # The CAN frames carry no current: the series is there, NaN; the torques are measured.
    assert np.all(np.isnan(episode["joint_currents"])) and np.all(np.isfinite(episode["joint_torques"]))
    # The camera's rate is the renderer's on a shared machine: the ball is counted, not timed.
    seen = episode["ball_seen"] > 0
    assert seen.sum() >= 4
    gaps = episode["ball_gap"][np.isfinite(episode["ball_gap"])]
    assert gaps.size > 5 and np.median(gaps) < 0.02
    # The arm really moved as commanded: measured joints follow the targets.
    assert np.max(np.abs(episode["joint_positions"][-1] - episode["joint_targets"][-1])) < np.deg2rad(5)


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_emulate_arm_on_the_virtual_bus_runs_its_world_in_a_process_of_its_own_on_a_private_bus():
    argv = [
        sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "virtual",
        "--can-channel", f"twin-e2e-{uuid.uuid4().hex[:8]}", "--emulate-arm", "--camera", "sim",
        "--board", "walled", "--human", "sine", "--steps", "20",
    ]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=110)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "20 steps" in out.stdout and "tracking error median" in out.stdout


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "--backend can needs --can-interface, --can-channel, --camera"),
        (["--can-interface", "virtual", "--can-channel", "x", "--camera", "sim"], "the virtual bus reaches only this process"),
        (["--can-interface", "virtual", "--can-channel", "x", "--camera", "0"], "needs --calibration FILE"),
    ],
)
def test_incomplete_hardware_arguments_end_with_one_clear_line(extra, message, capsys):
    assert main(["run", "--backend", "can", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def _run_beside_emulate_arm(tmp_path: Path, *emulator_options: str) -> tuple[subprocess.CompletedProcess, bool, int, str]:
    """``twin run --backend can`` of 60 steps against ``twin emulate-arm --world walled`` in
    another process; returns the run, whether the emulator still ran when the run ended, and
    the emulator's exit code and stderr after Ctrl-C."""
    channel = free_udp_channel()
    can = ["--can-interface", "udp_multicast", "--can-channel", channel]
    emulator = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "emulate-arm", *can, "--world", "walled", "--human", "sine",
         "--duration", "200", *emulator_options],
        stderr=subprocess.PIPE, text=True,
    )
    try:
        run = subprocess.run(
            [sys.executable, "-m", "cli.main", "run", "--backend", "can", *can, "--camera", "sim",
             "--board", "walled", "--steps", "60", "--record", str(tmp_path)],
            capture_output=True, text=True, timeout=200,
        )
        still_running = emulator.poll() is None
    finally:
        emulator.send_signal(signal.SIGINT)
        emulator_err = emulator.communicate(timeout=20)[1]
    return run, still_running, emulator.returncode, emulator_err


def _commands_taken(emulator_err: str) -> int:
    """The position commands the emulator's summary line counts."""
    return int(emulator_err.strip().splitlines()[-1].split(" cycles, ")[1].split()[0])


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_twin_run_against_twin_emulate_arm_in_another_process_completes_an_episode(tmp_path):
    run, still_running, emulator_code, emulator_err = _run_beside_emulate_arm(tmp_path)
    assert still_running, "the emulator process ended early"
    assert run.returncode == 0, run.stderr[-2000:]
    line = run.stdout.strip().splitlines()[-1]
    assert "60 steps" in line and "twin-vs-measured gap" in line and "CAN feedback gap p99" in line
    assert "tracking error median" in line, "the run knows the emulator's ball (ground truth)"
    assert emulator_code == 0, emulator_err
    commands = _commands_taken(emulator_err)
    assert commands >= 6 * 55, emulator_err  # every step's six position commands crossed over
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert episode.meta["steps_run"] == 60 and (episode["ball_seen"] > 0).sum() >= 3
    assert np.max(np.abs(episode["joint_positions"][-1] - episode["joint_targets"][-1])) < np.deg2rad(5)


def test_a_sim_camera_without_an_emulated_world_says_what_to_start():
    from robots.mico.config import CanArmConfig
    from twin.hardware.errors import HardwareError
    from twin.hardware.run import HardwareConfig, hardware_rig

    config = HardwareConfig("walled", CanArmConfig("udp_multicast", free_udp_channel()), "sim", world_wait=0.3)
    with pytest.raises(HardwareError, match="no world heard from an emulator.*twin emulate-arm --world walled"):
        with hardware_rig(config):
            pass


@pytest.mark.parametrize("camera", ["7", "broken.mp4"], ids=["no-device", "broken-video"])
@pytest.mark.slow
def test_a_camera_that_will_not_open_is_one_clear_line_before_the_arm_is_enabled(tmp_path, camera, capsys, monkeypatch):
    calibration = CameraCalibration.from_fovy(45.0, 640, 480).save(tmp_path / "calibration.json")
    (tmp_path / "broken.mp4").write_bytes(b"\x00not a video" * 100)
    monkeypatch.chdir(tmp_path)
    connects = []
    monkeypatch.setattr("robots.mico.can_arm.CanMico.connect", lambda self: connects.append(self))
    argv = ["run", "--backend", "can", "--can-interface", "virtual", "--can-channel", f"cam-{uuid.uuid4()}",
            "--emulate-arm", "--camera", camera, "--calibration", str(calibration), "--board", "walled"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the camera did not open" in err[0] and "the arm was not enabled" in err[0], err
    assert connects == []


@pytest.mark.slow
def test_a_camera_process_that_stops_says_why(tmp_path):
    from twin.hardware.camera_process import ProcessCamera
    from twin.hardware.errors import HardwareError

    camera = ProcessCamera("no-such-board", ("127.0.0.1", 9), 64, 48)
    try:
        deadline = time.monotonic() + 60
        with pytest.raises(HardwareError, match="the sim camera's process stopped: .*no-such-board"):
            while time.monotonic() < deadline:
                assert camera.read() is None
                time.sleep(0.05)
    finally:
        camera.close()


def _descendants(pid: int) -> dict[int, str]:
    """The processes under ``pid`` (children, theirs, ...) with their command lines."""
    found: dict[int, str] = {}
    todo = [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").glob("*"):
            try:  # threads and processes come and go while they are read
                children = [int(c) for c in (task / "children").read_text().split()]
            except FileNotFoundError:
                continue
            for child in children:
                try:
                    found[child] = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                except FileNotFoundError:
                    continue
                todo.append(child)
    return found


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie that its new parent has not reaped yet does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _within(seconds: float, condition) -> bool:
    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_run_killed_mid_episode_has_the_arm_stopped_and_leaves_no_process_behind(tmp_path):
    from robots.mico.bus import bus_config
    from robots.mico.config import EmulatorConfig
    from twin.hardware.world import WorldStandIn, WorldStream, world_address
    from twin.humans import make_human

    channel = free_udp_channel()
    bus = bus_config("udp_multicast", channel)
    # The arm and its world in this process, as twin emulate-arm --world in another terminal;
    # the gateway's own heartbeat watch is off, so servos that go off were stopped by a frame.
    env = twin.load("walled", seed=0, human=make_human("sine", 0, "walled"))
    world = WorldStandIn(env, bus, "walled", EmulatorConfig(pc_timeout=600.0), stream=WorldStream(world_address(bus), "walled"))
    world.start()
    argv = [sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "udp_multicast",
            "--can-channel", channel, "--camera", "sim", "--board", "walled", "--steps", "2000"]
    log = tmp_path / "stderr.txt"
    run = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=log.open("w"))
    try:
        assert _within(150.0, lambda: world.emulator.commands > 60 or run.poll() is not None)
        assert run.poll() is None and world.error is None, log.read_text()[-2000:]  # the episode is under way
        processes = _descendants(run.pid)
        assert any("robots.mico.io_process" in c for c in processes.values()), processes
        assert any("twin.hardware.camera_process" in c for c in processes.values()), processes
        assert world.emulator.servo_on
        run.kill()
        run.wait()
        assert _within(1.0, lambda: not world.emulator.servo_on), "the orphaned CAN I/O process stopped the arm"
        assert not world.emulator.pc_lost and world.error is None
        assert _within(5.0, lambda: not any(_alive(pid) for pid in processes)), _descendants(1)
    finally:
        run.kill()
        run.wait()
        world.close()


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_run_with_an_emulated_arm_killed_mid_episode_takes_its_emulator_along():
    argv = [sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "virtual",
            "--can-channel", "killed", "--emulate-arm", "--camera", "sim", "--board", "walled", "--steps", "2000"]
    run = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert _within(150.0, lambda: any("robots.mico.io_process" in c for c in _descendants(run.pid).values()))
        time.sleep(1.0)
        processes = _descendants(run.pid)
        assert any("multiprocessing" in c for c in processes.values()), processes  # the emulator's
        run.kill()
        run.wait()
        assert _within(5.0, lambda: not any(_alive(pid) for pid in processes)), {
            pid: c for pid, c in processes.items() if _alive(pid)
        }
    finally:
        run.kill()
        run.wait()


def test_emulate_arm_on_a_channel_where_another_arm_answers_is_refused_before_anything_starts(tmp_path, capsys):
    from robots.mico.bus import bus_config
    from robots.mico.config import EmulatorConfig
    from robots.mico.emulator import ArmEmulator

    channel = free_udp_channel()
    with ArmEmulator(bus_config("udp_multicast", channel), EmulatorConfig(seed=0)) as other:
        argv = ["run", "--backend", "can", "--can-interface", "udp_multicast", "--can-channel", channel,
                "--emulate-arm", "--camera", "sim", "--board", "walled", "--steps", "20", "--record", str(tmp_path)]
        assert main(argv) == 2
        assert other.commands == 0, "the run commanded the other arm"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"frames of another arm or PC heard on udp_multicast:{channel}" in err[0]
    assert "give --emulate-arm a --can-channel of its own" in err[0]
    assert not list(tmp_path.glob("episode_*"))


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_twin_run_against_twin_emulate_arm_with_every_frame_200_ms_late_stops_in_one_line(tmp_path):
    run, _, _, emulator_err = _run_beside_emulate_arm(tmp_path, "--fault", "delay=0.2")
    err = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(err) == 1, run.stderr[-2000:]
    assert err[0].startswith("twin run: error: ") and "ms late or later" in err[0], err[0]
    commands = _commands_taken(emulator_err)
    assert commands == 0, "no target reached the arm over a link 200 ms late"


def _run_until_commanded(channel: str, tmp_path: Path, world, commands: int) -> subprocess.Popen:
    argv = [sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "udp_multicast",
            "--can-channel", channel, "--camera", "sim", "--board", "walled", "--steps", "2000",
            "--record", str(tmp_path)]
    run = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert _within(150.0, lambda: world.emulator.commands > commands or run.poll() is not None)
    assert run.poll() is None, run.communicate()[1][-2000:]
    return run


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize(
    "fault, message",
    [
        ({"stuck_joint": 1}, "joint_1's reading has not changed for"),
        ({"jump_joint": 4}, "joint_4 read"),
        ({"nan_joint": 2}, "joint_2's position reading saturated"),
    ],
    ids=["stuck", "jump", "nan"],
)
def test_a_reading_fault_mid_episode_ends_the_run_in_one_line_with_only_the_ramp_after_it(tmp_path, fault, message):
    from robots.mico.bus import bus_config
    from robots.mico.config import EmulatorConfig
    from robots.mico.safety import stopping_ramp
    from twin.hardware.world import WorldStandIn, WorldStream, world_address
    from twin.humans import make_human
    from twin.task import CONTROL_TIMESTEP

    channel = free_udp_channel()
    bus = bus_config("udp_multicast", channel)
    env = twin.load("walled", seed=0, human=make_human("sine", 0, "walled"))
    # Real-time where allowed, as twin emulate-arm runs it: the gateway's own microcontroller,
    # which this test process's other threads must not delay past the 50 ms feedback timeout.
    emulation = EmulatorConfig(pc_timeout=600.0, realtime=True)
    world = WorldStandIn(env, bus, "walled", emulation, stream=WorldStream(world_address(bus), "walled"))
    world.start()
    try:
        run = _run_until_commanded(channel, tmp_path, world, 6 * 40)
        world.emulator.inject(**fault)
        injected = time.monotonic()
        _, stderr = run.communicate(timeout=60)
        assert run.returncode == 2, stderr[-2000:]
        err = stderr.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("twin run: error: ") and message in err[0], err
        assert _within(2.0, lambda: not world.emulator.servo_on), "the stop ended in StopServo"
        # What the arm took after the fault: at most the detection time's commands, then
        # the ramp: never more than the ramp from full speed adds to the travel.
        late = [(t, j, q) for t, j, q in list(world.emulator.received) if t > injected]
        allowed = {"stuck_joint": 0.2 + 0.35, "jump_joint": 0.1, "nan_joint": 0.1}[next(iter(fault))]
        ramp_points = len(stopping_ramp(np.full(6, 0.838), dt=CONTROL_TIMESTEP))
        cycles = len(late) / 6
        assert cycles <= allowed / CONTROL_TIMESTEP + ramp_points + 2, (cycles, late[-12:])
        assert read_episode(sorted(tmp_path.glob("episode_*.npz"))[0]).meta["steps_run"] > 0, "the episode is kept"
    finally:
        world.close()


class _RunningEmulator:
    """The run's emulator process as _said_of_the_emulated_arm asks it: alive, no last words."""

    def check(self) -> None:
        pass


def test_a_silent_emulated_arm_is_said_to_be_the_busy_machines_not_a_missing_emulator():
    from robots.mico.errors import GatewayLost
    from twin.hardware.errors import HardwareError
    from twin.hardware.run import _said_of_the_emulated_arm

    lost = GatewayLost("nothing heard from the gateway for 104 ms (no state, no heartbeat; feedback timeout 100 ms); "
                       "the arm was stopped", "udp_multicast", "239.74.163.2:40000", 1_000_000)
    with pytest.raises(HardwareError) as info:
        with _said_of_the_emulated_arm(_RunningEmulator()):
            raise lost
    message = str(info.value)
    assert message.startswith("the emulated arm (a process this run started, still running) fell silent: nothing heard")
    assert "too busy" in message and "is the emulator running" not in message and len(message.splitlines()) == 1
    with pytest.raises(GatewayLost, match="is the emulator running"):  # another terminal's emulator: the hint holds
        with _said_of_the_emulated_arm(None):
            raise lost


class _ArmLostAt(__import__("gymnasium").Wrapper):
    """The board's env whose ``n``-th step raises as an arm that fell silent would."""

    def __init__(self, env, n: int) -> None:
        super().__init__(env)
        self.n, self.steps = n, 0

    def step(self, action):
        self.steps += 1
        if self.steps == self.n:
            from robots.mico.errors import GatewayLost

            raise GatewayLost("nothing heard from the gateway for 104 ms", "udp_multicast", "239.74.163.2:40000", 1_000_000)
        return self.env.step(action)


@pytest.mark.slow
def test_a_session_episode_cut_off_by_the_arm_keeps_its_recording(tmp_path):
    from learning.study.session import EpisodeLog
    from robots.mico.errors import GatewayLost
    from twin.gym_env import BoardEnv

    log = EpisodeLog(_ArmLostAt(BoardEnv("walled", steps=50), 8), tmp_path, {"backend": "can"}, lambda episode: None)
    log.reset(seed=0)
    with pytest.raises(GatewayLost):
        for _ in range(50):
            log.step(np.zeros(2))
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert episode.meta["steps_run"] == 7 and episode.meta["backend"] == "can"
