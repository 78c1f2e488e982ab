"""A live session: Algorithm 1 with a person on the human's edge, in wall-clock time.

A driver of Algorithm 1 as a study's session is (:class:`learning.study.learner.Learner`: the
board's pretrained policy, the EVL or Bayes reward map after every episode, the goal frame;
:class:`learning.study.session_folder.SessionFolder`: every write; a validation episode with
the policy frozen), episode by episode, with what a person needs:

* each episode runs in wall-clock time, on the twin at 20 Hz on the one
  :class:`robots.pacing.Pacer` (the arm paces itself at its control period), and nothing starts
  until the person says ready (SPACE or the gamepad's Start; an input without buttons,
  a UDP sender, is ready while it sends);
* the PPO update (and with ``rehearsal_steps`` a rehearsal on the twin) runs between
  episodes (:mod:`learning.agent.episode_ppo`), never while the person holds the board;
  the wait (update and save) is recorded per episode (``wait_s``) and shown as "the
  robot is learning" with a progress bar (and, from the second rehearsal on, an estimate);
* the paper's stop rule: "done" (G or the gamepad's A: the ball is where I want it) ends
  training; the validation follows, and ``stopped_at`` records the episode;
* q, Ctrl-C or the gamepad's Select pause the session: everything finished is saved
  (``progress.json``, the policy after the latest update, every recording), and the same
  command on the same folder continues it; the episode in play is recorded ``paused``;
* R or the gamepad's X (re-record) end the episode in play, discard it and play it again;
* a UDP input's datagrams (received, accepted, dropped by reason, dropped by the kernel
  unread) are counted per episode (``datagrams``) and over the session;
* an episode in which the input was lost (UDP silent, gamepad unplugged: the hand holds)
  is marked ``input_lost`` and kept out of learning unless the person presses "keep".

A simulated subject runs the same path (no pacing, no prompts), so people and simulated
subjects are compared under one learning schedule. The episodes run on the twin by default;
``make_env`` puts them elsewhere (the arm: :func:`learning.study.arm_session.live_on_arm`).
The folder is a :mod:`learning.study.session_folder` (``session.json`` last,
whole) plus ``progress.json``; ``session.json`` names every recording the session made:
training episodes kept out of learning are listed under ``discarded`` (their recordings
stay in ``recordings/``), validation episodes not counted (paused, re-recorded) under
``validation_aside``, their recordings moved to ``validation/aside/``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from control.human import Human
from control.teleop.live import LiveHuman
from learning.agent.episode_ppo import EpisodeRollout
from learning.errors import StudyFolderError
from learning.evl.reward import learns_reward
from learning.study.folder import PROGRESS_FILE, as_json, check_folder, claim_folder, finished_session
from learning.study.learner import Learner
from learning.study.session import (
    EpisodeLog,
    SessionConfig,
    SessionResult,
    episode_row,
    learn_episode,
    play_episode,
    recording_meta,
    show_learning,
    validation_episode,
)
from learning.study.session_folder import SessionFolder
from robots.errors import ProjectError
from robots.pacing import Clock, Pacer, WallClock
from twin.gym_env import BoardEnv
from twin.recording import Episode, read_episode
from twin.realtime.episode_status import RERECORD_KEY, EpisodeStatus, StatusScreen

# Episodes in a row kept out of learning for lost input before the session pauses: a
# sender that keeps failing would otherwise pile up recordings and never reach the end.
MAX_LOST_IN_A_ROW = 3
PROMPT_POLL = 0.05  # [s] between two looks at the buttons while the session waits
SCREEN_HZ = 4.0  # [Hz] status redraws during an episode

# Makes a live session's environment: (steps, partner, validation) to a twin.BoardEnv or
# an environment of its face (twin.hardware.arm_env.ArmBoardEnv).
EnvFactory = Callable[[int, Human, bool], gym.Env]


def twin_envs(board: str) -> EnvFactory:
    """The twin's environments on ``board``, the partner on the human's edge."""
    return lambda steps, partner, validation: BoardEnv(board, human=partner, steps=steps)


class Partner(Human):
    """The person as the task sees them: "done" (or a simulated subject's own stop) ends
    the episode; a quit request (a pause) and the re-record key end it too, as its
    :attr:`interruption`. ``allow_done`` False (the validation) runs the episode to its
    end unless the person quits or re-records.
    """

    def __init__(self, human: Human, keys: LiveHuman | None, allow_done: bool = True) -> None:
        self.human, self.keys, self.allow_done = human, keys, allow_done
        self.done = self.rerecord = False

    def reset(self, random: np.random.Generator) -> None:
        self.done = self.rerecord = False
        if self.keys is not None:
            self.keys.take_press("rerecord")  # pressed before the episode: no episode to discard
        self.human.reset(random)

    def act(self, observation) -> np.ndarray:
        if self.keys is not None:
            self.done = self.done or (self.allow_done and self.keys.take_press("done"))
            self.rerecord = self.rerecord or self.keys.take_press("rerecord")
        return self.human.act(observation)

    @property
    def interruption(self) -> str | None:
        if self.quit:
            return "paused"
        return "re-record" if self.rerecord else None

    @property
    def quit(self) -> bool:
        live = [h for h in (self.human, self.keys) if isinstance(h, LiveHuman)]
        return any(h.wants_to_stop for h in live)

    @property
    def wants_to_stop(self) -> bool:
        simulated_stop = self.allow_done and not isinstance(self.human, LiveHuman) and self.human.wants_to_stop
        return self.done or self.interruption is not None or simulated_stop

    @property
    def intended_goal(self) -> np.ndarray | None:
        return self.human.intended_goal


class EpisodeWatch:
    """A step observer of a live episode: the screen's countdown, lost input, step times."""

    def __init__(self, session: LiveSession, phase: str, episode: int, steps: int) -> None:
        self.session, self.phase, self.episode, self.steps = session, phase, episode, steps
        self.step = 0
        self.lost_steps = 0
        self.times: list[float] = []
        self._next = -math.inf
        self._counts: dict[str, int] = {}

    def on_reset(self, physics) -> None:
        self.step = 0
        self.times = [self.session.clock.now()]
        self._counts = input_counts(self.session.human)

    def on_step(self, physics) -> None:
        s = self.session
        self.step += 1
        self.times.append(s.clock.now())
        human = s.human
        lost = isinstance(human, LiveHuman) and human.lost
        self.lost_steps += int(lost)
        if s.screen is None or self.times[-1] < self._next:
            return
        self._next = self.times[-1] + 1.0 / SCREEN_HZ
        left = (self.steps - self.step) * s.dt
        note = "input lost: the hand holds" if lost else ""
        tail = ""
        if isinstance(human, LiveHuman):
            p50, p99 = human.latency_ms()
            tail = f"{human.status()} | latency p50/p99 {p50:.1f}/{p99:.1f} ms"
        s.screen.show(EpisodeStatus(self.phase, self.episode, s.config.iterations, left, note=note), tail)

    def close(self) -> None:
        pass

    def figures(self) -> dict[str, Any]:
        """Loop period p50/p99 [ms], the steps the input was lost and (a UDP input) the
        episode's datagrams by fate."""
        periods = np.diff(self.times) * 1e3 if len(self.times) > 1 else np.array([math.nan])
        p50, p99 = np.percentile(periods, [50, 99])
        figures: dict[str, Any] = {"period_p50_ms": float(p50), "period_p99_ms": float(p99), "input_lost_steps": self.lost_steps}
        if self._counts:
            figures["datagrams"] = self.session.human.counts_since(self._counts)
        return figures


def input_counts(human: Human) -> dict[str, int]:
    """A live input's running counts (:meth:`LiveHuman.counts`); {} for a simulated subject."""
    return human.counts() if isinstance(human, LiveHuman) else {}


@dataclasses.dataclass
class LiveResult:
    """What :meth:`LiveSession.run` did: ``session.json`` if finished, else the progress."""

    finished: bool
    paused: bool
    record: dict[str, Any]
    out_dir: Path
    reason: str = ""  # why it paused, when the session paused itself (input lost again and again)
    stopped_by: str | None = None  # what paused it: "q pressed", "Ctrl-C", "SIGTERM"


@dataclasses.dataclass(frozen=True)
class LiveOptions:
    """How a live session meets its person and where it runs; built once at the edge
    (``twin train --human``, ``twin participant``, :func:`learning.study.arm_session.live_on_arm`).

    Attributes:
        keys: Where the buttons come from: the human if it has buttons (keyboard,
            gamepad), a keyboard on the terminal for a UDP sender, or None (then a
            live input is ready while it speaks).
        clock: The pacer's and the prompts' clock; None: the wall clock.
        screen: Where the person's status goes; None for none.
        viewer_factory: Makes the meshcat viewer of a :func:`twin.load` environment.
        pace: Hold episodes to wall-clock time (None: for a live human only; an
            environment that paces itself, the arm's, needs none).
        extra: More top-level entries of ``session.json`` (the participant's pseudonym,
            the input's name).
        make_env: Makes the training and the validation environments (None:
            :func:`twin_envs` of the board).
        meta: More meta entries of every recording (the arm's backend).
        ready_note: What the ready prompt adds (on the real arm: place the ball).
    """

    keys: LiveHuman | None = None
    clock: Clock | None = None
    screen: StatusScreen | None = None
    viewer_factory: Callable[[Any], Any] | None = None
    pace: bool | None = None
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    make_env: EnvFactory | None = None
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    ready_note: str = ""


class LiveSession:
    """One live session into ``out_dir``; :meth:`run` plays it (or continues it).

    It composes a :class:`learning.study.learner.Learner` (what is learned), a
    :class:`learning.study.session_folder.SessionFolder` (what is written, with
    ``progress.json``), the environments of ``options.make_env`` and a viewer; each
    episode is :func:`learning.study.session.play_episode`, as a study's.

    Args:
        config: The session (``subject`` is the participant's number for a person).
        out_dir: The session folder: new, empty, or one this session paused in.
        human: The person's input (a :class:`LiveHuman`) or a simulated subject.
        options: The person's buttons, the clock, the screen, the viewer, where it runs.

    Raises:
        StudyFolderError: If ``out_dir`` holds another session or a finished one.
    """

    def __init__(self, config: SessionConfig, out_dir: str | Path, human: Human, options: LiveOptions = LiveOptions()) -> None:
        self.config, self.human, self.options = config, human, options
        self.keys, self.screen = options.keys, options.screen
        self.make_env = options.make_env if options.make_env is not None else twin_envs(config.board)
        self.clock = options.clock if options.clock is not None else WallClock()
        self.pace = isinstance(human, LiveHuman) if options.pace is None else options.pace
        self.out = Path(out_dir)
        if finished_session(self.out, config) is not None:
            raise StudyFolderError(f"{self.out} holds this session finished already; give another folder.")
        self.resuming = check_folder(self.out, PROGRESS_FILE, config)
        self.folder = SessionFolder(self.out)
        self.reason = ""  # why the session paused itself, if it did
        self.progress: dict[str, Any] = {
            "config": as_json(config), **options.extra, "iterations": [], "discarded": [],
            "validation_aside": [], "stopped_at": None, "training_done": False, "wall_seconds": 0.0,
            **({"datagrams": {}} if input_counts(human) else {}),
        }
        if self.resuming:
            saved = self.folder.read_progress()
            # The datagrams so far too: an earlier run's input may have been another one.
            kept = (*self.progress, "datagrams")
            self.progress.update({k: saved[k] for k in kept if k in saved and k != "config"})

    # -- set-up ------------------------------------------------------------------------

    def _start(self) -> None:
        """The session's folder, environment, viewer and learner: its start reward
        (``map_0000``), the starting policy (the saved one when continuing), the viewer;
        the rehearsal is run between episodes, where the person sees its progress."""
        c, options = self.config, self.options
        self.partner = Partner(self.human, self.keys)
        if self.resuming:
            self._list_unlisted()
        board_env = self.make_env(c.steps, self.partner, False)
        self.viewer = options.viewer_factory(board_env.env) if options.viewer_factory is not None else None
        self.meta = recording_meta(c, options.extra.get("input", type(self.human).__name__), dict(options.meta))
        first = len(self.progress["iterations"]) + len(self.progress["discarded"])
        saved = self.out / "policy.zip"
        self.learner = Learner(
            c, board_env, policy_path=saved if self.resuming and saved.is_file() else None,
            record=lambda env: EpisodeLog(env, self.folder.recordings, self.meta, self._ended, first=first),
        )  # fmt: skip
        self.env, self.model = self.learner.env, self.learner.policy
        show_learning(self.viewer, self.learner, self.folder.save_map(0, self.learner.start_map))
        self.dt = float(board_env.env.control_timestep())
        self._page = self.viewer.show_status if self.viewer is not None else None
        if self._page is not None and self.screen is not None:
            self.screen.add_page(self._page)  # the person's status on the page too
        self._episode: Episode | None = None
        self._rehearsal_rate = 0.0  # [twin steps / s] of the latest rehearsal
        self._last_update_s = 0.0  # [s] the reward and PPO updates took last time
        if self.resuming:
            self._replay_learning()

    def _ended(self, episode: Episode) -> None:
        self._episode = episode

    def _replay_learning(self) -> None:
        """Brings the reward map and the goal frame to where the paused session left them:
        the learner learns again from each recording it had learned from (in order)."""
        for row in self.progress["iterations"]:
            self.learner.learn_from(read_episode(self.out / row["recording"]))

    def _list_unlisted(self) -> None:
        """Lists under ``discarded`` each recording the paused session finished but did not
        save a row of (a write refused after it, a full disk): every finished episode is
        listed, and it is not learned from (its policy update was lost with the run)."""
        p = self.progress
        listed = {row["recording"] for row in (*p["iterations"], *p["discarded"])}
        for path in sorted(self.folder.recordings.glob("episode_*.npz")):
            name = f"{path.parent.name}/{path.name}"
            if name in listed:
                continue
            try:
                row = episode_row(read_episode(path), self.partner)
            except ProjectError as exc:
                row = {"recording": name, "unreadable": str(exc)}
            why = "the session stopped before this episode's learning was saved (a write failed)"
            p["discarded"].append({**row, "discarded": "interrupted", "why": why})
        # The session is not finished, so no validation recorded so far counts: each is set
        # aside (a run stopped during it, or before session.json was written).
        for path in sorted(self.folder.validation.glob("episode_*.npz")):
            try:
                row = episode_row(read_episode(path), self.partner)
            except ProjectError as exc:
                row = {"unreadable": str(exc)}
            why = "the session stopped during this validation or before its session.json was written"
            self._set_aside(path, row, "interrupted", why)

    def _set_aside(self, path: Path, row: dict[str, Any], kind: str, why: str) -> None:
        """Moves a validation recording not counted to ``validation/aside/`` and lists it
        under ``validation_aside`` (``kind`` and the sentence ``why``)."""
        moved = self.folder.set_validation_aside(path)
        aside = {**row, "recording": self.folder.name(moved), "set_aside": kind, "why": why}
        self.progress["validation_aside"].append(aside)
        self.save_progress()

    # -- the person's side -------------------------------------------------------------

    def _show(self, status: EpisodeStatus) -> None:
        if self.screen is not None:
            self.screen.show(status)

    def wait_ready(self, phase: str, episode: int, answers: tuple[str, ...] = ("ready", "done")) -> str:
        """Waits until the person answers; returns "ready", "done", "keep" or "quit".

        Presses typed before the prompt do not count. Without buttons, a live input is
        ready while it speaks; a simulated subject is always ready.
        """
        keys = self.keys
        if keys is not None:
            keys.clear_presses()
        if not isinstance(self.human, LiveHuman) and keys is None:
            return "ready"
        while True:
            if self.partner.quit:
                return "quit"
            for answer in answers:
                if keys is not None and keys.take_press(answer):
                    return answer
            if keys is None and isinstance(self.human, LiveHuman) and self.human.is_live():
                return "ready" if "ready" in answers else answers[0]
            note = self.options.ready_note if phase == "ready" else ""
            self._show(EpisodeStatus(phase, episode, self.config.iterations, note=note))
            self.clock.sleep(PROMPT_POLL)

    # -- the steps of Algorithm 1 ------------------------------------------------------

    def _viewers(self) -> tuple:
        return (self.viewer,) if self.viewer is not None else ()

    def _observers(self, watch: EpisodeWatch) -> tuple:
        """An episode's live observers: its status, and last the pacer (it waits after
        everything else)."""
        return (watch, Pacer(self.dt, self.clock)) if self.pace else (watch,)

    def play(self, phase: str, number: int, learn: bool, seed: int) -> tuple[Episode, dict, EpisodeRollout | None]:
        """One training episode on the session's env (paced for a person); returns it, its
        live figures and its rollout (if it is to be learned from)."""
        watch = EpisodeWatch(self, phase, number, self.config.steps)
        self.env.watch((*self._viewers(), *self._observers(watch)))
        rollout = EpisodeRollout(self.model) if learn else None
        self._episode = None
        play_episode(self.model, self.env, deterministic=False, seed=seed, rollout=rollout)
        return self._episode, self._figures(watch), rollout

    def _figures(self, watch: EpisodeWatch) -> dict[str, Any]:
        live: dict[str, Any] = watch.figures()
        if isinstance(self.human, LiveHuman):
            p50, p99 = self.human.latency_ms()
            live.update(latency_p50_ms=p50, latency_p99_ms=p99)
        live["input_lost"] = live["input_lost_steps"] > 0
        return live

    def learn(self, episode: Episode, rollout: EpisodeRollout | None, update_policy: bool) -> dict[str, Any]:
        """Algorithm 1, lines 5-10, while the person waits: the session learns from the
        episode (its row, the reward map, the goal), then one PPO update on it, and with
        ``rehearsal_steps`` a rehearsal on the twin; saves the policy. Returns the row,
        with the wait [s] (``wait_s``) and the rehearsal's figures.

        The progress bar counts the reward update and the PPO update as one share each and
        the rehearsal by its twin steps; its estimate of the whole wait comes from the
        previous rehearsal's speed (none before the first).
        """
        start = time.perf_counter()
        number, most = len(self.progress["iterations"]) + 1, self.config.iterations
        rehearse = self.learner.rehearsal if update_policy else None
        budget = rehearse.steps if rehearse is not None else 0
        shares = 2 + (budget > 0)
        estimate = math.nan
        if budget and self._rehearsal_rate > 0:
            estimate = self._last_update_s + budget / self._rehearsal_rate

        def show(done: float) -> None:
            self._show(EpisodeStatus("learning", number, most, progress=done / shares, estimate_s=estimate))

        show(0.0)
        row, _ = learn_episode(self.learner, self.folder, self.progress["iterations"], episode, self.partner, self.viewer)
        show(1.0)
        if update_policy and rollout is not None:
            rollout.learn()
        show(2.0)
        self._last_update_s = time.perf_counter() - start
        if rehearse is not None:
            figures = self.learner.rehearse(on_progress=lambda steps: show(2.0 + min(1.0, steps / budget)))
            row.update(figures)
            if figures["rehearsal_steps"]:
                self._rehearsal_rate = figures["rehearsal_steps"] / max(figures["rehearsal_seconds"], 1e-9)
        self.folder.save_policy(self.model)
        row["wait_s"] = time.perf_counter() - start
        return row

    def _stopped_by(self) -> str | None:
        live = [h for h in (self.human, self.keys) if isinstance(h, LiveHuman)]
        return next((h.stop_reason for h in live if h.stop_reason is not None), None)

    def save_progress(self) -> None:
        self.folder.write_progress(self.progress)

    def _discard(self, episode: Episode, live: dict[str, Any], kind: str, why: str) -> None:
        """Keeps an episode out of learning: its row under ``discarded`` (``kind`` and the
        sentence ``why``), its recording stays."""
        self.progress["discarded"].append({**episode_row(episode, self.partner, self.learner.goal, self.learner.confidence), **live, "discarded": kind, "why": why})
        self.save_progress()

    def _lost_why(self, live: dict[str, Any]) -> str:
        lost = f"{live['input_lost_steps']} of {self.config.steps} steps without input (the hand held)"
        if self.keys is None:
            return f"{lost}; kept out at once: no buttons to keep it (stdin is not a terminal)"
        return f"{lost}; the person did not keep it"

    def _train(self) -> bool:
        """The training episodes; False if the person quit (the session is paused)."""
        c, p = self.config, self.progress
        learning = learns_reward(c.method)
        lost_in_a_row = 0
        while len(p["iterations"]) < c.iterations and p["stopped_at"] is None:
            number = len(p["iterations"]) + 1
            ready_start = time.perf_counter()
            answer = self.wait_ready("ready", number)
            ready_wait = time.perf_counter() - ready_start  # the person's, not the episode's
            if answer == "quit":
                return False
            if answer == "done":  # between episodes: the previous one was the last
                p["stopped_at"] = len(p["iterations"])
                break
            seed = c.seed + len(p["iterations"]) + len(p["discarded"])
            episode, live, rollout = self.play("episode", number, learning, seed)
            live["ready_wait_s"] = ready_wait
            if self.partner.quit:
                self._discard(episode, live, "paused", "paused during the episode")
                return False
            if self.partner.rerecord:
                self._discard(episode, live, "re-recorded", f"re-recorded: {RERECORD_KEY} pressed in it")
                continue
            if live["input_lost"] and self.wait_ready("keep", number, ("keep", "ready")) != "keep":
                self._discard(episode, live, "input lost", self._lost_why(live))
                lost_in_a_row += 1
                if lost_in_a_row >= MAX_LOST_IN_A_ROW:
                    self.reason = (
                        f"the input was lost in {lost_in_a_row} episodes in a row, each kept out of "
                        f"learning: check the input (a UDP sender's datagrams), then run the same command"
                    )
                    return False
                if self.partner.quit:
                    return False
                continue
            lost_in_a_row = 0
            stopped = bool(episode.meta["stopped"])
            # Stopped: the ball is where the person wants it, so the policy stays as it played.
            row = self.learn(episode, rollout, update_policy=learning and not stopped)
            row.update(live)
            if stopped:
                p["stopped_at"] = len(p["iterations"])
            self.save_progress()
        p["training_done"] = True
        self.save_progress()
        return True

    def validate(self) -> bool:
        """The session's validation episode (policy frozen, deterministic), paced for a
        person, who cannot end it with "done"; False if the person quit."""
        c = self.config
        while True:  # again after each re-record
            if self.wait_ready("ready", 0, ("ready",)) == "quit":
                return False
            self.partner = partner = Partner(self.human, self.keys, allow_done=False)
            env = self.make_env(c.validation_steps, partner, True)
            watch = EpisodeWatch(self, "validation", 0, c.validation_steps)
            observers = (*self._viewers(), *self._observers(watch))
            episode = validation_episode(self.learner, env, self.folder, self.meta, observers, self.viewer)
            row = {**episode_row(episode, partner, self.learner.goal, self.learner.confidence), **self._figures(watch)}
            if partner.quit:
                self._set_aside(episode.path, row, "paused", "paused during the validation")
                return False
            if not partner.rerecord:
                self.progress["validation"] = row
                return True
            self._set_aside(episode.path, row, "re-recorded", f"re-recorded: {RERECORD_KEY} pressed in it")

    def run(self) -> LiveResult:
        """Plays the session (or what a paused one has left); writes ``session.json`` at the end."""
        start = time.perf_counter()
        claim_folder(self.out, PROGRESS_FILE, self.config)
        counts = input_counts(self.human)
        self._start()
        try:
            finished = self._train() and self.validate()
        finally:
            self.progress["wall_seconds"] += time.perf_counter() - start
            if counts:  # this run's datagrams onto those of the runs before it
                total = self.progress.setdefault("datagrams", {})
                for name, n in self.human.counts_since(counts).items():
                    total[name] = total.get(name, 0) + n
            if self.viewer is not None:
                if self.screen is not None:
                    self.screen.remove_page(self._page)
                self.viewer.close()
        p = self.progress
        if not finished:
            p.pop("validation", None)
            self.save_progress()
            # Where it paused: the episode in play or waited for (0: the validation).
            at = 0 if p["training_done"] else len(p["iterations"]) + 1
            self._show(EpisodeStatus("paused", at, self.config.iterations, note=self.reason))
            return LiveResult(False, True, p, self.out, self.reason, self._stopped_by())
        # The layout of every session.json (learning.study.session), then what a live one adds.
        base = SessionResult(self.config, p["iterations"], p["validation"], p["wall_seconds"], self.out).to_json()
        record = {
            **base,
            **{k: v for k, v in p.items() if k not in base},
            "stopped": p["stopped_at"] is not None,
            "waits_s": [row["wait_s"] for row in p["iterations"] if "wait_s" in row],
        }
        self.save_progress()
        self.folder.write_session(record)
        self._show(EpisodeStatus("finished", len(p["iterations"]), self.config.iterations))
        return LiveResult(True, False, record, self.out)


def update_wait_p95(sessions: list[dict[str, Any]]) -> float:
    """The 95th percentile [s] of the waits between episodes over ``sessions``."""
    waits = [w for s in sessions for w in s.get("waits_s", [])]
    return float(np.percentile(waits, 95)) if waits else math.nan
