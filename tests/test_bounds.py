"""The bounds a learner is read against: Fixed the floor, the oracle (the pretrained holder
at the subject's intended goal) the ceiling, and each method's share of the gap between."""

from __future__ import annotations

import math

import numpy as np
import pytest

import twin
from control.human import LevelHuman
from learning.errors import InvalidParameterError
from learning.evl.reward import METHODS, check_method
from learning.study.config import SessionConfig
from learning.study.experiment import markdown_table, summarize
from learning.study.learner import Learner
from learning.study.metrics import gap_closed
from twin.humans import make_subject


def test_a_method_as_good_as_the_oracle_closes_the_whole_gap_and_one_as_fixed_none():
    assert gap_closed([2.0, 4.0], u_fixed=10.0, u_oracle=3.0) == pytest.approx(1.0)
    assert gap_closed([10.0], u_fixed=10.0, u_oracle=3.0) == pytest.approx(0.0)
    assert gap_closed([6.5], u_fixed=10.0, u_oracle=3.0) == pytest.approx(0.5)


def test_a_fallen_validation_counts_as_fixeds_mean_u():
    assert gap_closed([3.0, None], u_fixed=10.0, u_oracle=3.0) == pytest.approx(0.5)


def test_without_a_gap_between_the_bounds_the_share_is_not_a_number():
    assert math.isnan(gap_closed([3.0], u_fixed=3.0, u_oracle=4.0))


def test_the_oracle_is_asked_for_by_name_and_a_study_runs_the_papers_three_unless_told():
    assert check_method("oracle") == "oracle"
    assert METHODS == ("evl", "bayes", "fixed")


@pytest.mark.slow
def test_the_oracle_holds_the_ball_at_the_subjects_intended_goal_as_it_moves():
    subject = make_subject(0, "open", 0)
    env = twin.BoardEnv("open", human=subject, steps=20)
    learner = Learner(SessionConfig("open", "oracle", 0, steps=20), env)
    learner.env.reset(seed=0)
    for _ in range(5):
        learner.env.step(np.zeros(2))
        np.testing.assert_allclose(learner.goal, subject.intended_goal)
    assert np.linalg.norm(learner.goal - learner.start_xy) > 0.05  # subject 0 aims away from the start


def test_an_oracle_with_a_partner_that_tells_no_goal_is_refused_naming_what_it_needs():
    env = twin.BoardEnv("open", human=LevelHuman(), steps=20)
    with pytest.raises(InvalidParameterError, match="simulated subject"):
        Learner(SessionConfig("open", "oracle", 0, steps=20), env)


def session(method: str, subject: int, u: float | None) -> dict:
    validation = {"U": u, "L": 1.0, "delta": 0.5, "sigma": 1.0, "phi": 0.5, "fell": u is None,
                  "mu_x": 0.0, "mu_y": 0.0, "intended_goal": [0.0, 0.03]}
    return {"config": {"board": "open", "method": method, "subject": subject}, "stopped": False,
            "iterations": [{**validation, "fell": False, "U": 5.0}], "validation": validation}


def test_the_experiments_table_gives_each_methods_share_of_the_gap_when_both_bounds_ran():
    sessions = [session("fixed", 0, 10.0), session("oracle", 0, 2.0), session("evl", 0, 4.0)]
    summary = summarize(sessions)
    assert summary["table"]["open"]["evl"]["gap_closed"] == pytest.approx(0.75)
    assert summary["table"]["open"]["evl"]["goal_error"][0] == pytest.approx(0.03)
    assert "| open | evl | 0.75 |" in markdown_table(summary)


def test_without_the_oracle_the_table_has_no_share_of_the_gap():
    summary = summarize([session("fixed", 0, 10.0), session("evl", 0, 4.0)])
    assert "gap_closed" not in summary["table"]["open"]["evl"]
    assert "share of the gap" not in markdown_table(summary)
