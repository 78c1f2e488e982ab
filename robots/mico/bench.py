"""Speed figure of the CAN side: command -> reply via the emulator on python-can's virtual bus."""

from __future__ import annotations

import time
import uuid

import can
import numpy as np

from robots.mico import protocol as p
from robots.mico.emulator import ArmEmulator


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
