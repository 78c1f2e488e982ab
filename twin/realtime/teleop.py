"""Teleoperation in wall-clock real time: a person on the human's edge, the robot on its own.

:func:`run_teleop` runs one episode of :func:`twin.run.run_episode` with three observers:
the :class:`robots.pacing.Pacer` holds the loop to one control step per period of
wall-clock time, the :class:`StatusLine` redraws one line (ball, board angles, loop rate, input
state, latency) a few times a second, and the :class:`InputLog` adds the input's series
to the recording. Ctrl-C (or SIGTERM) asks the human to stop, so the episode ends after
the step in progress and its recording is saved whole; a second Ctrl-C interrupts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
import signal
import sys
import threading
from typing import Iterator, Sequence, TextIO

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control

from control.teleop.live import LiveHuman
from robots.pacing import Clock, Pacer
from twin.errors import TwinError
from twin.observers import StepObserver
from twin.policies import Policy
from twin.recording import EpisodeRecorder, EpisodeRecording, RecordingFolder
from twin.run import EpisodeSummary, run_episode

_CLEAR_LINE = "\r\x1b[2K"


def _number(value: float, width: int = 0) -> str:
    """``value`` with one decimal, or dashes while there is nothing to show yet (NaN)."""
    return f"{value:{width}.1f}" if math.isfinite(value) else "--".rjust(width)


class StatusLine:
    """Shows the episode live on one line: redrawn in place on a terminal, else appended.

    Args:
        human: The live input.
        pacer: The loop's pacer, for the loop rate.
        stream: Where to write; a terminal gets the line redrawn in place.
        interval: Time between two draws [s]; on a stream that is not a terminal, at
            least 1 s so that logs stay readable.
    """

    def __init__(self, human: LiveHuman, pacer: Pacer, stream: TextIO, interval: float = 0.25) -> None:
        self.human, self.pacer, self.stream = human, pacer, stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.interval = interval if self.tty else max(interval, 1.0)
        self._next = 0.0
        self.drawn = 0

    def line(self, physics: dm_mujoco.Physics) -> str:
        p_board_ball, _ = physics.ball_in_board()
        roll, pitch = np.rad2deg(physics.board_angles())
        rate, (p50, p99) = self.pacer.rate_hz(), self.human.latency_ms()
        # Most urgent first: a narrow terminal cuts the line's end.
        return (
            f"{self.human.status()} | ball ({p_board_ball[0]:+.3f}, {p_board_ball[1]:+.3f}) m | "
            f"{_number(rate, 4)} Hz | board {roll:+5.1f} {pitch:+5.1f} deg | "
            f"latency p50/p99 {_number(p50)}/{_number(p99)} ms"
        )

    def _columns(self) -> int:
        try:
            return os.get_terminal_size(self.stream.fileno()).columns
        except (OSError, ValueError, AttributeError):  # not a real terminal (a test's buffer)
            return shutil.get_terminal_size().columns

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        self._next = 0.0

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        now = self.pacer.clock.now()
        if now < self._next:
            return
        self._next = now + self.interval
        text = self.line(physics)
        try:
            if self.tty:
                # A line wider than the terminal would wrap, and \r redraws only its last row.
                self.stream.write(f"{_CLEAR_LINE}{text[: self._columns() - 1]}")
            else:
                self.stream.write(f"{text}\n")
            self.stream.flush()
        except (OSError, ValueError):
            return  # the terminal went away (ssh dropped); the episode goes on
        self.drawn += 1

    def close(self) -> None:
        if self.tty and self.drawn:
            with contextlib.suppress(OSError, ValueError):
                self.stream.write("\n")
                self.stream.flush()


class InputLog:
    """Adds the input's series to an episode's recording, one row per recorded row (the
    recording sees each step first).

    ``input_latency`` [s]: arrival-to-command latency of the command first applied at
    that step, NaN where the step applied no new command; ``input_silent``: 1 where the
    input was silent and the hand held.
    """

    def __init__(self, human: LiveHuman, recording: EpisodeRecording) -> None:
        self.human, self.recording = human, recording

    @property
    def recorder(self) -> EpisodeRecorder:
        """The recording's recorder of the current episode."""
        return self.recording.recorder

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        self.recorder.describe("input_latency", "s", "-", ("latency",))
        self.recorder.describe("input_silent", "1", "-", ("silent",))
        self.recorder.append(input_latency=np.nan, input_silent=1.0)

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        latency = self.human.last_latency_ns
        if self.human.stop_reason is not None:
            self.recorder.meta["stop_reason"] = self.human.stop_reason
        self.recorder.append(
            input_latency=np.nan if latency is None else latency * 1e-9,
            input_silent=float(self.human.silent),
        )

    def close(self) -> None:
        pass


@dataclasses.dataclass(frozen=True)
class TeleopSummary:
    """What a teleoperation episode did.

    Attributes:
        episode: The run loop's summary.
        loop_rate_hz: Control steps per wall-clock second over the episode [Hz].
        overruns: Steps that ended more than a period late.
        latency_p50_ms, latency_p99_ms: Input-to-command latency [ms] (see
            :mod:`control.teleop.live`); NaN if no command arrived.
        commands: Commands applied (those the latency is measured on).
        dropped: Datagrams dropped, by reason (UDP input only).
        stop_reason: Why the person stopped, or None.
    """

    episode: EpisodeSummary
    loop_rate_hz: float
    overruns: int
    latency_p50_ms: float
    latency_p99_ms: float
    commands: int
    dropped: dict[str, int]
    stop_reason: str | None

    def line(self) -> str:
        e = self.episode
        parts = [
            f"teleop: {e.steps} steps in {e.wall_seconds:.1f} s at {self.loop_rate_hz:.1f} Hz "
            f"({self.overruns} overruns), ball {'fell' if e.fell else 'stayed on the board'}"
            + (f", stopped: {self.stop_reason}" if self.stop_reason else "")
        ]
        if self.commands:
            parts.append(
                f"input-to-command latency p50 {self.latency_p50_ms:.1f} ms, "
                f"p99 {self.latency_p99_ms:.1f} ms over {self.commands} commands"
            )
        else:
            parts.append("no input command arrived")
        if any(self.dropped.values()):
            reasons = ", ".join(f"{k} {v}" for k, v in self.dropped.items() if v)
            parts.append(f"{sum(self.dropped.values())} packets dropped ({reasons})")
        if e.recording:
            parts.append(f"recorded to {e.recording}")
        return "; ".join(parts)


@contextlib.contextmanager
def stop_on_signals(human: LiveHuman) -> Iterator[None]:
    """While active, SIGINT and SIGTERM ask ``human`` to stop instead of interrupting.

    The first signal restores the previous handlers, so a second Ctrl-C interrupts a
    loop that does not stop. Outside the main thread (where Python cannot install
    handlers) signals keep their usual effect.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}
    previous = {sig: signal.getsignal(sig) for sig in names}

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    def handler(signum: int, frame: object) -> None:
        human.request_stop(names[signal.Signals(signum)])
        restore()

    for sig in names:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        restore()


def run_teleop(
    env: control.Environment,
    policy: Policy,
    *,
    record_path: RecordingFolder | str | os.PathLike[str] | None = None,
    meta: dict | None = None,
    status: TextIO | None = sys.stdout,
    status_interval: float = 0.25,
    observers: Sequence[StepObserver] = (),
    clock: Clock | None = None,
) -> TeleopSummary:
    """Runs one episode in real time with the live human of ``env``.

    The episode ends when the ball falls, the person stops (``q``, Ctrl-C, SIGTERM) or
    the environment's time limit is reached; the recording (if any) is saved in every case.

    Args:
        env: An environment from :func:`twin.load` whose human is a :class:`LiveHuman`.
        policy: The robot's policy.
        record_path: Where the episode's recording goes (a ``.npz`` file, or the next
            episode of a :class:`twin.recording.RecordingFolder`), if anywhere.
        meta: Extra header entries of the recording.
        status: Stream for the live status line; None for no display.
        status_interval: Time between two status draws [s].
        observers: More observers (viewers), called before the pacer's wait.
        clock: The pacer's clock; the wall clock by default (tests pass a fake one).

    Raises:
        TwinError: If the environment's human is not a live input.
    """
    human = env.task.human
    if not isinstance(human, LiveHuman):
        raise TwinError(
            f"Teleoperation needs a live human (control.teleop), got {type(human).__name__}; "
            "pass one to twin.load(human=...)."
        )
    pacer = Pacer(env.control_timestep(), clock)
    chain: list[StepObserver] = list(observers)
    recording = None
    if record_path is not None:
        recording = EpisodeRecording(env, record_path, meta)
        chain.append(InputLog(human, recording))
    if status is not None:
        chain.append(StatusLine(human, pacer, status, status_interval))
    chain.append(pacer)  # last: its wait comes after everything else of the step
    try:
        with stop_on_signals(human):
            summary = run_episode(env, policy, recording=recording, observers=chain)
    finally:
        for observer in chain[len(observers) :]:
            observer.close()
    p50, p99 = human.latency_ms()
    return TeleopSummary(
        episode=summary,
        loop_rate_hz=pacer.mean_rate_hz(),
        overruns=pacer.overruns,
        latency_p50_ms=p50,
        latency_p99_ms=p99,
        commands=len(human.latencies_ns),
        dropped=dict(getattr(human, "dropped", {})),
        stop_reason=human.stop_reason,
    )


def episode_steps(seconds: float, control_timestep: float) -> int:
    """Control steps that fill ``seconds`` [s] of wall-clock time (at least one)."""
    steps = seconds / control_timestep if math.isfinite(seconds) and seconds > 0 else math.nan
    if not math.isfinite(steps):
        raise TwinError(f"Session length must be a finite positive number of seconds, got {seconds!r}.")
    return max(1, int(round(steps)))
