"""The paper's metrics (Eq. 11-16) match values worked out by hand for tiny episodes."""

from __future__ import annotations

import numpy as np
import pytest

from learning.errors import LearningError
from learning.study.metrics import (
    METRIC_NAMES,
    agreement,
    board_rho_max,
    density_ratio,
    episode_metrics,
    goal_position,
    goal_specificity,
    human_effort,
    trajectory_length,
)
from twin.recording import read_episode, write_episode

# A 3-4-5 triangle: one step of 5 cm from the origin.
TWO_STEPS = np.array([[0.0, 0.0], [0.03, 0.04]])


def test_goal_position_is_the_mean_ball_position():
    assert goal_position(TWO_STEPS) == pytest.approx((0.015, 0.02))


def test_goal_specificity_sums_the_distances_from_the_mean():
    # Each state is half of the 5 cm step from the mean: U = 2 * 0.025 m.
    assert goal_specificity(TWO_STEPS) == pytest.approx(0.05)


def test_goal_specificity_uses_mu_y_for_the_y_coordinate():
    # The ball rests at (0, 1): U is 0. Eq. 12 as printed, (y - mu_x), would give 2.
    assert goal_specificity(np.array([[0.0, 1.0], [0.0, 1.0]])) == 0.0


def test_trajectory_length_sums_the_steps_and_a_single_state_has_none():
    back_and_forth = np.array([[0.0, 0.0], [0.03, 0.04], [0.0, 0.0]])
    assert trajectory_length(back_and_forth) == pytest.approx(0.10)
    assert trajectory_length(np.array([[0.1, 0.2]])) == 0.0


def test_density_ratio_counts_the_states_within_five_percent_of_rho_max():
    # Mean (0.1, 0); distances 0.1, 0.1, 0.1, 0.3; radius 0.05 * 2.5 = 0.125.
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.4, 0.0]])
    assert density_ratio(xy, rho_max=2.5) == pytest.approx(0.75)
    # Radius 0.05 * 1.0 = 0.05 holds none of them.
    assert density_ratio(xy, rho_max=1.0) == 0.0


def test_rho_max_is_half_the_diagonal_of_the_board_extent():
    assert board_rho_max([[-0.3, 0.3], [-0.4, 0.4]]) == pytest.approx(0.5)
    # The walled board's 5 % radius is about 1.6 cm.
    assert 0.05 * board_rho_max([[-0.27, 0.27], [-0.17, 0.17]]) == pytest.approx(0.01595, abs=1e-5)


def test_human_effort_sums_the_magnitudes_of_both_axes():
    human = np.array([[0.5, -0.5], [1.0, 0.0], [-0.25, 0.0]])
    assert human_effort(human) == pytest.approx(2.25)


def test_agreement_counts_each_axis_of_each_step_and_zero_agrees_with_nothing():
    human = np.array([[1.0, -1.0], [0.5, 0.0], [-0.2, 0.3]])
    robot = np.array([[0.5, -0.2], [0.5, 0.5], [0.1, 0.3]])
    # Products: +, + | +, 0 | -, +  -> 4 of 6.
    assert agreement(human, robot) == pytest.approx(4 / 6)


def test_episode_metrics_reads_a_recording_and_takes_rho_max_from_its_board(tmp_path):
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.4, 0.0]])
    human = np.array([[0.5, -0.5], [1.0, 0.0], [-0.25, 0.0], [0.0, 0.0]])
    robot = np.array([[0.5, 0.5], [1.0, 0.0], [0.25, 0.0], [0.0, 0.0]])
    path = write_episode(
        tmp_path / "episode_0000.npz",
        {"ball_position": xy, "human_action": human, "action": robot},
        {"board_extent": [[-1.5, 1.5], [-2.0, 2.0]]},  # rho_max 2.5 m
    )
    metrics = episode_metrics(read_episode(path))
    assert tuple(metrics) == METRIC_NAMES
    assert metrics["mu_x"] == pytest.approx(0.1) and metrics["mu_y"] == 0.0
    assert metrics["U"] == pytest.approx(0.6)
    assert metrics["L"] == pytest.approx(0.4)
    assert metrics["delta"] == pytest.approx(0.75)
    assert metrics["sigma"] == pytest.approx(2.25)
    assert metrics["phi"] == pytest.approx(2 / 8)


@pytest.mark.parametrize(
    "xy, message",
    [
        (np.zeros((0, 2)), "empty"),
        (np.zeros((3, 3)), "shape"),
        (np.zeros(4), "shape"),
        (np.array([[0.0, 0.0], [np.nan, 0.0]]), "NaN"),
    ],
)
def test_bad_trajectories_raise_a_learning_error_that_says_what_is_wrong(xy, message):
    for metric in (goal_position, goal_specificity, trajectory_length):
        with pytest.raises(LearningError, match=message):
            metric(xy)


def test_bad_actions_and_parameters_raise_learning_errors():
    with pytest.raises(LearningError, match="same steps"):
        agreement(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(LearningError, match="inf"):
        human_effort(np.array([[np.inf, 0.0]]))
    with pytest.raises(LearningError, match="rho_max"):
        density_ratio(TWO_STEPS, rho_max=0.0)
    with pytest.raises(LearningError, match="board extent"):
        board_rho_max([[0.3, -0.3], [-0.2, 0.2]])


def test_the_fall_rule_fails_a_fallen_episodes_sums_and_keeps_what_ran_for_the_record():
    from learning.study.metrics import FAILED_IF_FELL, goal_jump, with_fall_rule

    metrics = {"mu_x": 0.1, "mu_y": 0.0, "U": 3.0, "L": 0.5, "delta": 0.2, "sigma": 9.0, "phi": 0.4}
    fallen = with_fall_rule(metrics, fell=True)
    assert all(fallen[name] is None for name in FAILED_IF_FELL)
    assert fallen["ran"]["U"] == 3.0 and fallen["mu_x"] == 0.1
    assert with_fall_rule(metrics, fell=False) == metrics
    assert goal_jump([{"mu_x": 0.0, "mu_y": 0.0}, {"mu_x": 0.03, "mu_y": 0.04}, {"mu_x": 0.03, "mu_y": 0.04}]) == pytest.approx(0.025)


def test_a_fallen_validation_loses_every_metric_of_its_pair_in_the_experiments_table():
    from learning.study.experiment import paired_wins, summarize

    def session(method, subject, U, fell):
        v = {"U": U, "L": 1.0, "delta": 0.5, "sigma": 10.0, "phi": 0.5, "mu_x": 0.0, "mu_y": 0.0,
             "fell": fell, "intended_goal": [0.0, 0.0]}
        if fell:
            v.update(U=None, L=None, delta=None, sigma=None, phi=None)
        return {"config": {"board": "open", "method": method, "subject": subject}, "validation": v,
                "iterations": [{"U": 5.0, "fell": False}], "stopped": False}

    sessions = [session("evl", 0, None, True), session("bayes", 0, 40.0, False),
                session("evl", 1, 10.0, False), session("bayes", 1, 20.0, False)]
    wins = paired_wins(sessions)["open"]["evl>bayes"]
    assert wins["U"] == [1, 2] and wins["phi"] == [0, 2]  # the fall lost subject 0's every metric
    table = summarize(sessions)["table"]["open"]
    assert table["evl"]["U"] == (10.0, 0.0) and table["evl"]["validation_fell"] == 1
    assert table["evl"]["goal_error"] == (0.0, 0.0)  # subject 0 fell: its goal error is failed
