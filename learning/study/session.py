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

Outputs in the session folder::

    policy.zip                  the final policy (loads with stable_baselines3.PPO.load)
    recordings/episode_NNNN.npz one recording per training episode (twin.recording)
    validation/episode_NNNN.npz the validation episode

Recordings are never replaced: a second session into the same folder numbers its
episodes on (docs/recordings.md), and each row of ``session.json`` names its recording.
    reward_maps/map_NNNN.npz    the reward map after each episode, and map_0000 the first
    session.json                configuration, per-episode metrics (Eq. 11-16), validation

With a ``viewer_factory`` (``twin train --meshcat``), a meshcat viewer watches every
episode, shows the map the policy learns from after each update, the subject's intended
goal and the policy's goal.
"""

from __future__ import annotations

import dataclasses
import io
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from control.human import Human
from learning.errors import InvalidParameterError
from learning.evl.model import EvlModel, check_posterior_memory
from learning.agent.goal_frame import GoalFrame, map_peak
from learning.evl.grid import StateGrid
from learning.study.metrics import episode_metrics, with_fall_rule
from learning.agent.ppo import PPOConfig, check_ppo_file, load_ppo
from learning.agent.rehearsal import Rehearsal, check_rehearsal_steps
from learning.evl.reward import RewardMap, check_method, learns_reward
from learning.agent.reward_env import (
    RewardMapEnv,
    StateReward,
    check_reward_shape,
    shape_reward,
    start_reward,
)
from learning.evl.smbi import Smbi
from twin.gym_env import BoardEnv
from twin.observers import StepObserver
from twin.outputs import check_writable_folder, write_atomic, write_json_atomic
from twin.recording import Episode, EpisodeRecording, open_recording_folder, read_episode
from twin.scene import check_board

if TYPE_CHECKING:
    from twin.viewer import MeshcatViewer

GRID_SHAPE = (64, 64)


def pretrained_policy_path(board: str, folder: str | os.PathLike[str] | None = None) -> Path:
    """The ``fixed`` policy of ``board`` in ``folder`` (default: the committed ones).

    ``scripts/pretrain_fixed.py`` makes them, named ``fixed_{board}.zip``.

    Raises:
        InvalidParameterError: if ``folder`` is given and holds no policy for ``board``, or
            one that is not a stable-baselines3 save.
    """
    from assets import ASSETS_DIR
    from twin.inputs import check_input_folder

    name = f"fixed_{check_board(board)}.zip"
    if folder is None:
        return ASSETS_DIR / "policies" / name
    check_input_folder(folder, "Policies folder", "give the folder scripts/pretrain_fixed.py --out wrote", InvalidParameterError)
    path = Path(folder) / name
    if not path.is_file():
        found = sorted(f.name for f in Path(folder).glob("fixed_*.zip")) if Path(folder).is_dir() else []
        raise InvalidParameterError(
            f"No pretrained policy for the {board} board in {str(folder)!r}: expected {path.name} "
            f"(as scripts/pretrain_fixed.py --out writes it); found {found or 'none'}."
        )
    return check_ppo_file(path)


@dataclasses.dataclass(frozen=True)
class SessionConfig:
    """What one session runs.

    Attributes:
        board: "walled" or "open".
        method: "evl", "bayes" or "fixed".
        subject: The subject's index in the population.
        seed: Seeds the population, PPO and the episodes.
        iterations: Most training episodes; the subject may stop earlier.
        steps: Control steps per training episode.
        validation_steps: Control steps of the validation episode.
        memory: Earlier episodes the EVL model remembers.
        posterior_memory: Of those, how many the SMBI posterior learns from; 0 (the
            default, the paper's methods): the latest episode's posterior, for ``bayes``
            alone and for ``evl`` with H1-H4 over all remembered episodes; None: all of
            them (the full-memory ablation; see :class:`learning.evl.model.EvlModel`).
        goal_frame: ``evl`` and ``bayes`` show the policy the ball relative to the peak of
            the latest reward map (:mod:`learning.agent.goal_frame`); False shows it the twin's
            observation as is, so only PPO's updates can move the goal.
        policies: Folder of the pretrained policy every method starts from
            (``fixed_{board}.zip``); None: the committed ones in ``assets/policies``.
        ppo: PPO hyperparameters (Table I).
        rehearsal_steps: Twin steps of PPO with a fitted partner model after each
            training episode of ``evl`` and ``bayes`` (:mod:`learning.agent.rehearsal`); 0: none.
        reward_shape: How the learner sees each reward map, one of
            :data:`learning.agent.reward_env.REWARD_SHAPES` ("log": :func:`unit_range`; "eq10":
            Eq. 10's own shape, :func:`learning.agent.reward_env.eq10_range`).
    """

    board: str
    method: str
    subject: int
    seed: int = 0
    iterations: int = 15
    steps: int = 800
    validation_steps: int = 800
    memory: int = 50
    posterior_memory: int | None = 0
    goal_frame: bool = True
    policies: str | None = None
    ppo: PPOConfig = PPOConfig()
    rehearsal_steps: int = 0
    reward_shape: str = "log"

    def __post_init__(self) -> None:
        check_board(self.board)
        check_method(self.method)
        check_rehearsal_steps(self.rehearsal_steps)
        check_reward_shape(self.reward_shape)
        if self.policies is not None:
            pretrained_policy_path(self.board, self.policies)
        for name in ("iterations", "steps", "validation_steps"):
            if int(getattr(self, name)) < 1:
                raise InvalidParameterError(f"{name} must be >= 1; got {getattr(self, name)!r}.")
        check_posterior_memory(self.posterior_memory, self.memory)


@dataclasses.dataclass(frozen=True, kw_only=True)
class StudySchedule:
    """What every session of a study shares: :class:`SessionConfig`'s options beyond the
    board, the method and the subject (keyword-only, so a study's own fields come first).

    Attributes:
        iterations, steps, validation_steps, seed, goal_frame, policies, memory,
        posterior_memory, rehearsal_steps, reward_shape: As in :class:`SessionConfig`.
    """

    iterations: int = 15
    steps: int = 800
    validation_steps: int = 800
    seed: int = 0
    goal_frame: bool = True
    policies: str | None = None
    memory: int = 50
    posterior_memory: int | None = 0
    rehearsal_steps: int = 0
    reward_shape: str = "log"

    def session_config(self, board: str, method: str, subject: int) -> SessionConfig:
        """The session of ``subject`` with ``method`` on ``board`` under this schedule."""
        shared = {f.name: getattr(self, f.name) for f in dataclasses.fields(StudySchedule)}
        return SessionConfig(board, method, subject, **shared)


class EpisodeLog(gym.Wrapper):
    """Records every episode of a :class:`twin.BoardEnv` and reports each one as it ends.

    Args:
        env: A :class:`twin.BoardEnv`, possibly wrapped.
        record_dir: The recording folder (``episode_NNNN.npz``, numbered on after those
            already there); opened (created, checked writable) here.
        meta: Extra meta entries of every recording.
        on_episode_end: Called with each finished episode, read back from its file.
        observers: Viewers and probes, called after the recording at reset and each step.
    """

    def __init__(
        self,
        env: gym.Env,
        record_dir: Path,
        meta: dict[str, Any],
        on_episode_end: Callable[[Episode], None],
        observers: Sequence[StepObserver] = (),
    ) -> None:
        super().__init__(env)
        base = env.unwrapped  # a twin.gym_env.DmControlGym: the twin's or the arm's
        self.recording = EpisodeRecording(
            base.env, open_recording_folder(record_dir), meta, base.recorded_series, base.measured
        )
        self.on_episode_end = on_episode_end
        self.observers = (self.recording, *observers)
        self.episodes = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        for observer in self.observers:
            observer.on_reset(self.env.unwrapped.physics)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        for observer in self.observers:
            observer.on_step(self.env.unwrapped.physics)
        if terminated or truncated:
            path = self.recording.end(self.episodes)
            self.episodes += 1
            self.on_episode_end(read_episode(path))
        return obs, reward, terminated, truncated, info


class _StopWhen(BaseCallback):
    """Ends ``learn`` once ``done()`` is true."""

    def __init__(self, done: Callable[[], bool]) -> None:
        super().__init__()
        self.done = done

    def _on_step(self) -> bool:
        return not self.done()


def save_reward_map(
    path: Path, grid: StateGrid, values: np.ndarray, method: str, episodes: int, **distributions: np.ndarray
) -> Path:
    """Writes a reward over the grid (and the distributions it was built from) as ``.npz``,
    whole or not at all (:func:`twin.outputs.write_atomic`; OutputWriteError on a full disk)."""
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        values=values,
        x_range=np.array(grid.x_range),
        y_range=np.array(grid.y_range),
        method=np.array(method),
        episodes=np.array(episodes),
        **distributions,
    )
    return write_atomic(path, buffer.getvalue(), "Reward map")


def _save_map(reward: RewardMap, path: Path) -> Path:
    features = {f"feature_{k}": v for k, v in reward.features.items()}
    return save_reward_map(
        path, reward.grid, reward.values, reward.method, reward.episodes,
        prior=reward.prior, posterior=reward.posterior, **features,
    )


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


def _summary(episode: Episode, human: Human) -> dict[str, Any]:
    goal = human.intended_goal
    return {
        "iteration": int(episode.meta["episode"]),
        **with_fall_rule(episode_metrics(episode), bool(episode.meta["fell"])),
        "steps": int(episode.meta["steps_run"]),
        "fell": bool(episode.meta["fell"]),
        "stopped": bool(episode.meta["stopped"]),
        "intended_goal": None if goal is None else np.asarray(goal, dtype=float).tolist(),
        "recording": f"{episode.path.parent.name}/{episode.path.name}",
    }


class Session:
    """One session of Algorithm 1: a partner (the subject) and a learning robot on one board.

    Made, a session has started its reward (:meth:`start_reward`: ``map_0000``, the
    reward its training env gives) and loaded the starting policy on that env. A driver
    then steps it, whoever the partner is (a simulated subject, a person at a gamepad)
    and whatever moves the board (the twin's arm, the arm over CAN)::

        session = Session(config, out_dir, human=partner, env=env)  # env: a BoardEnv
        session.train()             # lines 2-11: episodes until the partner stops
        session.validate()          # the frozen, deterministic validation episode
        result = session.finish()   # session.json, written last

    :meth:`train` plays on :attr:`env` (``env`` wrapped in the reward, the goal frame and
    the recording, :class:`EpisodeLog`); each training episode's end calls
    :meth:`learn_from` (lines 5-10: the EVL update, the new reward and goal, a
    rehearsal). For ``evl`` and ``bayes`` it is one continuous PPO ``learn``: PPO's
    rollouts run across episode ends, so PPO cannot learn one episode at a time; the
    driver paces episodes from inside (its partner's ``reset``, an observer, or
    ``on_episode``). For ``fixed``, :meth:`play_episode` until :attr:`over`. Call
    :meth:`close` in a ``finally`` (it closes the viewer; :func:`run_session` does).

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
        meta: More meta entries of every recording (a live session names the person's
            input as ``human``).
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
        torch.set_num_threads(1)
        self.config, self.on_episode = config, on_episode
        self.out = check_writable_folder(out_dir, "Session folder")
        self.human, self.board_env = _partner_and_env(config, human, env)
        info = self.board_env.task.info
        self.grid = StateGrid.from_extent(info.ball_extent.tolist(), GRID_SHAPE)
        # The goal prior of section IV-A: a 2-D Gaussian around the ball's start.
        self.smbi = Smbi(self.grid, prior_center=tuple(float(c) for c in info.p_board_ball_start[:2]))
        self.evl: EvlModel | None = None
        self.reward_env = RewardMapEnv(self.board_env, self.start_reward())
        self.start_xy = info.p_board_ball_start[:2]
        self.frame = GoalFrame(self.reward_env, self.start_xy)
        self.iterations: list[dict[str, Any]] = []
        self.validation: dict[str, Any] = {}
        self.viewer = viewer_factory(self.board_env.env) if viewer_factory is not None else None
        self._show_map(self.out / "reward_maps" / "map_0000.npz")
        self.episodes: list[Episode] = []  # what a rehearsal's partner model is fitted on
        self.meta = {
            "seed": config.seed, "method": config.method, "subject": config.subject,
            "human": type(self.human).__name__, "robot": f"ppo-{config.method}", **(meta or {}),
        }
        self.env = EpisodeLog(self.frame, self.out / "recordings", self.meta, self.learn_from, self._observers())
        self.model = load_ppo(
            policy_path or pretrained_policy_path(config.board, config.policies), self.env, config.ppo
        )
        self.rehearsal: Rehearsal | None = None
        if self.evl is not None and config.rehearsal_steps > 0:
            self.rehearsal = Rehearsal(
                self.model, config.board, config.rehearsal_steps, config.steps, self.start_xy,
                config.seed, config.ppo,
            )
        self.model.set_random_seed(config.seed)  # after the rehearsal's set-up draws its own

    def start_reward(self) -> StateReward:
        """Line 1: the reward the first episode learns from, saved as ``map_0000``.

        ``evl`` and ``bayes``: the EVL model's reward before any episode (its prior);
        ``fixed``: the pretraining reward (:func:`learning.agent.reward_env.start_reward`).
        """
        config, path = self.config, self.out / "reward_maps" / "map_0000.npz"
        if learns_reward(config.method):
            self.evl = EvlModel(
                self.grid, method=config.method, memory=config.memory,
                posterior_memory=config.posterior_memory, smbi=self.smbi,
            )
            _save_map(self.evl.reward, path)
            return shape_reward(self.evl.reward, config.reward_shape)
        reward = start_reward(self.board_env)
        xx, yy = np.meshgrid(self.grid.x_centers, self.grid.y_centers, indexing="ij")
        save_reward_map(
            path, self.grid, reward(np.stack([xx, yy], axis=-1)), "fixed", 0,
            prior=self.smbi.prior().distribution,
        )
        return reward

    @property
    def over(self) -> bool:
        """Line 11: the partner stopped, or ``config.iterations`` episodes were played."""
        rows = self.iterations
        return len(rows) >= self.config.iterations or bool(rows and rows[-1]["stopped"])

    def play_episode(self) -> None:
        """One training episode of the policy, sampled as PPO samples, without PPO updates;
        its end calls :meth:`learn_from`. The first one is seeded with ``config.seed``."""
        play_episode(self.model, self.env, deterministic=False, seed=None if self.iterations else self.config.seed)

    def learn_from(self, episode: Episode) -> dict[str, Any]:
        """Lines 5-10 after a training episode: its summary row, then (``evl``, ``bayes``)
        the EVL update, the env's new reward and the policy's new goal, saved as the
        next ``map_NNNN``, and the rehearsal's PPO steps. Returns the row."""
        row = self.summary(episode)
        self.iterations.append(row)
        if self.evl is not None:
            new = self.update_reward(episode)
            self._show_map(_save_map(new, self.out / "reward_maps" / f"map_{len(self.iterations):04d}.npz"))
            if self.rehearsal is not None:
                self.episodes.append(episode)
                row.update(self.rehearsal(self.episodes, self.reward_env.reward, self.frame.goal))
        if self.on_episode is not None:
            self.on_episode(row)
        return row

    def summary(self, episode: Episode) -> dict[str, Any]:
        """An episode's row: its metrics and where the policy held the ball in it."""
        row = _summary(episode, self.human)
        row["policy_goal"] = self.frame.goal.tolist()
        return row

    def update_reward(self, episode: Episode) -> RewardMap:
        """Lines 5-9 (``evl``, ``bayes``): the EVL model learns from the episode's ball
        trajectory; the env's reward and the policy's goal become the new map's. Returns
        the map (not saved: :meth:`learn_from` saves it; a paused session continued
        relearns its episodes with this alone)."""
        new = self.evl.update(episode["ball_position"], float(episode.meta["control_timestep"]))
        self.reward_env.set_reward(shape_reward(new, self.config.reward_shape))
        if self.config.goal_frame:
            self.frame.set_goal(map_peak(new))
        return new

    def train(self) -> None:
        """Lines 2-11: training episodes until :attr:`over`; then saves ``policy.zip``."""
        if self.evl is not None:
            budget = self.config.iterations * self.config.steps + self.config.ppo.n_steps
            self.model.learn(total_timesteps=budget, callback=_StopWhen(lambda: self.over))
        else:
            while not self.over:
                self.play_episode()
        buffer = io.BytesIO()
        self.model.save(buffer)
        write_atomic(self.out / "policy.zip", buffer.getvalue(), "Policy")

    def validate(self, env: BoardEnv | None = None, observers: Sequence[StepObserver] = ()) -> dict[str, Any]:
        """The validation episode: the policy frozen and deterministic, held at the last
        goal, with the partner's wish to stop ignored; returns its summary row.

        Args:
            env: Its :class:`twin.BoardEnv`; default the twin with the partner,
                ``config.validation_steps`` long.
            observers: More step observers after the viewer (a live session's status
                and its wall-clock pacer).
        """
        config = self.config
        if env is None:
            env = BoardEnv(
                config.board, human=_NoStop(self.human), steps=config.validation_steps,
                control_timestep=config.ppo.control_timestep,
            )
        if self.viewer is not None:
            self.viewer.watch(env.env)
        log = EpisodeLog(
            GoalFrame(env, self.start_xy, self.frame.goal), self.out / "validation", self.meta,
            self._validated, (*self._observers(), *observers),
        )
        play_episode(self.model, log, deterministic=True, seed=config.seed)
        return self.validation

    def finish(self) -> SessionResult:
        """Writes ``session.json``, last and whole: a complete one marks a finished
        session (a resumed study skips it)."""
        result = SessionResult(
            self.config, self.iterations, self.validation, time.perf_counter() - self.start_time, self.out
        )
        write_json_atomic(self.out / "session.json", result.to_json())
        return result

    def close(self) -> None:
        """Closes the viewer, if any."""
        if self.viewer is not None:
            self.viewer.close()

    def _observers(self) -> tuple[StepObserver, ...]:
        return (self.viewer,) if self.viewer is not None else ()

    def _validated(self, episode: Episode) -> None:
        self.validation.update(_summary(episode, self.human))
        if self.on_episode is not None:
            self.on_episode(self.validation)

    def _show_map(self, path: Path) -> None:
        if self.viewer is not None:
            shown = self.reward_env.reward
            if isinstance(shown, RewardMap):  # what the policy trains on: the rescaled map
                label = f"reward the learner sees ({self.config.reward_shape} rescale)"
                self.viewer.set_reward_map(shown.values, [shown.grid.x_range, shown.grid.y_range], label=label)
            else:
                with np.load(path) as saved:
                    self.viewer.set_reward_map(saved["values"], [saved["x_range"], saved["y_range"]])
            self.viewer.set_policy_goal(self.frame.goal)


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


def play_episode(model, env: gym.Env, deterministic: bool, seed: int | None = None) -> None:
    """One episode of ``model``'s policy on ``env``, without learning."""
    obs, _ = env.reset(seed=seed)
    while True:
        action, _ = model.predict(obs, deterministic=deterministic)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return
