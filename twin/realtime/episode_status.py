"""What a person at the board is told of a live session: the episode status, in one line.

The same :class:`EpisodeStatus` goes to the terminal (:class:`StatusScreen`, one line
redrawn in place) and to the participant's meshcat page (:mod:`twin.viewer.episode_status`).
It says only what a participant may know: which episode of how many, the time left,
that the robot is learning (with a progress bar), what to press; never the robot's goal,
reward or commands.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
from typing import Callable, TextIO

PHASES: tuple[str, ...] = ("ready", "episode", "learning", "validation", "keep", "paused", "finished")
READY_KEYS = "press SPACE (or the gamepad's Start) when ready"
DONE_KEYS = "G (or the gamepad's A) when the ball is where you want it"
KEEP_KEYS = "press K (or the gamepad's Y) to keep it for learning, SPACE to go on without it"
RERECORD_KEY = "R (or the gamepad's X)"
RERECORD_KEYS = f"{RERECORD_KEY} to discard this episode and play it again"
BAR_WIDTH = 20
_CLEAR_LINE = "\r\x1b[2K"


def progress_bar(fraction: float, width: int = BAR_WIDTH) -> str:
    """``[#####-----]  50 %`` for ``fraction`` in [0, 1] (clipped; NaN reads as 0)."""
    f = min(1.0, max(0.0, fraction)) if math.isfinite(fraction) else 0.0
    filled = int(round(f * width))
    return f"[{'#' * filled}{'-' * (width - filled)}] {100 * f:3.0f} %"


@dataclasses.dataclass(frozen=True)
class EpisodeStatus:
    """One moment of a live session, as the person sees it.

    Attributes:
        phase: One of :data:`PHASES`.
        episode: The episode the phase is about, from 1 (0: the validation).
        most: The most training episodes of the session.
        seconds_left: Time left in the episode [s] (NaN outside an episode).
        progress: Share of the update done, in [0, 1] (phase ``learning``).
        estimate_s: Time the update is expected to take in all [s] (NaN: unknown).
        note: What else the person must know now (``input lost: the hand holds``).
    """

    phase: str
    episode: int
    most: int
    seconds_left: float = math.nan
    progress: float = math.nan
    estimate_s: float = math.nan
    note: str = ""

    def text(self) -> str:
        where = "validation episode" if self.episode == 0 else f"episode {self.episode} of {self.most}"
        if self.phase == "ready":
            line = f"{where}: {READY_KEYS}" + (f", or {DONE_KEYS}" if self.episode > 1 else "")
        elif self.phase in ("episode", "validation"):
            left = f"{self.seconds_left:4.0f} s left" if math.isfinite(self.seconds_left) else ""
            line = f"{where} | {left}" + (f" | {DONE_KEYS}" if self.phase == "episode" else "") + f" | {RERECORD_KEYS}"
        elif self.phase == "learning":
            eta = f", about {self.estimate_s:.0f} s" if math.isfinite(self.estimate_s) else ""
            line = f"the robot is learning {progress_bar(self.progress)}{eta}"
        elif self.phase == "keep":
            line = f"the input was lost in {where}: {KEEP_KEYS}"
        elif self.phase == "paused":
            line = f"paused at {where}; the session continues from its folder"
        else:
            line = "the session is finished: thank you"
        return f"{line} | {self.note}" if self.note else line


class StatusScreen:
    """Shows :class:`EpisodeStatus` lines on a stream and on any number of pages.

    On a terminal the line is redrawn in place; on another stream (a log) a line is
    appended only when its text changes, so a log stays readable.

    Args:
        stream: Where the line goes; None for no terminal output.
        pages: More places the status goes (each takes the text), e.g. a meshcat page.
    """

    def __init__(self, stream: TextIO | None, pages: tuple[Callable[[str], None], ...] = ()) -> None:
        self.stream = stream
        self.pages = list(pages)
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.last = ""
        self.shown: list[EpisodeStatus] = []

    def _columns(self) -> int:
        try:
            return os.get_terminal_size(self.stream.fileno()).columns
        except (OSError, ValueError, AttributeError):
            return shutil.get_terminal_size().columns

    def show(self, status: EpisodeStatus, tail: str = "") -> None:
        """Shows ``status`` (and ``tail``, e.g. the loop's live figures, on the terminal only)."""
        text = status.text()
        if not self.shown or self.shown[-1] != status:
            self.shown.append(status)
        if text != self.last:
            for page in self.pages:
                page(text)
        line = f"{text} | {tail}" if tail else text
        if self.stream is not None:
            with contextlib.suppress(OSError, ValueError):  # the terminal went away; the session goes on
                if self.tty:
                    self.stream.write(f"{_CLEAR_LINE}{line[: self._columns() - 1]}")
                elif text != self.last:
                    self.stream.write(f"{line}\n")
                self.stream.flush()
        self.last = text

    def add_page(self, page: Callable[[str], None]) -> None:
        """One more place the status goes from now on (a viewer's page)."""
        self.pages.append(page)

    def remove_page(self, page: Callable[[str], None]) -> None:
        """Stops showing the status on ``page`` (one added, or given at the start)."""
        if page in self.pages:
            self.pages.remove(page)

    def say(self, line: str) -> None:
        """A line of its own (not redrawn over), e.g. what an episode did."""
        if self.stream is None:
            return
        with contextlib.suppress(OSError, ValueError):
            self.stream.write(f"{_CLEAR_LINE if self.tty else ''}{line}\n")
            self.stream.flush()
        self.last = ""
