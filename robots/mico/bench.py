"""Speed figures of the CAN side: command -> reply via the emulator on python-can's virtual
bus, and the client's feedback gaps against an emulator in another process."""

from __future__ import annotations

import random
import subprocess
import sys
import time
import uuid

import can
import numpy as np

from robots.mico import protocol as p
from robots.mico.bus import favour_io_threads
from robots.mico.can_arm import CanMico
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


# The emulator's process of the feedback figures: the arm alone, answering until its stdin closes.
_EMULATOR = """
import sys
from robots.mico.bus import bus_config, favour_io_threads
from robots.mico.emulator import ArmEmulator
from robots.mico.errors import MicoError
favour_io_threads()
with ArmEmulator(bus_config("udp_multicast", sys.argv[1]), realtime=sys.argv[2] == "1"):
    print("ready", flush=True)
    sys.stdin.read()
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


def _feedback_gaps_ms(seconds: float, busy: int, realtime: bool = False) -> np.ndarray:
    """Feedback gaps of CanMico [ms] against an emulator in another process over UDP
    multicast, with ``busy`` busy processes (nice 10) on the cores; ``realtime``: the
    emulator's loop and the client's I/O thread at real-time priority."""
    channel = f"239.74.163.2:{random.Random(uuid.uuid4().int).randrange(40000, 60000, 2)}"
    # Each in a session of its own, as from a terminal of its own: Linux's autogroup
    # scheduler shares the cores between sessions first, then within one.
    load = [subprocess.Popen(_BUSY, start_new_session=True) for _ in range(busy)]
    emulator = subprocess.Popen(
        [sys.executable, "-c", _EMULATOR, channel, str(int(realtime))], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True, start_new_session=True,
    )
    try:
        assert emulator.stdout is not None and emulator.stdout.readline().strip() == "ready"
        favour_io_threads()
        with CanMico("udp_multicast", channel, control_dt=0.05, realtime=realtime) as arm:
            try:
                _busy_main_thread(arm, seconds, work=0.6)
            except MicoError as exc:  # a tripped link is a figure too: its gaps are kept
                print(f"bench_can_feedback: the link tripped: {exc}", file=sys.stderr)
            return arm.feedback_gaps() * 1e3
    finally:
        for process in load:
            process.kill()
            process.wait()
        emulator.communicate(timeout=10)


def bench_can_feedback(seconds: float = 10.0) -> dict[str, float]:
    """Time between two state frames of a joint as CanMico takes them in, p99 [ms].

    The emulator (the arm alone) runs in its own process on ``udp_multicast``; the client's
    main thread is busy in Python 60 % of each 50 ms control step, as the hardware run's
    is. The I/O threads run real-time where allowed, as the commands run them by default
    (``--realtime``). ``_loaded``: with two busy processes (``nice -n 10``) on the cores,
    each in a session of its own (as from another terminal). ``_loaded_normal_priority``:
    loaded, ``--no-realtime``. The feedback timeout is 50 ms; the state period 10 ms.
    """
    idle = _feedback_gaps_ms(seconds, busy=0, realtime=True)
    loaded = _feedback_gaps_ms(seconds, busy=2, realtime=True)
    normal = _feedback_gaps_ms(seconds, busy=2, realtime=False)
    return {
        "can_feedback_gap_p99_ms": float(np.percentile(idle, 99)),
        "can_feedback_gap_p99_ms_loaded": float(np.percentile(loaded, 99)),
        "can_feedback_gap_max_ms_loaded": float(loaded.max()),
        "can_feedback_gap_p99_ms_loaded_normal_priority": float(np.percentile(normal, 99)),
        "can_feedback_gap_max_ms_loaded_normal_priority": float(normal.max()),
    }
