"""Teleoperation: live inputs steer the human's edge in real time; silence holds; junk is dropped."""

from __future__ import annotations

import io
import math
import os
import pty
import re
import signal
import socket
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import evdev  # the 'gamepad' extra; the dev extra installs it for these tests
import numpy as np
import pytest

import twin
from cli.main import main
from control.errors import InputError
from control.teleop import encode_command, parse_input
from control.teleop.keyboard import KeyboardHuman
from control.teleop.protocol import MAGIC, is_newer
from control.teleop.udp import UdpHuman
from twin.errors import AssetError, UnknownNameError
from twin.policies import level_command, make_policy
from twin.recording import read_episode
from twin.realtime.teleop import StatusLine, run_teleop

ROOT = Path(__file__).resolve().parents[1]


def wait_until(condition, timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


class Sender:
    """Sends ``command(t)`` to an address at ``rate_hz`` on a thread, for ``seconds``."""

    def __init__(self, address, command, rate_hz: float = 100.0, seconds: float = math.inf) -> None:
        self.address, self.command, self.rate_hz, self.seconds = address, command, rate_hz, seconds
        self.stop = threading.Event()
        self.last_sent = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            start = time.monotonic()
            seq = 0
            while not self.stop.is_set() and time.monotonic() - start < self.seconds:
                sock.sendto(encode_command(seq, *self.command(time.monotonic() - start)), self.address)
                self.last_sent = time.monotonic()
                seq += 1
                self.stop.wait(max(0.0, start + seq / self.rate_hz - time.monotonic()))

    def __enter__(self) -> "Sender":
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def hold_still(observation):
    return np.zeros(2)


@pytest.mark.timeout(20)
@pytest.mark.slow
def test_udp_datagrams_on_loopback_steer_the_board(tmp_path):
    human = UdpHuman(0)
    try:
        env = twin.load("open", seed=0, human=human, steps=30)
        with Sender(human.address, lambda t: (1.0, -1.0)):
            summary = run_teleop(env, level_command, record_path=tmp_path / "e.npz", status=None)
    finally:
        human.close()
    episode = read_episode(tmp_path / "e.npz")
    roll, pitch = np.rad2deg(episode["board_angles"][-1])
    assert roll > 0.5 and pitch < -0.1  # the board follows the sign of each sent rate
    x, y = episode["ball_position"][-1]
    assert y < -0.05 and x < -0.02  # so the ball rolls toward the robot and to -x
    assert np.allclose(episode["human_action"][5:], [1.0, -1.0])
    # Paced at 20 Hz: never faster (a loaded machine only makes it slower, so no lower bound).
    assert 0.0 < summary.loop_rate_hz <= 21.0 and summary.episode.wall_seconds > 1.4
    assert summary.commands >= 25 and summary.latency_p50_ms > 0.0
    latencies = episode["input_latency"]
    assert np.isnan(latencies[0]) and np.nanmin(latencies) >= 0.0
    assert summary.latency_p50_ms == pytest.approx(np.nanmedian(latencies) * 1e3)


@pytest.mark.timeout(20)
@pytest.mark.slow
def test_a_silent_sender_makes_the_hand_hold_and_the_screen_say_so(tmp_path):
    human = UdpHuman(0)
    screen = Terminal()
    try:
        env = twin.load("open", seed=0, human=human, steps=30)
        with Sender(human.address, lambda t: (0.8, 0.4), seconds=0.4):
            summary = run_teleop(env, hold_still, record_path=tmp_path / "e.npz", status=screen)
    finally:
        human.close()
    episode = read_episode(tmp_path / "e.npz")
    silent = episode["input_silent"].astype(bool)
    live = np.flatnonzero(~silent)
    assert live.size >= 6, "the sender's commands were applied first"
    first_silent = live[-1] + 1
    assert silent[first_silent:].all() and first_silent < len(silent) - 10
    # Silence begins 200 ms after the last datagram (the loop samples every 50 ms).
    gap = episode["t"][first_silent] - episode["t"][live[-1]]
    assert 0.05 <= gap <= 0.3
    held = episode["human_target"][first_silent:]
    assert np.ptp(held, axis=0).max() == 0.0 and np.abs(held).max() > np.deg2rad(2.0)
    assert np.all(episode["human_action"][first_silent:] == 0.0)
    assert human.silent and summary.episode.steps == 30
    frames = screen.getvalue().split("\r\x1b[2K")
    assert len(frames) >= 5 and "input silent: holding" in frames[-1]
    assert "input live" in screen.getvalue()


@pytest.mark.timeout(10)
def test_garbage_datagrams_are_counted_by_reason_and_never_applied():
    human = UdpHuman(0)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(encode_command(10, 0.25, -0.25), human.address)
            assert wait_until(lambda: human.accepted == 1)
            garbage = [
                encode_command(11, 0.9, 0.9)[:15],
                encode_command(11, 0.9, 0.9) + b"\x00",
                b"XXXX" + encode_command(11, 0.9, 0.9)[4:],
                struct.pack("<4sIff", MAGIC, 11, math.nan, 0.0),
                struct.pack("<4sIff", MAGIC, 11, 0.0, math.inf),
                struct.pack("<4sIff", MAGIC, 11, 1.5, 0.0),
                encode_command(10, 0.9, 0.9),  # a duplicate
                encode_command(9, 0.9, 0.9),  # reordered: older than the last one accepted
            ]
            for packet in garbage:
                sock.sendto(packet, human.address)
            assert wait_until(lambda: human.received == 1 + len(garbage))
            assert human.act({}) == pytest.approx([0.25, -0.25])
            assert dict(human.dropped) == {
                "size": 2, "magic": 1, "not_finite": 2, "out_of_range": 1, "stale": 2,
            }  # fmt: skip
            assert human.accepted == 1 and "8 dropped" in human.status()
            sock.sendto(encode_command(11, -0.5, 0.5), human.address)
            assert wait_until(lambda: human.accepted == 2)
            assert human.act({}) == pytest.approx([-0.5, 0.5])
    finally:
        human.close()


def test_sequence_numbers_are_compared_across_the_wrap_around():
    assert is_newer(0, 2**32 - 1) and is_newer(11, 10)
    assert not is_newer(10, 10) and not is_newer(9, 10) and not is_newer(2**31 + 10, 10)


@pytest.mark.timeout(10)
def test_a_sender_that_restarts_from_zero_takes_over_after_a_silence():
    human = UdpHuman(0, hold_after=0.05)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(encode_command(1000, 0.5, 0.0), human.address)
            assert wait_until(lambda: human.accepted == 1)
            sock.sendto(encode_command(0, -0.5, 0.0), human.address)
            assert wait_until(lambda: human.received == 2)
            assert human.dropped["stale"] == 1  # within the silence window: reordered
            time.sleep(0.1)
            sock.sendto(encode_command(0, -0.5, 0.0), human.address)
            assert wait_until(lambda: human.accepted == 2)
            assert human.act({}) == pytest.approx([-0.5, 0.0])
    finally:
        human.close()


def test_a_sender_cannot_encode_an_out_of_range_command():
    with pytest.raises(InputError, match=r"roll rate must be a finite number in \[-1, 1\], got 1.5"):
        encode_command(0, 1.5, 0.0)


def test_a_port_in_use_is_named():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with pytest.raises(InputError, match=f"Cannot listen for UDP on 127.0.0.1:{port}"):
            UdpHuman(port)


@pytest.mark.timeout(20)
@pytest.mark.slow
def test_arrow_keys_through_a_pseudo_terminal_move_the_board_and_q_ends_the_session(tmp_path):
    master, slave = pty.openpty()
    saved = termios.tcgetattr(slave)
    human = KeyboardHuman(fd=slave)
    assert not termios.tcgetattr(slave)[3] & termios.ICANON  # cbreak while it reads

    def type_keys() -> None:
        for _ in range(40):  # a held key: the terminal repeats it every 30 ms
            os.write(master, b"\x1b[A")
            time.sleep(0.03)
        time.sleep(0.3)
        os.write(master, b"q")

    typist = threading.Thread(target=type_keys, daemon=True)
    try:
        env = twin.load("open", seed=0, human=human, steps=100)
        typist.start()
        summary = run_teleop(env, hold_still, record_path=tmp_path / "e.npz", status=None)
    finally:
        typist.join()
        human.close()
    assert termios.tcgetattr(slave) == saved  # the terminal is restored
    os.close(master)
    os.close(slave)
    episode = read_episode(tmp_path / "e.npz")
    assert np.rad2deg(episode["board_angles"][-1, 0]) > 3.0  # up: the ball toward the robot
    assert np.allclose(episode["human_action"][3:20], [human.rate, 0.0])
    assert summary.stop_reason == "q pressed" and summary.episode.stopped
    assert summary.episode.steps < 60 and episode.meta["stop_reason"] == "q pressed"
    assert human.keys_read == 41


@pytest.mark.timeout(10)
def test_an_escape_sequence_split_across_two_reads_is_one_key():
    master, slave = pty.openpty()
    human = KeyboardHuman(fd=slave, rate=0.3)
    try:
        os.write(master, b"\x1b")
        time.sleep(0.05)
        os.write(master, b"[Dx")
        assert wait_until(lambda: human.keys_read == 2)
        assert human.act({}) == pytest.approx([0.0, 0.3])  # left: the ball to your left (+x)
        os.write(master, b" ")
        assert wait_until(lambda: human.keys_read == 3)
        assert human.act({}) == pytest.approx([0.0, 0.0]) and not human.silent
    finally:
        human.close()
        os.close(master)
        os.close(slave)


def test_keyboard_input_refuses_a_file_that_is_not_a_terminal():
    r, w = os.pipe()
    try:
        with pytest.raises(InputError, match="needs a terminal.*input as udp:PORT"):
            KeyboardHuman(fd=r)
    finally:
        os.close(r)
        os.close(w)


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "signum, code, last_line, reason",
    [(signal.SIGINT, 130, "interrupted", "Ctrl-C"), (signal.SIGTERM, 143, "terminated", "SIGTERM")],
    ids=["ctrl-c", "sigterm"],
)
@pytest.mark.slow
def test_ctrl_c_or_sigterm_ends_the_session_with_a_complete_recording_and_its_exit_code(
    tmp_path, signum, code, last_line, reason
):
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "teleop", "--input", "udp:127.0.0.1:0",
         "--record", str(tmp_path), "--seconds", "30"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        header = proc.stdout.readline()
        port = int(re.search(r"udp 127\.0\.0\.1:(\d+)", header).group(1))
        with Sender(("127.0.0.1", port), lambda t: (0.5, 0.0), rate_hz=50):
            status = [proc.stdout.readline() for _ in range(2)]  # one status line per second
            assert "input live" in status[-1]
            proc.send_signal(signum)
            out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == code, err  # as twin run's: the session was interrupted
    assert err.strip().splitlines()[-1] == f"twin teleop: {last_line}"
    assert f"stopped: {reason}" in out and "latency p50" in out
    episode = read_episode(tmp_path / "episode_0000.npz")
    n = len(episode["t"])
    assert n > 10 and all(len(a) == n for a in episode.arrays.values())
    assert episode.meta["stopped"] and episode.meta["steps_run"] == n - 1
    assert episode.meta["human"] == "udp:127.0.0.1:0" and episode.meta["stop_reason"] == reason


def test_a_bad_input_argument_lists_the_valid_forms(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["teleop", "--input", "udp:ninety"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "Unknown input 'udp:ninety'" in err and "keyboard, gamepad, gamepad:DEVICE, udp:PORT" in err


@pytest.mark.parametrize(
    "text, kind, host, port, device",
    [
        ("keyboard", "keyboard", "127.0.0.1", 0, None),
        ("gamepad", "gamepad", "127.0.0.1", 0, None),
        ("gamepad:/dev/input/event3", "gamepad", "127.0.0.1", 0, "/dev/input/event3"),
        ("udp:9000", "udp", "127.0.0.1", 9000, None),
        ("udp:0.0.0.0:9870", "udp", "0.0.0.0", 9870, None),
        ("udp:127.0.0.1:9000", "udp", "127.0.0.1", 9000, None),
        ("udp:[::1]:9000", "udp", "::1", 9000, None),
    ],
)
def test_input_names_parse_into_their_parts(text, kind, host, port, device):
    spec = parse_input(text)
    assert (spec.kind, spec.host, spec.port, spec.device) == (kind, host, port, device)


@pytest.mark.parametrize("text", ["joystick", "udp", "udp:", "udp:70000", "keyboard:1"])
def test_bad_input_names_are_rejected(text):
    with pytest.raises(InputError, match="Valid inputs: keyboard"):
        parse_input(text)


def test_the_status_line_shows_ball_angles_rate_input_and_latency():
    human = UdpHuman(0)
    try:
        env = twin.load("open", seed=0, human=human)
        env.reset()
        from robots.pacing import Pacer

        line = StatusLine(human, Pacer(0.05), io.StringIO()).line(env.physics)
    finally:
        human.close()
    assert line.startswith("input silent: holding, 0 dropped | ")
    assert re.search(r"ball \([+-]\d\.\d{3}, [+-]\d\.\d{3}\) m \| +-- Hz \| board +[+-]\d+\.\d +[+-]\d+\.\d deg", line)
    assert line.endswith("latency p50/p99 --/-- ms")  # nothing to show before the first step


# -- the gamepad ------------------------------------------------------------------------
# /dev/uinput is missing here, so no virtual gamepad: the stick mapping is tested with
# evdev's own AbsInfo and InputEvent objects.


def test_gamepad_stick_events_map_to_rates_with_a_dead_zone():
    from control.teleop.gamepad import StickMap

    e = evdev.ecodes
    info = evdev.AbsInfo(value=0, min=-32768, max=32767, fuzz=16, flat=0, resolution=0)
    stick = StickMap(info, info, deadzone=0.1)

    def move(code: int, value: int) -> bool:
        return stick.apply(evdev.InputEvent(0, 0, e.EV_ABS, code, value))

    assert stick.command() == pytest.approx([0.0, 0.0], abs=1e-4)
    assert move(e.ABS_Y, -32768) and stick.command() == pytest.approx([1.0, 0.0], abs=1e-4)  # up
    assert move(e.ABS_X, -32768) and stick.command() == pytest.approx([1.0, 1.0], abs=1e-4)  # left
    move(e.ABS_Y, 0)
    move(e.ABS_X, int(0.05 * 32767))  # inside the dead zone
    assert stick.command() == pytest.approx([0.0, 0.0])
    move(e.ABS_X, int(0.55 * 32767))  # half-way between the dead zone and the edge
    assert stick.command() == pytest.approx([0.0, -0.5], abs=1e-3)
    assert not stick.apply(evdev.InputEvent(0, 0, e.EV_KEY, e.BTN_SOUTH, 1))
    assert not stick.apply(evdev.InputEvent(0, 0, e.EV_ABS, e.ABS_RX, 100))


def test_the_device_flat_widens_the_dead_zone_and_axes_with_no_range_read_zero():
    from control.teleop.gamepad import normalise_axis

    info = evdev.AbsInfo(value=128, min=0, max=255, fuzz=0, flat=32, resolution=0)  # 8-bit stick
    assert normalise_axis(128 + 30, info, deadzone=0.0) == 0.0  # within the device's flat
    assert normalise_axis(255, info, deadzone=0.0) == pytest.approx(1.0)
    assert normalise_axis(0, info, deadzone=0.0) == pytest.approx(-1.0)
    assert normalise_axis(7, evdev.AbsInfo(7, 7, 7, 0, 0, 0)) == 0.0


def test_gamepad_input_without_evdev_says_how_to_install_it(monkeypatch):
    from control.teleop.gamepad import GamepadHuman

    monkeypatch.setitem(sys.modules, "evdev", None)
    with pytest.raises(InputError, match=r"pip install 'mico-board-twin\[gamepad\]'"):
        GamepadHuman()


def test_gamepad_input_with_no_gamepad_says_where_it_looked(monkeypatch):
    from control.teleop.gamepad import GamepadHuman

    monkeypatch.setattr(evdev, "list_devices", lambda *a: [])
    with pytest.raises(InputError, match=r"No gamepad found.*input: gamepad:/dev/input/eventN"):
        GamepadHuman()


# -- the robot side ----------------------------------------------------------------------


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_saved_ppo_zip_is_a_robot_policy(tmp_path):
    from stable_baselines3 import PPO

    from twin.gym_env import flatten

    model = PPO("MlpPolicy", twin.BoardEnv("open", steps=16), n_steps=16, batch_size=16,
                policy_kwargs=dict(net_arch=[8]), device="cpu", seed=0)  # fmt: skip
    model.save(tmp_path / "p.zip")
    policy = make_policy(str(tmp_path / "p.zip"))
    env = twin.load("open", seed=0)
    ts = env.reset()
    for _ in range(5):
        action = policy(ts.observation)
        expected, _ = model.predict(flatten(ts.observation), deterministic=True)
        assert action.shape == (2,) and action == pytest.approx(np.clip(expected, -1, 1), abs=1e-6)
        ts = env.step(action)


def test_a_file_that_is_not_a_ppo_zip_is_refused(tmp_path):
    (tmp_path / "notes.zip").write_text("not a zip")
    with pytest.raises(AssetError, match="is not a loadable stable-baselines3 PPO file"):
        make_policy(str(tmp_path / "notes.zip"))


def test_an_unknown_robot_policy_lists_the_names_and_the_path_form():
    with pytest.raises(UnknownNameError, match=r"Valid robot policies: PATH\.zip .*, level, random"):
        make_policy("clever")


@pytest.mark.timeout(20)
@pytest.mark.slow
def test_the_teleop_bench_measures_latency_on_loopback():
    from twin.bench.teleop import bench_teleop

    figures = bench_teleop(seconds=1.0)
    p50, p99 = figures["teleop_latency_p50_ms"], figures["teleop_latency_p99_ms"]
    assert 0.0 < p50 <= p99 and p50 < 50.0
