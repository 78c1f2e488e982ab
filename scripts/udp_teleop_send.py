"""Drives ``twin teleop --input udp:PORT`` from this or another machine.

Sends the datagrams of ``control/teleop/PROTOCOL.md`` at a steady rate: a sine (to try
the link), the left stick of a local gamepad (as ``--input gamepad`` reads it), or a
recorded command pattern played in a loop (``replay``: a ``.npy`` of (roll, pitch) rows,
or a recording's ``human_action``). Needs this checkout, Python and numpy (and evdev for
``gamepad``), not MuJoCo.

    python scripts/udp_teleop_send.py sine --host TWIN_HOST --port 9000
    python scripts/udp_teleop_send.py gamepad --host TWIN_HOST --port 9000
    python scripts/udp_teleop_send.py replay --pattern commands.npy --rate 20 --port 9000
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import sys
import time
from pathlib import Path
from typing import Callable

# A remote machine may have only this checkout, not the installed twin.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from control.teleop.protocol import encode_command  # noqa: E402


def sine(t: float, amplitude: float, period: float) -> tuple[float, float]:
    """Roll and pitch rates rocking the board slowly about both axes."""
    w = 2.0 * math.pi / period
    return amplitude * math.sin(w * t), amplitude * math.cos(w * t)


def gamepad_reader(device: str | None) -> Callable[[], tuple[float, float]]:
    """A function that reads the gamepad's pending events and returns its (roll, pitch)."""
    from control.teleop.gamepad import StickMap, find_gamepads, import_evdev

    evdev = import_evdev()
    path = device or next(iter(find_gamepads()), None)
    if path is None:
        sys.exit("no gamepad found; name one with --device /dev/input/eventN")
    pad = evdev.InputDevice(path)
    stick = StickMap(pad.absinfo(evdev.ecodes.ABS_Y), pad.absinfo(evdev.ecodes.ABS_X))  # roll's axis, pitch's

    def read() -> tuple[float, float]:
        while select.select([pad.fd], [], [], 0)[0]:
            for event in pad.read():
                stick.apply(event)
        roll, pitch = stick.command()
        return float(roll), float(pitch)

    return read


def replay_reader(path: str) -> Callable[[], tuple[float, float]]:
    """A function that returns the pattern's next (roll, pitch) at each call, in a loop."""
    import numpy as np

    data = np.load(path)
    rows = np.asarray(data["human_action"] if hasattr(data, "files") else data, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 2 or len(rows) == 0:
        sys.exit(f"{path}: a pattern is an (N, 2) array of (roll, pitch) rates; got shape {rows.shape}")
    index = [0]

    def read() -> tuple[float, float]:
        roll, pitch = rows[index[0] % len(rows)]
        index[0] += 1
        return float(roll), float(pitch)

    return read


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", choices=("sine", "gamepad", "replay"), help="what to send")
    parser.add_argument("--host", default="127.0.0.1", help="the twin's address (default: 127.0.0.1)")
    parser.add_argument("--port", type=int, required=True, help="the twin's UDP port")
    parser.add_argument("--rate", type=float, default=50.0, help="datagrams per second (default: 50)")
    parser.add_argument("--seconds", type=float, default=math.inf, help="stop after this long [s]")
    parser.add_argument("--amplitude", type=float, default=0.5, help="sine: rate amplitude in [0, 1]")
    parser.add_argument("--period", type=float, default=8.0, help="sine: period [s]")
    parser.add_argument("--device", help="gamepad: evdev path (default: the first one with axes)")
    parser.add_argument("--pattern", help="replay: the .npy or recording .npz to play")
    args = parser.parse_args()

    command = None
    if args.source == "gamepad":
        command = gamepad_reader(args.device)
    elif args.source == "replay":
        if not args.pattern:
            sys.exit("replay needs --pattern FILE")
        command = replay_reader(args.pattern)
    sock = socket.socket(socket.AF_INET6 if ":" in args.host else socket.AF_INET, socket.SOCK_DGRAM)
    start = time.monotonic()
    seq = 0
    try:
        while time.monotonic() - start < args.seconds:
            t = time.monotonic() - start
            roll, pitch = command() if command else sine(t, args.amplitude, args.period)
            sock.sendto(encode_command(seq, roll, pitch), (args.host, args.port))
            seq += 1
            time.sleep(max(0.0, start + seq / args.rate - time.monotonic()))
    except KeyboardInterrupt:
        pass
    print(f"sent {seq} datagrams", file=sys.stderr)


if __name__ == "__main__":
    main()
