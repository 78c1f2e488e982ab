"""What a session runs: :class:`SessionConfig`, a study's :class:`StudySchedule` of them,
and the pretrained policy every method starts from."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from learning.agent.authority import check_arbitration
from learning.agent.goal_frame import check_climb_from, check_goal_step
from learning.agent.ppo import PPOConfig, check_ppo_file
from learning.agent.rehearsal import check_rehearsal_steps
from learning.agent.reward_env import check_reward_shape
from learning.errors import InvalidParameterError
from learning.evl.model import check_posterior_memory
from learning.evl.reward import check_method
from twin.scene import check_board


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
        method: "evl", "bayes", "fixed" or "oracle" (the bounds: fixed the floor, oracle,
            held at a simulated subject's intended goal, the ceiling).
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
        goal_step: None: after each map the frame's goal jumps to the map's peak; a
            length [m]: it climbs to the map's highest cell within that distance of where
            it is (:func:`learning.agent.goal_frame.climbed_peak`), so the map's shape acts.
        climb_from: Where that climb starts after each map: ``goal`` (where the frame's
            goal was) or ``ball`` (the latest episode's mean ball position, where the
            partner left it); only with ``goal_step``.
        policies: Folder of the pretrained policy every method starts from
            (``fixed_{board}.zip``); None: the committed ones in ``assets/policies``.
        ppo: PPO hyperparameters (Table I).
        rehearsal_steps: Twin steps of PPO with a fitted partner model after each
            training episode of ``evl`` and ``bayes`` (:mod:`learning.agent.rehearsal`); 0: none.
        reward_shape: How the learner sees each reward map, one of
            :data:`learning.agent.reward_env.REWARD_SHAPES` ("log": :func:`unit_range`; "eq10":
            Eq. 10's own shape, :func:`learning.agent.reward_env.eq10_range`).
        arbitration: ``off`` (the robot leads) or ``confidence``: ``evl`` and ``bayes`` blend
            their command with a follower of the partner's push by an authority that rises
            with the goal posterior's confidence (:mod:`learning.agent.arbitrated_env`);
            the bounds (``fixed``, ``oracle``) always lead.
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
    goal_step: float | None = None
    climb_from: str = "goal"
    policies: str | None = None
    ppo: PPOConfig = PPOConfig()
    rehearsal_steps: int = 0
    reward_shape: str = "log"
    arbitration: str = "off"

    def __post_init__(self) -> None:
        check_board(self.board)
        check_arbitration(self.arbitration)
        check_method(self.method)
        check_rehearsal_steps(self.rehearsal_steps)
        check_reward_shape(self.reward_shape)
        if self.policies is not None:
            pretrained_policy_path(self.board, self.policies)
        for name in ("iterations", "steps", "validation_steps"):
            if int(getattr(self, name)) < 1:
                raise InvalidParameterError(f"{name} must be >= 1; got {getattr(self, name)!r}.")
        check_posterior_memory(self.posterior_memory, self.memory)
        check_goal_step(self.goal_step, self.goal_frame)
        check_climb_from(self.climb_from, self.goal_step)


def _session_default(name: str) -> Any:
    """:class:`SessionConfig`'s default of ``name``: a study's schedule writes none of its own."""
    return next(f.default for f in dataclasses.fields(SessionConfig) if f.name == name)


@dataclasses.dataclass(frozen=True, kw_only=True)
class StudySchedule:
    """What every session of a study shares: :class:`SessionConfig`'s options beyond the
    board, the method and the subject (keyword-only, so a study's own fields come first),
    with :class:`SessionConfig`'s defaults.

    Attributes:
        iterations, steps, validation_steps, seed, goal_frame, goal_step, climb_from, policies,
        memory, posterior_memory, rehearsal_steps, reward_shape, arbitration: As in
        :class:`SessionConfig`.
    """

    iterations: int = _session_default("iterations")
    steps: int = _session_default("steps")
    validation_steps: int = _session_default("validation_steps")
    seed: int = _session_default("seed")
    goal_frame: bool = _session_default("goal_frame")
    goal_step: float | None = _session_default("goal_step")
    climb_from: str = _session_default("climb_from")
    policies: str | None = _session_default("policies")
    memory: int = _session_default("memory")
    posterior_memory: int | None = _session_default("posterior_memory")
    rehearsal_steps: int = _session_default("rehearsal_steps")
    reward_shape: str = _session_default("reward_shape")
    arbitration: str = _session_default("arbitration")

    def template(self, board: str, method: str) -> SessionConfig:
        """The session of subject 0 with ``method`` on ``board``: every other is this one
        with its own subject (:meth:`session_config`)."""
        shared = {f.name: getattr(self, f.name) for f in dataclasses.fields(StudySchedule)}
        return SessionConfig(board, method, 0, **shared)

    def session_config(self, board: str, method: str, subject: int) -> SessionConfig:
        """The session of ``subject`` with ``method`` on ``board`` under this schedule."""
        return dataclasses.replace(self.template(board, method), subject=subject)
