"""One pacer for every wall-clock loop: the emulator, the hardware run, teleop, the viewer.

Tick ``k`` of a loop is due ``k`` periods after its start, so waiting never accumulates
drift. The one overrun policy: a tick that comes more than one period late counts as an
overrun and the schedule restarts from it; missed ticks are dropped, never run in a burst
(a controller that catches up sends stale commands faster than the arm can take them).

The clock is injected, so tests drive a loop with :class:`FakeClock` and never sleep.
It lives here, in the lowest room, because the arm's emulator is the lowest loop.
"""

from __future__ import annotations

import collections
import time
from typing import Any, Protocol

from robots.mico.errors import ConfigError


class Clock(Protocol):
    """A monotonic clock [s] that can wait."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class WallClock:
    """The machine's monotonic clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)


class FakeClock:
    """A clock that moves only when told: ``sleep`` and :meth:`advance` move it at once."""

    def __init__(self, start: float = 0.0) -> None:
        self.t = float(start)
        self.slept: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.t += max(0.0, seconds)

    def advance(self, seconds: float) -> None:
        """Time that the loop's own work takes [s]."""
        self.t += seconds


class Pacer:
    """Holds a loop to one tick per ``period`` of its clock.

    Use :meth:`wait` at the end of each step of a loop that works, then waits; or poll
    :attr:`next_due` and call :meth:`tick` in a loop that waits on something else (a bus).
    It is also a step observer of the twin's run loop (``on_reset``, ``on_step``,
    ``close``), waiting after each control step.

    Args:
        period: Time per tick [s], > 0.
        clock: Where time comes from; the wall clock by default.

    Attributes:
        steps: Ticks since :meth:`reset`.
        overruns: Ticks that came more than one period late.
    """

    def __init__(self, period: float, clock: Clock | None = None) -> None:
        if not (isinstance(period, (int, float)) and 0 < period < float("inf")):
            raise ConfigError(f"A pacer's period must be a finite number > 0 [s], got {period!r}.")
        self.period = float(period)
        self.clock: Clock = clock if clock is not None else WallClock()
        self._ticks: collections.deque[float] = collections.deque(maxlen=max(2, int(round(1.0 / self.period)) + 1))
        self.reset()

    def reset(self) -> None:
        """Starts the schedule now."""
        self._t0 = self._start = self._last = self.clock.now()
        self.steps = 0
        self.overruns = 0
        self._ticks.clear()
        self._ticks.append(self._t0)

    @property
    def next_due(self) -> float:
        """Clock time at which the next tick is due [s]."""
        return self._t0 + (self.steps + 1) * self.period

    def tick(self) -> float:
        """Counts one tick done now; returns how late it came [s] (negative: early)."""
        now = self.clock.now()
        late = now - self.next_due
        self.steps += 1
        if late > self.period:
            self.overruns += 1
            self._t0 = now - self.steps * self.period
        self._last = now
        self._ticks.append(now)
        return late

    def wait(self) -> float:
        """Sleeps until the next tick is due, then counts it; returns its lateness [s]."""
        ahead = self.next_due - self.clock.now()
        if ahead > 0:
            self.clock.sleep(ahead)
        return self.tick()

    def rate_hz(self) -> float:
        """Tick rate over about the last second [Hz]."""
        if len(self._ticks) < 2 or self._ticks[-1] == self._ticks[0]:
            return float("nan")
        return (len(self._ticks) - 1) / (self._ticks[-1] - self._ticks[0])

    def mean_rate_hz(self) -> float:
        """Tick rate since the reset [Hz]."""
        elapsed = self._last - self._start
        return self.steps / elapsed if elapsed > 0 else float("nan")

    # The twin's StepObserver protocol (twin/observers.py), by duck typing: robots does
    # not import the twin.
    def on_reset(self, physics: Any) -> None:
        self.reset()

    def on_step(self, physics: Any) -> None:
        self.wait()

    def close(self) -> None:
        pass
