"""A live human: a person's commands arriving from a device or the network.

Each input reads its device on a thread of its own and stamps every command with its
arrival time (``time.monotonic_ns``). The control loop takes the freshest command once
per step (:meth:`LiveHuman.act`). When the input has been silent for longer than
``hold_after`` [s] the hand holds its pose (rate 0) and :attr:`LiveHuman.silent` is set.

Buttons: besides commands an input reports presses of the :data:`BUTTONS` (``ready``:
start the next episode; ``done``: the ball is where the person wants it; ``keep``: learn
from an episode whose input was lost; ``rerecord``: discard the episode in play and play
it again). The input only counts them; a live session
(:mod:`learning.study.live`) gives them their meaning and takes each with :meth:`take_press`.

Latency: for every command the loop applies, the time from its arrival to its first use
in a control step (``act`` runs inside the step, just before the hand moves). A command
that a fresher one replaces before the next step is never applied and not counted; so
the figure includes the wait for the next control tick, which is at most the sender's
period when the sender is faster than the loop.
"""

from __future__ import annotations

import abc
import os
import select
import threading
import time

import numpy as np

from control.errors import InputError
from control.human import Human, Observation

HOLD_AFTER = 0.2  # [s] of silence after which the hand holds its pose.
_POLL = 0.05  # [s] the reader's idle wake-up, for inputs that report liveness.
BUTTONS: tuple[str, ...] = ("ready", "done", "keep", "rerecord")


class LiveHuman(Human):
    """A person at an input device; subclasses read the device on :meth:`start_reader`'s thread.

    Args:
        hold_after: Silence [s] after which the hand holds its pose.

    Attributes:
        reports_liveness: Whether the input speaks while the person is there (a UDP
            sender at its rate, a gamepad's device): then silence means the input was
            lost. A keyboard falls silent whenever the keys are released.
    """

    reports_liveness: bool = True

    def __init__(self, hold_after: float = HOLD_AFTER) -> None:
        if not hold_after > 0:
            raise InputError(f"hold_after must be a positive time [s], got {hold_after!r}.")
        self.hold_after = float(hold_after)
        self._hold_after_ns = int(self.hold_after * 1e9)
        self._lock = threading.Lock()
        self._command = np.zeros(2)
        self._arrival_ns: int | None = None  # when the latest command arrived
        self._heard_ns: int | None = None  # the input's latest sign of life
        self._applied_ns: int | None = None  # arrival time of the latest command applied
        self._stop_reason: str | None = None
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = os.pipe()
        self.silent = True
        self.error: BaseException | None = None
        self.latencies_ns: list[int] = []
        self.last_latency_ns: int | None = None
        self._presses: set[str] = set()

    # -- what subclasses provide ---------------------------------------------------------

    @property
    @abc.abstractmethod
    def source(self) -> str:
        """Where the commands come from, for the status line (e.g. ``udp 0.0.0.0:9000``)."""

    def on_readable(self) -> None:
        """Reads what the device has; called on the reader thread when its fd is readable."""

    def on_idle(self, now_ns: int) -> None:
        """Called on the reader thread after a quiet poll interval; does nothing by default."""

    def details(self) -> str:
        """Extra status text (e.g. dropped packets); empty by default."""
        return ""

    def counts(self) -> dict[str, int]:
        """The input's running counts since it opened (a UDP input's datagrams by fate);
        empty by default."""
        return {}

    def counts_since(self, before: dict[str, int]) -> dict[str, int]:
        """:meth:`counts` now less ``before`` (an earlier :meth:`counts`), entry by entry."""
        return {name: n - before.get(name, 0) for name, n in self.counts().items()}

    # -- the reader side -----------------------------------------------------------------

    def submit(self, command: np.ndarray, arrival_ns: int) -> None:
        """Makes ``command`` (roll, pitch in [-1, 1]) the latest one, arrived at ``arrival_ns``."""
        with self._lock:
            self._command = np.array(command, dtype=float)
            self._arrival_ns = arrival_ns
            self._heard_ns = arrival_ns

    def heartbeat(self, now_ns: int) -> None:
        """Marks the input alive without a new command (a stick held still sends nothing)."""
        with self._lock:
            self._heard_ns = now_ns

    def press(self, button: str) -> None:
        """Counts a press of ``button`` (one of :data:`BUTTONS`) until it is taken."""
        if button not in BUTTONS:
            raise InputError(f"Unknown button {button!r}; buttons: {', '.join(BUTTONS)}.")
        with self._lock:
            self._presses.add(button)

    def start_reader(self, fd: int, idle: bool = False) -> None:
        """Starts the reader thread: :meth:`on_readable` whenever ``fd`` is readable.

        Args:
            fd: File descriptor of the device or socket.
            idle: Also wake every poll interval and call :meth:`on_idle`.
        """
        self._thread = threading.Thread(
            target=self._read_loop, args=(fd, idle), name=f"teleop {self.source}", daemon=True
        )
        self._thread.start()

    def _read_loop(self, fd: int, idle: bool) -> None:
        timeout = _POLL if idle else None
        try:
            while True:
                readable, _, _ = select.select([fd, self._wake_r], [], [], timeout)
                if self._wake_r in readable:
                    return
                if fd in readable:
                    self.on_readable()
                elif idle:
                    self.on_idle(time.monotonic_ns())
        except (OSError, EOFError) as exc:
            self.error = exc  # the device went away: silence from here on, so the hand holds

    # -- the control loop's side ---------------------------------------------------------

    def reset(self, random: np.random.Generator) -> None:
        # A command that came before the episode (keys typed while the twin loaded) still
        # applies while fresh, but its wait for the loop to start is no input latency.
        with self._lock:
            self._applied_ns = self._arrival_ns

    def act(self, observation: Observation) -> np.ndarray:
        now = time.monotonic_ns()
        with self._lock:
            command, arrival, heard = self._command, self._arrival_ns, self._heard_ns
        self.silent = heard is None or now - heard > self._hold_after_ns
        self.last_latency_ns = None
        if self.silent:
            return np.zeros(2)
        if arrival is not None and arrival != self._applied_ns:
            self._applied_ns = arrival
            self.last_latency_ns = now - arrival
            self.latencies_ns.append(self.last_latency_ns)
        return command.copy()

    def take_press(self, button: str) -> bool:
        """Whether ``button`` was pressed since it was last taken; takes the press."""
        with self._lock:
            pressed = button in self._presses
            self._presses.discard(button)
        return pressed

    def clear_presses(self) -> None:
        """Forgets presses not taken yet (keys typed before a prompt do not answer it)."""
        with self._lock:
            self._presses.clear()

    def is_live(self, now_ns: int | None = None) -> bool:
        """Whether the input spoke within ``hold_after`` of ``now_ns`` (default: now)."""
        now = time.monotonic_ns() if now_ns is None else now_ns
        with self._lock:
            heard = self._heard_ns
        return self.error is None and heard is not None and now - heard <= self._hold_after_ns

    @property
    def lost(self) -> bool:
        """Whether the input went away: its device failed, or (for an input that
        :attr:`reports_liveness`) it fell silent at the latest step."""
        return self.error is not None or (self.reports_liveness and self.silent)

    @property
    def wants_to_stop(self) -> bool:
        return self._stop_reason is not None

    @property
    def stop_reason(self) -> str | None:
        """Why the person ended the session (``"q pressed"``, ``"Ctrl-C"``), or None."""
        return self._stop_reason

    def request_stop(self, reason: str) -> None:
        """Ends the cooperation after the current step (safe to call from a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason

    def latency_ms(self) -> tuple[float, float]:
        """Input-to-command latency (p50, p99) [ms] so far; NaN before the first command."""
        if not self.latencies_ns:
            return float("nan"), float("nan")
        p50, p99 = np.percentile(np.asarray(self.latencies_ns, dtype=float) * 1e-6, [50, 99])
        return float(p50), float(p99)

    def status(self) -> str:
        """Whether the input is live or the hand holds, and :meth:`details`."""
        if self.error is not None:
            state = f"input lost ({self.error}): holding"
        elif self.silent:
            state = "input silent: holding"
        else:
            state = "input live"
        extra = self.details()
        return state + (f", {extra}" if extra else "")

    def close(self) -> None:
        """Stops the reader thread; subclasses then release their device."""
        if self._thread is not None:
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=1.0)
            self._thread = None
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass  # closed already: close() may run twice (finally blocks, atexit)
        self._wake_r = self._wake_w = -1
