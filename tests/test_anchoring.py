"""The anchoring itself, with arbitration on: a learner whose evidence is where it holds the
ball confirms itself; one that yields while unsure learns where the partner takes the ball."""

from __future__ import annotations

import numpy as np
import pytest

import learning.study.learner as learner_module
from control.board import CONTROL_TIMESTEP, RATE_LIMIT
from control.human import Human
from learning.evl.smbi import Smbi
from learning.study.config import SessionConfig
from learning.study.session import Session
from twin.humans import make_subject

pytestmark = pytest.mark.slow


class PassivePartner(Human):
    """A partner whose edge only follows: it turns its hand to the board's measured angles,
    pushing for nothing of its own."""

    def reset(self, random: np.random.Generator) -> None:
        self.hand = np.zeros(2)  # [rad] its edge's target, as the task integrates it

    def act(self, observation) -> np.ndarray:
        step = RATE_LIMIT * CONTROL_TIMESTEP  # [rad] a full-rate command's turn in one step
        action = np.clip(0.5 * (np.asarray(observation["board_angles"]) - self.hand) / step, -1.0, 1.0)
        self.hand = self.hand + step * action
        return action


def session_goals(session: Session) -> np.ndarray:
    """Trains ``session``; the learner's goal [m] at the start and after each training episode."""
    session.train()
    held = [row["policy_goal"] for row in session.iterations]  # the goal each episode was held at
    return np.array([*held, session.learner.goal])


@pytest.mark.xfail(
    strict=True,
    reason="measured no: with arbitration on the goal moved 2.55, 0.73, 0.73, 0, 0 cm in 5 "
    "episodes of 20 s (open board, 0.8 cm a mean; arbitration off: 0.52, 1.64, 1.47, 0, 0); the map's "
    "cells are 0.73 cm, so one cell's move a episode already fails, and in the first episode the "
    "robot follows a partner who only follows, so nobody holds the ball",
)
def test_with_a_passive_partner_the_learners_goal_drifts_less_than_half_a_centimetre_an_episode(tmp_path):
    config = SessionConfig("open", "evl", 0, iterations=5, steps=400, arbitration="confidence")
    session = Session(config, tmp_path, human=PassivePartner())
    goals = session_goals(session)
    drift = np.linalg.norm(np.diff(goals, axis=0), axis=1)  # [m] per episode
    print(f"goal drift per episode [cm]: {np.round(100 * drift, 2).tolist()}")
    assert drift.mean() < 0.005, f"goal drift per episode [cm]: {np.round(100 * drift, 2).tolist()}"


def test_a_prior_misplaced_ten_centimetres_from_the_subjects_goal_comes_within_five_in_fifteen_episodes(tmp_path, monkeypatch):
    subject = make_subject(0, "open", 0)
    goal = subject.intended_goal
    # The prior's centre 10 cm from the subject's goal, toward the board's middle.
    misplaced = goal + 0.10 * (-goal) / np.linalg.norm(goal)
    real_smbi = Smbi
    monkeypatch.setattr(learner_module, "Smbi", lambda grid, prior_center: real_smbi(grid, prior_center=tuple(misplaced)))
    config = SessionConfig("open", "evl", 0, iterations=15, arbitration="confidence")
    session = Session(config, tmp_path, human=subject)
    goals = session_goals(session)
    errors = [float(np.linalg.norm(g - row["intended_goal"])) for g, row in zip(goals[1:], session.iterations)]
    print(f"goal error after each episode [cm]: {np.round(100 * np.array(errors), 1).tolist()}")
    assert errors[-1] < 0.05, f"the learner's goal from the subject's after each episode [cm]: {np.round(100 * np.array(errors), 1).tolist()}"
