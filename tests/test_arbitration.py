"""The robot yields while unsure: a compliant follower blended with the learned holder by
an authority that rises with the learner's confidence and drops while the partner pushes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import twin
from control.arbitration import ArbitrationParameters, authority, blend, filtered_push, follower_command
from control.errors import ParameterError
from control.human import Human, LevelHuman, ScriptedHuman
from learning.agent.arbitrated_env import ArbitratedEnv
from learning.agent.authority import goal_confidence
from learning.errors import InvalidParameterError, UnknownNameError
from learning.evl.grid import StateGrid
from learning.evl.smbi import Smbi
from learning.study.config import SessionConfig
from learning.study.learner import Learner
from learning.study.session import EpisodeLog, play_episode

PARAMETERS = ArbitrationParameters()


class Pusher(Human):
    """Turns its edge toward +roll and +pitch for ``steps`` control steps, then holds."""

    def __init__(self, steps: int = 20) -> None:
        self.steps, self.k = steps, 0

    def reset(self, random) -> None:
        self.k = 0

    def act(self, observation) -> np.ndarray:
        self.k += 1
        return np.array([0.5, 0.3]) if self.k <= self.steps else np.zeros(2)


def test_full_authority_is_the_leaders_command_and_none_the_followers():
    leader, follower = np.array([0.4, -0.2]), np.array([-0.6, 0.1])
    np.testing.assert_allclose(blend(1.0, leader, follower), leader)
    np.testing.assert_allclose(blend(0.0, leader, follower), follower)
    np.testing.assert_allclose(blend(0.25, leader, follower), 0.25 * leader + 0.75 * follower)


def test_an_authority_outside_zero_to_one_is_refused_naming_the_range():
    with pytest.raises(ParameterError, match=r"\[0, 1\]"):
        blend(1.5, np.zeros(2), np.zeros(2))


def test_the_follower_turns_the_way_the_partner_pushes_and_ignores_the_boards_weight():
    # A partner turning toward +roll loads the robot's grip with -roll torque.
    assert follower_command(np.array([-3.0, 0.0, 0.0]), PARAMETERS)[0] > 0
    assert follower_command(np.array([0.0, 4.0, 0.0]), PARAMETERS)[1] < 0
    np.testing.assert_array_equal(follower_command(np.array([0.8, -0.5, 2.0]), PARAMETERS), [0.0, 0.0])
    np.testing.assert_array_equal(follower_command(np.array([-100.0, 100.0, 0.0]), PARAMETERS), [1.0, -1.0])


def test_a_push_takes_the_robots_authority_at_once_and_gives_it_back_over_the_release_time():
    push = filtered_push(0.0, np.array([20.0, 0.0, 0.0]), 0.05, PARAMETERS)
    assert authority(1.0, push, PARAMETERS) == 0.0, "the first step of a push"
    for _ in range(10):  # 0.5 s after the push ended
        push = filtered_push(push, np.zeros(3), 0.05, PARAMETERS)
    assert 0.0 <= authority(1.0, push, PARAMETERS) < 0.5
    for _ in range(90):  # 5 s after it
        push = filtered_push(push, np.zeros(3), 0.05, PARAMETERS)
    assert authority(1.0, push, PARAMETERS) == 1.0
    weight = filtered_push(0.0, np.array([0.8, 0.5, 0.0]), 0.05, PARAMETERS)
    assert authority(0.6, weight, PARAMETERS) == pytest.approx(0.6), "the board's weight is no push"


def test_parameters_out_of_range_are_refused_naming_the_parameter():
    with pytest.raises(ParameterError, match="torque_full_rate"):
        ArbitrationParameters(torque_full_rate=0.0)
    with pytest.raises(ParameterError, match="push_onset must be below push_full"):
        ArbitrationParameters(push_onset=9.0, push_full=8.0)


def grip_force_p95(env) -> float:
    env.reset(seed=0)
    forces = []
    for _ in range(60):
        env.step(np.zeros(2))
        forces.append(np.linalg.norm(env.unwrapped.physics.grip_force()))
    return float(np.percentile(forces, 95))


def test_a_partner_pushing_a_following_robot_turns_the_board_instead_of_squeezing_it():
    stiff = grip_force_p95(twin.BoardEnv("open", human=Pusher(), steps=100))
    following = ArbitratedEnv(twin.BoardEnv("open", human=Pusher(), steps=100), confidence=0.0)
    assert grip_force_p95(following) < 30.0 < stiff
    assert following.unwrapped.physics.board_angles()[0] > 0.1  # [rad] the push's roll went through


@pytest.mark.slow
def test_a_sure_robot_yields_at_once_to_a_person_turning_the_board_against_it():
    from learning.grip_bench import push_profile, robot_policy

    env = twin.load("open", seed=0, human=ScriptedHuman(lambda t: np.array(push_profile(t))), steps=160)
    sure = robot_policy(env, arbitration=True)  # confidence 1
    timestep, forces = env.reset(), []
    while not timestep.last():
        timestep = env.step(sure(timestep.observation))
        forces.append(np.linalg.norm(env.physics.grip_force()))
    assert np.percentile(forces, 95) < 30.0  # [N]; a stiff holder squeezes to some 300


def test_the_confidence_is_none_on_the_prior_and_rises_as_the_ball_dwells_where_the_posterior_peaks():
    smbi = Smbi(StateGrid.from_extent([[-0.2, 0.2], [-0.2, 0.2]], (64, 64)))
    rng = np.random.default_rng(0)

    def after(seconds: float, spread: float) -> float:  # [s] of a ball about (5, -3) cm [m]
        ball = rng.normal([0.05, -0.03], spread, size=(int(seconds / 0.05), 2))
        return goal_confidence(smbi, smbi.posterior(ball, 0.05))

    assert goal_confidence(smbi, smbi.prior()) == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < after(5.0, 0.01) < after(40.0, 0.01) < 1.0
    assert after(40.0, 0.15) < after(40.0, 0.01), "a wandering ball says less than a still one"


def test_the_posterior_variance_is_the_priors_before_any_event_and_a_cell_off_the_grid_is_refused():
    smbi = Smbi(StateGrid.from_extent([[-0.2, 0.2], [-0.2, 0.2]], (16, 16)), variance=2.0)
    assert smbi.variance(smbi.prior(), (3, 4)) == pytest.approx(2.0, rel=1e-6)
    with pytest.raises(InvalidParameterError, match=r"\(16, 16\)"):
        smbi.variance(smbi.prior(), (16, 0))


def test_arbitration_is_off_unless_asked_and_only_the_learners_get_it():
    env = twin.BoardEnv("open", human=LevelHuman(), steps=20)
    assert Learner(SessionConfig("open", "evl", 0, steps=20), env).arbiter is None
    fixed = SessionConfig("open", "fixed", 0, steps=20, arbitration="confidence")
    assert Learner(fixed, twin.BoardEnv("open", human=LevelHuman(), steps=20)).arbiter is None
    with pytest.raises(UnknownNameError, match="confidence, off"):
        SessionConfig("open", "evl", 0, arbitration="always")


def test_a_learners_authority_is_its_posteriors_confidence_after_an_episode(tmp_path):
    env = twin.BoardEnv("open", human=Pusher(steps=10), steps=40)
    learner = Learner(SessionConfig("open", "bayes", 0, steps=40, arbitration="confidence"), env)
    assert learner.arbiter.confidence == 0.0
    episode = _played(learner, tmp_path)
    learner.learn_from(episode)
    assert learner.arbiter.confidence == pytest.approx(goal_confidence(learner.evl.smbi, learner.evl.posterior))
    assert learner.arbiter.confidence > 0.0


def _played(learner: Learner, folder: Path):
    ended = []
    play_episode(learner.policy, EpisodeLog(learner.frame, folder, {}, ended.append), deterministic=True, seed=0)
    return ended[-1]


def test_arbitration_refuses_an_environment_whose_grip_the_twin_does_not_measure():
    with pytest.raises(InvalidParameterError, match="measures none"):
        ArbitratedEnv(gym.make("CartPole-v1"))


@pytest.mark.slow
def test_session_json_says_the_confidence_each_episode_was_played_with(tmp_path):
    from learning.study.session import run_session

    config = SessionConfig("open", "bayes", 0, iterations=2, steps=40, validation_steps=40, arbitration="confidence")
    run_session(config, tmp_path / "on")
    record = json.loads((tmp_path / "on" / "session.json").read_text())
    confidences = [row["confidence"] for row in record["iterations"]]
    assert confidences[0] == 0.0, "before any episode the robot follows"
    assert all(0.0 <= c <= 1.0 for c in confidences)
    assert record["validation"]["confidence"] == pytest.approx(goal_confidence_of(config, tmp_path / "on"))
    run_session(dataclasses.replace(config, arbitration="off"), tmp_path / "off")
    off = json.loads((tmp_path / "off" / "session.json").read_text())
    assert all("confidence" not in row for row in (*off["iterations"], off["validation"]))


def goal_confidence_of(config: SessionConfig, session: Path) -> float:
    """The confidence after the session's training episodes, recomputed by a new learner of
    the same configuration from the saved recordings."""
    from twin.recording import read_episode

    learner = Learner(config, twin.BoardEnv(config.board, human=LevelHuman(), steps=config.steps))
    for path in sorted((session / "recordings").glob("episode_*.npz")):
        episode = read_episode(path)
        learner.evl.update(episode["ball_position"], float(episode.meta["control_timestep"]))
    return goal_confidence(learner.evl.smbi, learner.evl.posterior)
