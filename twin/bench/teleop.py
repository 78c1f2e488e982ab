"""Speed figure of teleoperation: ``teleop_latency_p50_ms`` and ``teleop_latency_p99_ms``.

The real loop (:func:`twin.realtime.teleop.run_teleop`, 20 Hz wall clock, level-holding robot)
runs for a few seconds with a UDP input on loopback, fed by a sender thread. The latency
is from a datagram's arrival to its command's use in a control step (see
:mod:`control.teleop.live`), so it includes the wait for the next tick. The sender runs
at 97 Hz, not a divisor of the loop's schedule, so arrivals fall at every phase of the
control period rather than at one lucky or unlucky offset; the wait is then up to the
sender's period (about 10 ms).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from typing import Callable

from control.teleop.protocol import encode_command
from control.teleop.udp import UdpHuman
from twin.policies import level_command
from twin.task import CONTROL_TIMESTEP
from twin.realtime.teleop import episode_steps, run_teleop


def slow_sine(t: float) -> tuple[float, float]:
    """The latency bench's commands (roll, pitch) [1] at ``t`` [s]: a slow sine."""
    return 0.3 * math.sin(t), 0.3 * math.cos(t)


def send_commands(
    address: tuple[str, int], rate_hz: float, stop: threading.Event,
    profile: Callable[[float], tuple[float, float]] = slow_sine,
) -> int:
    """Sends ``profile``'s commands (by the time [s] since the first) to ``address`` at
    ``rate_hz`` until ``stop``; returns the count."""
    seq = 0
    start = time.monotonic()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        while not stop.is_set():
            t = time.monotonic() - start
            sock.sendto(encode_command(seq, *profile(t)), address)
            seq += 1
            stop.wait(max(0.0, start + seq / rate_hz - time.monotonic()))
    return seq


def bench_teleop(seconds: float = 3.0, rate_hz: float = 97.0) -> dict[str, float]:
    """Input-to-command latency of the UDP input on loopback, in the real-time loop.

    Args:
        seconds: Wall-clock length of the run [s].
        rate_hz: Sender's datagram rate [Hz].

    Returns:
        ``{"teleop_latency_p50_ms", "teleop_latency_p99_ms"}`` [ms].
    """
    import twin

    human = UdpHuman(0, host="127.0.0.1")
    stop = threading.Event()
    sender = threading.Thread(target=send_commands, args=(human.address, rate_hz, stop), daemon=True)
    try:
        env = twin.load("open", seed=0, human=human, steps=episode_steps(seconds, CONTROL_TIMESTEP))
        sender.start()
        summary = run_teleop(env, level_command, status=None)
    finally:
        stop.set()
        if sender.is_alive():
            sender.join()
        human.close()
    return {
        "teleop_latency_p50_ms": summary.latency_p50_ms,
        "teleop_latency_p99_ms": summary.latency_p99_ms,
    }
