"""Speed figures of the CAN side: command -> reply via the emulator on python-can's virtual
bus, and the client's feedback gaps against an emulator in another process."""

from __future__ import annotations

import dataclasses
import random
import subprocess
import sys
import time
import uuid
from typing import Callable

import can
import numpy as np

from robots.mico import protocol as p
from robots.mico.bus import favour_io_threads
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig
from robots.mico.emulator import ArmEmulator
from robots.mico.errors import MicoError
from robots.pacing import Pacer


def bench_can(round_trips: int = 200) -> dict[str, float]:
    """Measures the time from sending a position command to decoding its 0x11 reply.

    Args:
        round_trips: Number of commands timed.

    Returns:
        ``{"can_command_to_state_ms": p50 [ms]}``: encode, virtual bus, the emulator's
        thread (decode, apply, encode the reply), bus, decode.
    """
    channel = f"bench-{uuid.uuid4()}"
    times = []
    with can.Bus(interface="virtual", channel=channel) as bus, ArmEmulator(
        {"interface": "virtual", "channel": channel}
    ) as emulator:
        bus.send(p.encode(p.PcHeartbeat(0)))
        bus.send(p.encode(p.StartServo(None, 1)))
        deadline = time.monotonic() + 1.0
        while not emulator.servo_on and time.monotonic() < deadline:
            time.sleep(0.001)
        target_deg = float(np.rad2deg(emulator.q_target[0]))
        for k in range(round_trips):
            seq = k & 0xFF
            bus.send(p.encode(p.PcHeartbeat(k & 0xFFFF)))
            sent = time.perf_counter()
            bus.send(p.encode(p.PositionCommand(1, target_deg, seq)))
            while True:
                message = bus.recv(timeout=0.1)
                if message is None:
                    break  # lost: not timed
                frame = p.decode(message)
                if isinstance(frame, p.PositionCommandReply) and frame.seq == seq:
                    times.append(time.perf_counter() - sent)
                    break
    return {"can_command_to_state_ms": float(np.median(times) * 1e3)}


# The emulator's process of the feedback figures: the arm alone, answering until its stdin
# closes; then it prints its longest gap between cycles [s] and whether it ran real-time.
_EMULATOR = """
import sys
from robots.mico.bus import bus_config, favour_io_threads
from robots.mico.config import EmulatorConfig
from robots.mico.emulator import ArmEmulator
favour_io_threads()
with ArmEmulator(bus_config("udp_multicast", sys.argv[1]), EmulatorConfig(realtime=sys.argv[2] == "1")) as emulator:
    print("ready", flush=True)
    sys.stdin.read()
print(emulator.longest_cycle_gap, int(emulator.is_realtime), flush=True)
"""
# A busy process of the loaded figure: the target load of docs/hardware.md (two of these).
_BUSY = ["nice", "-n", "10", sys.executable, "-c", "while True: pass"]


def _busy_main_thread(arm: CanMico, seconds: float, work: float) -> None:
    """A run's main thread: each 50 ms control step sends targets, then spends ``work``
    of it in Python (mirror, IK, tracker hold the interpreter), then waits."""
    pacer = Pacer(arm.control_dt)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        arm.send_targets(arm.read_state().position)
        busy_until = time.monotonic() + work * arm.control_dt
        x = 0
        while time.monotonic() < busy_until:
            x += 1
        pacer.wait()


@dataclasses.dataclass(frozen=True)
class FeedbackRun:
    """What one feedback measurement saw.

    Attributes:
        gaps_ms: Time between two state frames of a joint as the client took them in [ms].
        gateway_gap_max_ms: The emulated gateway's own longest gap between its cycles [ms]
            (10 ms due): how late the frames left, before any client could take them.
        gateway_realtime: The gateway's loop ran at real-time priority.
    """

    gaps_ms: np.ndarray
    gateway_gap_max_ms: float
    gateway_realtime: bool


def feedback_gaps_ms(
    seconds: float,
    busy: int,
    realtime: bool = False,
    main_thread: Callable[[CanMico, float], None] | None = None,
    gateway_realtime: bool | None = None,
) -> FeedbackRun:
    """Feedback gaps of CanMico [ms] against an emulator in another process over UDP
    multicast, with ``busy`` busy processes (nice 10) on the cores; ``realtime``: the
    client's I/O at real-time priority, and the emulator's loop too unless
    ``gateway_realtime`` says otherwise (real-time needs root or CAP_SYS_NICE).

    Args:
        main_thread: What the client's main thread does for ``seconds`` [s] with the arm
            connected; by default a run's control loop (:func:`_busy_main_thread`).
    """
    work = main_thread if main_thread is not None else lambda arm, s: _busy_main_thread(arm, s, work=0.6)
    gateway = realtime if gateway_realtime is None else gateway_realtime
    channel = f"239.74.163.2:{random.Random(uuid.uuid4().int).randrange(40000, 60000, 2)}"
    # Each in a session of its own, as from a terminal of its own: Linux's autogroup
    # scheduler shares the cores between sessions first, then within one.
    load = [subprocess.Popen(_BUSY, start_new_session=True) for _ in range(busy)]
    emulator = subprocess.Popen(
        [sys.executable, "-c", _EMULATOR, channel, str(int(gateway))], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True, start_new_session=True,
    )
    gaps = np.zeros(0)
    try:
        assert emulator.stdout is not None and emulator.stdout.readline().strip() == "ready"
        favour_io_threads()
        with CanMico(CanArmConfig("udp_multicast", channel, control_dt=0.05, realtime=realtime)) as arm:
            try:
                work(arm, seconds)
                arm.read_state()  # a link that tripped meanwhile says so here
            except MicoError as exc:  # a tripped link is a figure too: its gaps are kept
                print(f"bench: the CAN link tripped: {exc}", file=sys.stderr)
            gaps = arm.feedback_gaps() * 1e3
    finally:
        for process in load:
            process.kill()
            process.wait()
        out, _ = emulator.communicate(timeout=10)
    figures = out.split()
    if len(figures) != 2:
        raise MicoError(f"the bench's emulator ended without its figures (exit code {emulator.returncode}): {out!r}")
    longest, is_realtime = figures
    return FeedbackRun(gaps, float(longest) * 1e3, is_realtime == "1")


def bench_can_feedback(seconds: float = 10.0) -> dict[str, float]:
    """Time between two state frames of a joint as CanMico takes them in, p99 [ms].

    The emulator (the arm alone) runs in its own process on ``udp_multicast``; the client's
    main thread is busy in Python 60 % of each 50 ms control step, as the hardware run's
    is. The I/O threads run real-time where allowed, as the commands run them by default
    (``--realtime``). ``_loaded``: with two busy processes (``nice -n 10``) on the cores,
    each in a session of its own (as from another terminal). ``_loaded_normal_priority``:
    loaded, ``--no-realtime``. The feedback timeout is 50 ms; the state period 10 ms.
    """
    idle = feedback_gaps_ms(seconds, busy=0, realtime=True).gaps_ms
    loaded = feedback_gaps_ms(seconds, busy=2, realtime=True).gaps_ms
    normal = feedback_gaps_ms(seconds, busy=2, realtime=False).gaps_ms
    return {
        "can_feedback_gap_p99_ms": float(np.percentile(idle, 99)),
        "can_feedback_gap_p99_ms_loaded": float(np.percentile(loaded, 99)),
        "can_feedback_gap_max_ms_loaded": float(loaded.max()),
        "can_feedback_gap_p99_ms_loaded_normal_priority": float(np.percentile(normal, 99)),
        "can_feedback_gap_max_ms_loaded_normal_priority": float(normal.max()),
    }
