"""Commands from the keyboard of a terminal: a plain one or one reached over SSH.

A terminal reports key presses, not releases: a held key arrives as the terminal's
auto-repeat of its character. So a key sets the command until the keys fall silent for
``hold_after`` [s]; then the hand holds its pose. A tap moves the hand for about that
long; a held key moves it steadily once the auto-repeat starts (after the terminal's
repeat delay, typically 0.25-0.6 s).

Keys, as seen by the person at the human's edge (+y) looking at the robot:

    up / w      ball away from you, toward the robot (-y): roll +
    down / s    ball toward you (+y): roll -
    left / a    ball to your left (+x): pitch +
    right / d   ball to your right (-x): pitch -
    space       hold: stop moving the hand now; between episodes: ready
    g / enter   the ball is where I want it (ends a live session's training)
    k           keep an episode whose input was lost, for learning
    r           discard the episode in play and play it again (re-record)
    q           end the session

The terminal is put in cbreak mode (no echo, no line buffering; Ctrl-C still raises
SIGINT) and restored by :meth:`KeyboardHuman.close`.
"""

from __future__ import annotations

import os
import re
import sys
import termios
import time
import tty

import numpy as np

from control.errors import InputError
from control.teleop.live import HOLD_AFTER, LiveHuman

# Key -> direction of the (roll, pitch) command; escape sequences in both cursor modes.
KEYS: dict[bytes, tuple[float, float]] = {
    b"\x1b[A": (1.0, 0.0), b"\x1bOA": (1.0, 0.0), b"w": (1.0, 0.0),
    b"\x1b[B": (-1.0, 0.0), b"\x1bOB": (-1.0, 0.0), b"s": (-1.0, 0.0),
    b"\x1b[D": (0.0, 1.0), b"\x1bOD": (0.0, 1.0), b"a": (0.0, 1.0),
    b"\x1b[C": (0.0, -1.0), b"\x1bOC": (0.0, -1.0), b"d": (0.0, -1.0),
    b" ": (0.0, 0.0),
}  # fmt: skip
QUIT_KEYS = (b"q", b"Q")
# Key -> button (control.teleop.live.BUTTONS); space both holds and says ready.
BUTTON_KEYS: dict[bytes, str] = {
    b" ": "ready", b"g": "done", b"G": "done", b"\n": "done", b"\r": "done", b"k": "keep", b"K": "keep",
    b"r": "rerecord", b"R": "rerecord",
}
HELP = "arrows/WASD tilt (up: ball toward the robot, left: ball to your left), space holds, q quits"

# One key per match: an escape sequence, or any single byte.
_TOKEN = re.compile(rb"\x1b[\[O][A-Z]|.", re.DOTALL)
_PARTIAL = (b"\x1b", b"\x1b[", b"\x1bO")  # a sequence split across two reads


class KeyboardHuman(LiveHuman):
    """Reads keys from a terminal; see the module docstring for the keys.

    Args:
        fd: The terminal's file descriptor; standard input by default.
        rate: Size of a key's rate command, in (0, 1].
        hold_after: Silence [s] after which the hand holds its pose (keys released).

    Raises:
        InputError: If ``fd`` is not a terminal (input redirected, or ssh without -t).
    """

    def __init__(self, fd: int | None = None, rate: float = 0.5, hold_after: float = HOLD_AFTER) -> None:
        fd = sys.stdin.fileno() if fd is None else fd
        if not os.isatty(fd):
            raise InputError(
                f"Keyboard input needs a terminal, but file descriptor {fd} is not one "
                "(input redirected, or ssh without -t). Run it in a terminal, or give the input as udp:PORT."
            )
        if not 0.0 < rate <= 1.0:
            raise InputError(f"Key rate must lie in (0, 1], got {rate!r}.")
        super().__init__(hold_after)
        self.fd = fd
        self.rate = float(rate)
        self.keys_read = 0
        self._pending = b""
        self._saved_mode = termios.tcgetattr(fd)
        # TCSANOW: keys typed before the session started are read, not flushed.
        tty.setcbreak(fd, termios.TCSANOW)
        self.start_reader(fd)

    reports_liveness = False  # released keys are silence, not a lost input

    @property
    def source(self) -> str:
        return "keyboard"

    def on_readable(self) -> None:
        data = os.read(self.fd, 1024)
        if not data:
            raise EOFError("the terminal closed")
        now = time.monotonic_ns()
        data, self._pending = self._pending + data, b""
        if data.endswith(_PARTIAL):
            cut = data.rindex(b"\x1b")
            data, self._pending = data[:cut], data[cut:]
        for key in _TOKEN.findall(data):
            self.keys_read += 1
            if key in QUIT_KEYS:
                self.request_stop("q pressed")
            else:
                if key in KEYS:
                    self.submit(self.rate * np.array(KEYS[key]), now)
                if key in BUTTON_KEYS:
                    self.press(BUTTON_KEYS[key])

    def close(self) -> None:
        super().close()
        try:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved_mode)
        except termios.error:
            pass  # the terminal is gone (ssh dropped): nothing left to restore
