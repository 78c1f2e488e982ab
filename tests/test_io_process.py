"""CanMico's I/O process: real python-can buses (udp_multicast) and real processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

import twin

from robots.mico.bus import bus_config
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig, EmulatorConfig
from robots.mico.emulator import ArmEmulator
from robots.mico.errors import ArmStopped, IOProcessLost, MicoError
from twin.hardware.world import RemoteWorld, world_address
from tests.ports import free_udp_channel
from twin.recording import read_episode

pytestmark = [pytest.mark.timeout(60), pytest.mark.realtime]

DT = 0.01
# The emulator's PC-heartbeat timeout in these tests [s]: long, so servos that go off were
# turned off by a StopServo frame, not by the gateway missing the heartbeat.
NO_HEARTBEAT_STOP = 60.0


@pytest.fixture
def channel() -> str:
    return free_udp_channel()


@pytest.fixture
def emulator(channel: str) -> Iterator[ArmEmulator]:
    """The arm in this process's thread, answering on a bus that crosses processes."""
    with ArmEmulator(bus_config("udp_multicast", channel), EmulatorConfig(pc_timeout=NO_HEARTBEAT_STOP)) as emulator:
        yield emulator


def _wait_for(condition, seconds: float = 5.0) -> bool:
    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


def _drive(arm: CanMico, seconds: float) -> None:
    q = arm.read_state().position
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        arm.send_targets(q)
        time.sleep(DT)


@pytest.mark.slow
def test_the_link_runs_in_a_process_of_its_own_and_drives_the_arm(channel: str, emulator: ArmEmulator) -> None:
    with CanMico(CanArmConfig("udp_multicast", channel, control_dt=DT)) as arm:
        assert arm.io_pid is not None and arm.io_pid != os.getpid()
        start = arm.read_state().position
        goal = start + np.deg2rad([3, -3, 3, 5, -5, 5])
        for _ in range(60):
            sent = arm.send_targets(goal)
            time.sleep(DT)
        assert np.all(np.abs(sent - arm.read_state().position) < np.deg2rad(1.5))
        assert arm.replies >= 6 * 50, "the counters come back with each answer"
        pid = arm.io_pid
    assert _wait_for(lambda: not Path(f"/proc/{pid}").exists()), "the I/O process ended with the connection"
    assert not emulator.servo_on, "disconnect stopped the servos"


def test_a_killed_io_process_stops_the_arm_and_raises_one_error_of_the_package(
    channel: str, emulator: ArmEmulator
) -> None:
    arm = CanMico(CanArmConfig("udp_multicast", channel, control_dt=DT))
    arm.connect()
    try:
        _drive(arm, 0.2)
        assert emulator.servo_on
        os.kill(arm.io_pid, signal.SIGKILL)
        with pytest.raises(IOProcessLost) as raised:
            _drive(arm, 2.0)
        message = str(raised.value)
        assert isinstance(raised.value, MicoError) and "\n" not in message
        assert "died (killed by SIGKILL)" in message and "StopServo was sent" in message
        assert _wait_for(lambda: not emulator.servo_on, 1.0), "the arm was stopped from the run's process"
        with pytest.raises(IOProcessLost):
            arm.read_state()  # raised again, until disconnect
    finally:
        arm.disconnect()
    assert not arm.is_connected


# A run's process: connects to the emulator on the channel, says its I/O process, then waits.
_PARENT = """
import sys, time
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig
arm = CanMico(CanArmConfig("udp_multicast", sys.argv[1]))
arm.connect()
print(arm.io_pid, flush=True)
time.sleep(60)
"""


@pytest.mark.slow
def test_an_io_process_whose_parent_dies_stops_the_arm_and_ends(channel: str, emulator: ArmEmulator) -> None:
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, channel], stdout=subprocess.PIPE, text=True)
    try:
        io_pid = int(parent.stdout.readline())
        assert emulator.servo_on
        parent.kill()
        parent.wait()
        assert _wait_for(lambda: not emulator.servo_on), "the orphaned I/O process sent StopServo"
        assert _wait_for(lambda: not Path(f"/proc/{io_pid}").exists()), "and ended"
    finally:
        parent.kill()
        parent.wait()


@pytest.mark.slow
def test_stop_from_a_signal_handler_stops_the_arm_at_once(channel: str, emulator: ArmEmulator) -> None:
    with CanMico(CanArmConfig("udp_multicast", channel, control_dt=DT)) as arm:
        _drive(arm, 0.1)
        previous = signal.signal(signal.SIGALRM, lambda signum, frame: arm.stop())
        try:
            signal.setitimer(signal.ITIMER_REAL, 0.1)
            with pytest.raises(ArmStopped):
                _drive(arm, 2.0)
        finally:
            signal.signal(signal.SIGALRM, previous)
        assert _wait_for(lambda: not emulator.servo_on, 1.0)


# The arm alone in a process of its own, until its stdin closes.
_EMULATOR = """
import sys
from robots.mico.bus import bus_config
from robots.mico.emulator import ArmEmulator
with ArmEmulator(bus_config("udp_multicast", sys.argv[1])) as e:
    print("ready", flush=True)
    sys.stdin.read()
print(e.error, flush=True)
"""


def _hold_the_gil(seconds: float) -> float:
    """Holds this process's interpreter for at least ``seconds`` in one C call (``sum`` over a
    ``range`` runs no bytecode, so no other thread of this process runs meanwhile); returns
    how long that call held it [s]. The call grows until it lasts long enough: its speed
    depends on what else the cores run."""
    n = 1_000_000
    while True:
        start = time.perf_counter()
        sum(range(n))
        took = time.perf_counter() - start
        if took >= seconds:
            return took
        n = int(n * min(max(1.5, 1.2 * seconds / max(took, 1e-6)), 50))


@pytest.mark.slow
def test_a_main_thread_holding_the_gil_for_a_second_does_not_starve_the_feedback(channel: str) -> None:
    emulator = subprocess.Popen(
        [sys.executable, "-c", _EMULATOR, channel], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert emulator.stdout.readline().strip() == "ready"
        with CanMico(CanArmConfig("udp_multicast", channel, control_dt=DT)) as arm:
            _drive(arm, 0.2)
            before = arm.feedback_gaps().size
            held = _hold_the_gil(1.0)
            state = arm.read_state()  # raises if the feedback timed out meanwhile
            age = time.monotonic() - state.timestamp
            gaps = arm.feedback_gaps()[before:]
    finally:
        out, _ = emulator.communicate(timeout=10)
    assert held >= 1.0, "the premise: this process was busy for a second"
    assert age < arm.feedback_timeout
    assert gaps.size >= 6 * 50, "the I/O process took in the states while this one was busy"
    assert gaps.max() < arm.feedback_timeout
    assert out.strip() == "None", "the emulator ran without an error"


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_twin_run_whose_io_process_is_killed_mid_episode_says_one_line_and_keeps_the_recording(tmp_path) -> None:
    channel = free_udp_channel()
    argv = [
        sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "udp_multicast",
        "--can-channel", channel, "--emulate-arm", "--camera", "sim", "--board", "walled", "--human", "sine",
        "--steps", "2000", "--record", str(tmp_path),
    ]
    # The test watches the emulated world as the run's camera does: the person lets go of
    # the ball once the run commands the arm, so a ball off its start is an episode under way.
    world = RemoteWorld(twin.load("walled"), world_address(bus_config("udp_multicast", channel)), "walled")
    run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        io_pid = _wait_for_io_process(run.pid, 150.0)
        assert _wait_for(lambda: world.packets > 0 and not world.ball_at_start, 60.0), "the episode began"
        time.sleep(0.5)  # mid-episode
        os.kill(io_pid, signal.SIGKILL)
        out, err = run.communicate(timeout=60)
    finally:
        world.close()
        run.kill()
        run.wait()
    assert run.returncode == 2, err[-2000:]
    errors = [line for line in err.splitlines() if line.startswith("twin run: error:")]
    assert len(errors) == 1 and "the CAN I/O process" in errors[0] and "killed by SIGKILL" in errors[0], err
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert 0 < episode.meta["steps_run"] < 2000 and len(episode["ball_seen"]) == episode.meta["steps_run"]


def _wait_for_io_process(parent: int, seconds: float) -> int:
    """The pid of the I/O process a process started, once it runs."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:  # threads and children come and go while they are read
                for pid in (task / "children").read_text().split():
                    if b"robots.mico.io_process" in Path(f"/proc/{pid}/cmdline").read_bytes():
                        return int(pid)
            except FileNotFoundError:
                continue
        time.sleep(0.05)
    raise AssertionError(f"no I/O process under pid {parent} within {seconds:g} s")
