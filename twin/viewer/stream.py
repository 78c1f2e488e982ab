"""``FrameStream``: the viewer's connection side, a one-frame slot sent by a daemon thread.

The control loop hands over a frame (a few microseconds: a copy into the slot) and, now
and then, named overlay values; the thread sends them at most ``rate_hz``. A frame the
thread has not taken yet is overwritten by the next one, so a slow server makes the
stream drop frames, never the loop wait. A server that stops answering is logged once;
the thread then retries every ``retry_interval`` and redraws everything when the server
answers again (the values handed over meanwhile included).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import Callable

from robots.pacing import Pacer
from twin.viewer.connection import MeshcatConnection
from twin.viewer.errors import ViewerError

log = logging.getLogger(__name__)

# One round of the thread: (frame or None, values changed, the latest of every value,
# redraw everything) -> None; sends inside one batch of the connection.
Round = Callable[[object, set, dict, bool], None]


@dataclasses.dataclass(frozen=True)
class StreamStats:
    """Counts of the stream so far.

    Attributes:
        published: Frames handed over by the control loop.
        sent: Frames sent to the server.
        dropped: Frames overwritten or discarded before they could be sent.
        errors: Times the server stopped answering.
        connected: Whether the last exchange with the server succeeded.
    """

    published: int
    sent: int
    dropped: int
    errors: int
    connected: bool


class FrameStream:
    """Sends what the control loop hands over, beside it, through ``connection``.

    Args:
        connection: The server's connection (reconnected by the thread after an error).
        send_round: Sends one round (:data:`Round`); raises ViewerError if the server
            does not answer.
        rate_hz: Most rounds a second [Hz].
        retry_interval: Time between attempts to reach a server that went away [s].
    """

    def __init__(self, connection: MeshcatConnection, send_round: Round, rate_hz: float, retry_interval: float) -> None:
        self.connection = connection
        self.send_round = send_round
        self.period = 1.0 / rate_hz
        self.retry_interval = float(retry_interval)
        self._cond = threading.Condition()
        self._frame = None
        self._values: dict = {}
        self._dirty: set[str] = set()
        self._closing = False
        self._closed = threading.Event()
        self._published = self._sent = self._dropped = self._errors = 0
        self._connected = True
        self._warned = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name="meshcat-stream", daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def thread_id(self) -> int | None:
        """The streaming thread's native id (for its CPU time)."""
        return self._thread.native_id

    @property
    def stats(self) -> StreamStats:
        with self._cond:
            return StreamStats(self._published, self._sent, self._dropped, self._errors, self._connected)

    def values(self) -> dict:
        """The latest of every value handed over (a copy)."""
        with self._cond:
            return dict(self._values)

    def put(self, frame=None, **values) -> None:
        """Hands over a frame (if not None, replacing one not sent yet) and ``values``."""
        with self._cond:
            if frame is not None:
                if self._frame is not None:
                    self._dropped += 1
                self._frame = frame
                self._published += 1
            if values:
                self._values.update(values)
                self._dirty.update(values)
            self._cond.notify_all()

    def flush(self, timeout: float = 5.0) -> bool:
        """Waits until everything handed over so far was sent (or dropped); True if so."""
        with self._cond:
            return self._cond.wait_for(lambda: self._frame is None and not self._dirty and not self._busy, timeout)

    def close(self) -> None:
        """Sends what is left (if the server answers) and stops the thread."""
        with self._cond:
            if self._closing:
                return
            self._closing = True
            self._cond.notify_all()
        self._closed.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2 * self.connection.timeout + self.period + 1.0)

    # -- the thread ----------------------------------------------------------------------

    def _run(self) -> None:
        # At most one round per period, drift-free; a round more than a period late (after
        # an idle spell) restarts the schedule, so it is not followed by a burst.
        pacer = Pacer(self.period)
        while True:
            frame, dirty, values, closing, connected = self._take()
            pacer.tick()
            if closing and not connected:
                self._settle(False, frame, dirty)
                return
            try:
                if not connected:
                    self.connection.reconnect()
                self.send_round(frame, dirty, values, not connected)
                if not connected:
                    log.info("meshcat: the server at %s answers again; scene redrawn.", self.connection.zmq_url)
            except ViewerError as exc:
                self._settle(False, frame, dirty, error=True)
                if not self._warned:
                    self._warned = True
                    log.warning("meshcat: %s The run goes on; streaming retries every %g s.", exc, self.retry_interval)
                if closing or self._closed.wait(self.retry_interval):
                    return
                continue
            self._settle(True, frame, dirty)
            if closing:
                return
            # Frames arriving meanwhile overwrite each other.
            self._closed.wait(max(0.0, pacer.next_due - pacer.clock.now()))

    def _take(self):
        """Waits for work; returns (frame, changed values, the latest values, closing, connected)."""
        with self._cond:
            self._cond.wait_for(lambda: self._frame is not None or self._dirty or self._closing)
            frame, self._frame = self._frame, None
            dirty, self._dirty = self._dirty, set()
            self._busy = True
            return frame, dirty, dict(self._values), self._closing, self._connected

    def _settle(self, ok: bool, frame, dirty: set[str], error: bool = False) -> None:
        """Books the outcome of one round; a failed round's values wait for the redraw."""
        with self._cond:
            self._connected = ok
            if ok:
                self._sent += frame is not None
            else:
                self._dropped += frame is not None
                self._dirty |= dirty
            self._errors += error
            self._busy = False
            self._cond.notify_all()
