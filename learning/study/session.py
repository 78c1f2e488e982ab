"""One cooperation session (Algorithm 1): a subject and a learning robot, episode after episode.

A session pairs one subject (one :class:`control.human.Human` object, whose memory
persists across the session's episodes) with a robot policy on one board:

* ``evl`` and ``bayes`` start from the board's pretrained ``fixed`` policy. PPO learns
  continuously (one ``learn`` call); after each episode the EVL model learns from the
  episode's ball trajectory (Algorithm 1, lines 5-9) and the environment's reward map is
  swapped for the new one (rescaled to [0, 1] by ``reward_shape``, :data:`learning.agent.reward_env.REWARD_SHAPES`), so the policy
  keeps learning from the evolved reward (line 10). The policy sees the ball relative
  to the new map's peak (:mod:`learning.agent.goal_frame`), so the pretrained holding moves to
  the goal the map points to at once, and PPO refines it from there.
* ``fixed`` runs the same episodes with the pretrained policy and learns nothing.

Every training episode samples its actions from the policy, as PPO does; the session
ends when the subject stops (line 11) or after ``iterations`` episodes. Then one
validation episode (the paper's Fig. 6, Table II) runs with the policy frozen and
deterministic.

The session folder's files are :mod:`learning.study.session_folder`'s (policy.zip, the
recordings, the validation, the reward maps, session.json). Recordings are never replaced:
a second session into the same folder numbers its episodes on (docs/recordings.md), and
each row of ``session.json`` names its recording.

With a ``viewer_factory`` (``twin train --meshcat``), a meshcat viewer watches every
episode, shows the map the policy learns from after each update, the subject's intended
goal and the policy's goal.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from control.human import Human
from learning.agent.episode_ppo import EpisodeRollout
from learning.agent.goal_frame import GoalFrame
from learning.errors import BallUnseenError
from learning.evl.reward import RewardMap
from learning.study.config import SessionConfig, StudySchedule, pretrained_policy_path  # noqa: F401 (their callers import them from here)
from learning.study.learner import Learner, ball_unseen
from learning.study.metrics import episode_metrics, with_fall_rule
from learning.study.session_folder import SessionFolder, save_reward_map  # noqa: F401 (its callers import it from here)
from twin.gym_env import BoardEnv
from twin.observers import StepObserver
from twin.recording import Episode, EpisodeRecording, open_recording_folder

if TYPE_CHECKING:
    from twin.viewer import MeshcatViewer

# Training episodes in a row whose ball the camera saw in no step before an arm session
# stops: each would teach the reward map the twin's guess, not the ball.
MAX_UNSEEN_EPISODES = 3


class EpisodeLog(gym.Wrapper):
    """Records every episode of a :class:`twin.BoardEnv` and hands each one, as it ends, to
    ``on_episode_end`` from memory (the recording is written whole first, never read back).

    Args:
        env: A :class:`twin.BoardEnv`, possibly wrapped.
        record_dir: The recording folder (``episode_NNNN.npz``, numbered on after those
            already there); opened (created, checked writable) here.
        meta: Extra meta entries of every recording.
        on_episode_end: Called with each finished episode.
        observers: Viewers and probes, called after the recording at reset and each step.
        first: The number the first episode's meta takes (a continued session's episodes so far).
    """

    def __init__(
        self,
        env: gym.Env,
        record_dir: Path,
        meta: dict[str, Any],
        on_episode_end: Callable[[Episode], None],
        observers: Sequence[StepObserver] = (),
        first: int = 0,
    ) -> None:
        super().__init__(env)
        base = env.unwrapped  # a twin.gym_env.DmControlGym: the twin's or the arm's
        self.recording = EpisodeRecording(
            base.env, open_recording_folder(record_dir), meta, base.recorded_series, base.measured
        )
        self.on_episode_end = on_episode_end
        self.observers = (self.recording, *observers)
        self.episodes = first

    def watch(self, observers: Sequence[StepObserver]) -> None:
        """The observers of the episodes from now on, after the recording."""
        self.observers = (self.recording, *observers)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        for observer in self.observers:
            observer.on_reset(self.env.unwrapped.physics)
        return obs, info

    def step(self, action):
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        except BaseException:  # an arm's error, Ctrl-C: the episode's rows so far are kept
            self.recording.end(self.episodes)
            raise
        for observer in self.observers:
            observer.on_step(self.env.unwrapped.physics)
        if terminated or truncated:
            path = self.recording.end(self.episodes)
            self.episodes += 1
            self.on_episode_end(recorded_episode(self.recording, path))
        return obs, reward, terminated, truncated, info


def recorded_episode(recording: EpisodeRecording, path: Path) -> Episode:
    """The episode ``recording`` just saved to ``path``, from memory: its series and its
    meta as :func:`twin.recording.read_episode` gives them back (the meta through JSON)."""
    recorder = recording.recorder
    return Episode(path, json.loads(json.dumps(recorder.meta)), recorder.arrays())


def play_episode(policy, env: gym.Env, deterministic: bool, seed: int | None = None, rollout: EpisodeRollout | None = None) -> None:
    """One episode of ``policy`` on ``env``, the one episode loop of every driver (a
    study's session, a live one, the arm's). With ``rollout``, its actions are sampled and
    kept for one PPO update after the episode (:mod:`learning.agent.episode_ppo`); else
    the policy only acts."""
    obs, _ = env.reset(seed=seed)
    while True:
        if rollout is not None:
            action = rollout.act(obs)
        else:
            action, _ = policy.predict(obs, deterministic=deterministic)
        obs, reward, terminated, truncated, _ = env.step(action)
        if rollout is not None:
            rollout.record(reward, obs, terminated, truncated)
        if terminated or truncated:
            return


class _StopWhen(BaseCallback):
    """Ends ``learn`` once ``done()`` is true."""

    def __init__(self, done: Callable[[], bool]) -> None:
        super().__init__()
        self.done = done

    def _on_step(self) -> bool:
        return not self.done()


class _NoStop(Human):
    """``human`` with its wish to stop ignored: the validation episode runs its full length."""

    def __init__(self, human: Human) -> None:
        self.human = human

    def reset(self, random: np.random.Generator) -> None:
        self.human.reset(random)

    def act(self, observation) -> np.ndarray:
        return self.human.act(observation)

    @property
    def intended_goal(self) -> np.ndarray | None:
        return self.human.intended_goal


@dataclasses.dataclass
class SessionResult:
    """What a session did; :meth:`to_json` is ``session.json``."""

    config: SessionConfig
    iterations: list[dict[str, Any]]
    validation: dict[str, Any]
    wall_seconds: float
    out_dir: Path

    def to_json(self) -> dict[str, Any]:
        config = dataclasses.asdict(self.config)
        return {
            "config": config,
            "iterations": self.iterations,
            "validation": self.validation,
            "stopped": bool(self.iterations and self.iterations[-1]["stopped"]),
            "wall_seconds": self.wall_seconds,
        }


def episode_row(
    episode: Episode, human: Human, policy_goal: np.ndarray | None = None, confidence: float | None = None
) -> dict[str, Any]:
    """An episode's row of ``session.json``: its metrics (Eq. 11-16, the fall rule), its
    end, the partner's intended goal and (given) where the policy held the ball in it and
    the learner's confidence [0, 1] it was played with (the robot's authority before a
    push, with arbitration)."""
    goal = human.intended_goal
    unseen = ball_unseen(episode)
    row = {
        "iteration": int(episode.meta["episode"]),
        # Unmeasured, the ball's path is the twin's guess: its metrics are failed as a fall's.
        **with_fall_rule(episode_metrics(episode), bool(episode.meta["fell"]) or unseen),
        **({"ball_unseen": True} if unseen else {}),
        "steps": int(episode.meta["steps_run"]),
        "fell": bool(episode.meta["fell"]),
        "stopped": bool(episode.meta["stopped"]),
        "intended_goal": None if goal is None else np.asarray(goal, dtype=float).tolist(),
        "recording": f"{episode.path.parent.name}/{episode.path.name}",
    }
    if policy_goal is not None:
        row["policy_goal"] = np.asarray(policy_goal).tolist()
    if confidence is not None:
        row["confidence"] = float(confidence)
    return row


def check_ball_seen(rows: Sequence[dict[str, Any]]) -> None:
    """Raises BallUnseenError if the camera saw the ball in none of the last
    :data:`MAX_UNSEEN_EPISODES` episodes' steps (``rows``: the session's rows so far)."""
    last = rows[-MAX_UNSEEN_EPISODES:]
    if len(last) == MAX_UNSEEN_EPISODES and all(row.get("ball_unseen") for row in last):
        raise BallUnseenError(
            f"the camera saw the ball in no step of the last {MAX_UNSEEN_EPISODES} episodes "
            f"({', '.join(row['recording'] for row in last)}; kept): check the camera, its "
            f"calibration (twin calibrate-camera) and the light, then start the session again."
        )


def recording_meta(config: SessionConfig, human: str, more: dict[str, Any] | None = None) -> dict[str, Any]:
    """The meta entries of every recording of a session (``human``: the partner's name)."""
    return {
        "seed": config.seed, "method": config.method, "subject": config.subject,
        "human": human, "robot": f"ppo-{config.method}", **(more or {}),
    }


def learn_episode(
    learner: Learner, folder: SessionFolder, rows: list[dict[str, Any]], episode: Episode, human: Human, viewer=None
) -> tuple[dict[str, Any], RewardMap | None]:
    """Lines 5-9 after a training episode, saved: its row (appended to ``rows``), then
    (``evl``, ``bayes``) the learner's new reward and goal, saved as the next ``map_NNNN``
    and shown. Returns the row and the new map (None: nothing learned).

    Raises:
        BallUnseenError: The camera saw the ball in none of the last episodes.
    """
    row = episode_row(episode, human, learner.goal, learner.confidence)
    rows.append(row)
    check_ball_seen(rows)
    new = learner.learn_from(episode)
    if learner.evl is not None:
        show_learning(viewer, learner, folder.save_map(len(rows), learner.current_map))
    return row, new


def show_learning(viewer, learner: Learner, path: Path) -> None:
    """Shows ``viewer`` (if any) the map the policy learns from and the policy's goal."""
    if viewer is None:
        return
    shown = learner.reward
    if isinstance(shown, RewardMap):  # what the policy trains on: the rescaled map
        label = f"reward the learner sees ({learner.config.reward_shape} rescale)"
        viewer.set_reward_map(shown.values, [shown.grid.x_range, shown.grid.y_range], label=label)
    else:
        with np.load(path) as saved:
            viewer.set_reward_map(saved["values"], [saved["x_range"], saved["y_range"]])
    viewer.set_policy_goal(learner.goal)


def validation_episode(
    learner: Learner, env: gym.Env, folder: SessionFolder, meta: dict[str, Any],
    observers: Sequence[StepObserver] = (), viewer=None,
) -> Episode:
    """The validation episode on ``env``: the policy frozen and deterministic, held at the
    last goal, recorded in ``validation/``; returns it."""
    if viewer is not None:
        viewer.watch(env.env)
    ended: list[Episode] = []
    log = EpisodeLog(learner.validation_env(env), folder.validation, meta, ended.append, observers)
    play_episode(learner.policy, log, deterministic=True, seed=learner.config.seed)
    return ended[-1]


class Session:
    """One session of Algorithm 1 in a study: a partner (a simulated subject) and a
    learning robot on one board, episodes as fast as they run.

    The session composes a :class:`learning.study.learner.Learner` (what is learned), a
    :class:`learning.study.session_folder.SessionFolder` (what is written), the board's
    environment and a viewer. The data flow of one session::

        partner ─┐                  ┌─ viewer (each step; the map after each episode)
                 ▼                  │
        board env (twin or arm) ─► reward map ─► goal frame ─► EpisodeLog ─► policy (PPO)
                 ▲   (Learner.reward_env)   (Learner.frame)      │   ▲ acts on each obs
                 │                                               │   │
                 │           episode in memory ◄── recording ◄───┘   │
                 │                  │           (folder: recordings/) │
                 │                  ▼                                 │
                 │   learn_episode: row ─► session.json rows          │
                 │                  EVL update ─► reward_maps/map_k ──┘ new reward, goal
                 │                  rehearsal (PPO on the twin)
                 └── next episode (lines 2-11) until the partner stops or ``iterations``;
                     then the validation (frozen, deterministic) ─► validation/, session.json

    Made, a session has its learner's start reward saved (``map_0000``) and the starting
    policy loaded. A driver then steps it::

        session = Session(config, out_dir, human=partner, env=env)  # env: a BoardEnv
        session.train()             # lines 2-11: episodes until the partner stops
        session.validate()          # the frozen, deterministic validation episode
        result = session.finish()   # session.json, written last

    For ``evl`` and ``bayes`` :meth:`train` is one continuous PPO ``learn``: PPO's
    rollouts run across episode ends, so PPO cannot learn one episode at a time; each
    episode's end calls :meth:`learn_from`. For ``fixed``, :meth:`play_episode` until
    :attr:`over`. Call :meth:`close` in a ``finally`` (it closes the viewer).

    Args:
        config: The session.
        out_dir: The session folder (created; OutputPathError if it cannot be written).
        human: The partner; default the one of ``env``, else subject ``config.subject``
            of the population drawn with ``config.seed`` (:func:`twin.humans.make_subject`).
        env: The training episodes' :class:`twin.BoardEnv`; default the twin on
            ``config.board`` with ``human``, ``config.steps`` a episode.
        policy_path: The starting policy; default the board's pretrained ``fixed`` one
            (from ``config.policies``).
        on_episode: Called with each episode's summary (training and validation).
        viewer_factory: Makes a viewer of a :func:`twin.load` environment
            (:func:`twin.viewer.board_viewer`); it watches every episode.
        meta: More meta entries of every recording (the arm's backend).
    """

    def __init__(
        self,
        config: SessionConfig,
        out_dir: str | os.PathLike[str],
        human: Human | None = None,
        env: BoardEnv | None = None,
        policy_path: str | os.PathLike[str] | None = None,
        on_episode: Callable[[dict[str, Any]], None] | None = None,
        viewer_factory: Callable[[Any], MeshcatViewer] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.start_time = time.perf_counter()
        self.config, self.on_episode = config, on_episode
        self.folder = SessionFolder(out_dir)
        self.out = self.folder.out
        self.human, self.board_env = _partner_and_env(config, human, env)
        self.iterations: list[dict[str, Any]] = []
        self.validation: dict[str, Any] = {}
        self.viewer = viewer_factory(self.board_env.env) if viewer_factory is not None else None
        self.meta = recording_meta(config, type(self.human).__name__, meta)
        observers = (self.viewer,) if self.viewer is not None else ()
        self.learner = Learner(
            config, self.board_env, policy_path=policy_path,
            record=lambda env: EpisodeLog(env, self.folder.recordings, self.meta, self.learn_from, observers),
        )  # fmt: skip
        self.model = self.learner.policy
        show_learning(self.viewer, self.learner, self.folder.save_map(0, self.learner.start_map))

    @property
    def frame(self) -> GoalFrame:
        """The goal frame the policy sees the ball in (its goal: ``frame.goal``)."""
        return self.learner.frame

    @property
    def over(self) -> bool:
        """Line 11: the partner stopped, or ``config.iterations`` episodes were played."""
        rows = self.iterations
        return len(rows) >= self.config.iterations or bool(rows and rows[-1]["stopped"])

    def play_episode(self) -> None:
        """One training episode of the policy, sampled as PPO samples, without PPO updates;
        its end calls :meth:`learn_from`. The first one is seeded with ``config.seed``."""
        play_episode(self.model, self.learner.env, deterministic=False, seed=None if self.iterations else self.config.seed)

    def learn_from(self, episode: Episode) -> dict[str, Any]:
        """Lines 5-10 after a training episode (:func:`learn_episode`, then the rehearsal's
        PPO steps); tells ``on_episode``. Returns the row."""
        row, new = learn_episode(self.learner, self.folder, self.iterations, episode, self.human, self.viewer)
        if new is not None:
            row.update(self.learner.rehearse())
        if self.on_episode is not None:
            self.on_episode(row)
        return row

    def train(self) -> None:
        """Lines 2-11: training episodes until :attr:`over`; then saves ``policy.zip``."""
        if self.learner.evl is not None:
            budget = self.config.iterations * self.config.steps + self.config.ppo.n_steps
            self.model.learn(total_timesteps=budget, callback=_StopWhen(lambda: self.over))
        else:
            while not self.over:
                self.play_episode()
        self.folder.save_policy(self.model)

    def validate(self, env: BoardEnv | None = None) -> dict[str, Any]:
        """The validation episode: the policy frozen and deterministic, held at the last
        goal, with the partner's wish to stop ignored; returns its summary row.

        Args:
            env: Its :class:`twin.BoardEnv`; default the twin with the partner,
                ``config.validation_steps`` long.
        """
        config = self.config
        if env is None:
            env = BoardEnv(
                config.board, human=_NoStop(self.human), steps=config.validation_steps,
                control_timestep=config.ppo.control_timestep,
            )
        observers = (self.viewer,) if self.viewer is not None else ()
        episode = validation_episode(self.learner, env, self.folder, self.meta, observers, self.viewer)
        self.validation.update(episode_row(episode, self.human, confidence=self.learner.confidence))
        if self.on_episode is not None:
            self.on_episode(self.validation)
        return self.validation

    def finish(self) -> SessionResult:
        """Writes ``session.json``, last and whole: a complete one marks a finished
        session (a resumed study skips it)."""
        result = SessionResult(
            self.config, self.iterations, self.validation, time.perf_counter() - self.start_time, self.out
        )
        self.folder.write_session(result.to_json())
        return result

    def close(self) -> None:
        """Closes the viewer, if any."""
        if self.viewer is not None:
            self.viewer.close()


def _partner_and_env(config: SessionConfig, human: Human | None, env: BoardEnv | None) -> tuple[Human, BoardEnv]:
    if env is not None:
        return (human or env.task.human), env
    if human is None:
        from twin.humans import make_subject

        human = make_subject(config.subject, config.board, config.seed)
    return human, BoardEnv(config.board, human=human, steps=config.steps, control_timestep=config.ppo.control_timestep)


def run_session(
    config: SessionConfig,
    out_dir: str | os.PathLike[str],
    human: Human | None = None,
    policy_path: str | os.PathLike[str] | None = None,
    on_episode: Callable[[dict[str, Any]], None] | None = None,
    viewer_factory: Callable[[Any], MeshcatViewer] | None = None,
) -> SessionResult:
    """Runs one :class:`Session` through (train, validate) and writes its outputs to
    ``out_dir``; the arguments are the session's."""
    session = Session(
        config, out_dir, human=human, policy_path=policy_path, on_episode=on_episode,
        viewer_factory=viewer_factory,
    )
    try:
        session.train()
        session.validate()
    finally:
        session.close()
    return session.finish()
