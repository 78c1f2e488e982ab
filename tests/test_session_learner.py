"""The learner only learns, the session folder only writes, and a study's sessions come
from one template."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from learning.agent.goal_frame import climbed_peak, map_peak
from learning.agent.ppo import PPOConfig
from learning.study.config import SessionConfig, StudySchedule
from learning.study.experiment import ExperimentConfig
from learning.study.learner import Learner
from learning.study.session import EpisodeLog, play_episode
from learning.study.session_folder import SessionFolder
from twin.gym_env import BoardEnv
from twin.humans import make_subject
from twin.recording import read_episode

TINY = PPOConfig(n_steps=64, batch_size=32)


def files_under(path):
    return sorted(p.relative_to(path) for p in path.rglob("*"))


@pytest.mark.timeout(120)
def test_a_learner_learns_from_an_episode_in_memory_and_writes_nothing(tmp_path, monkeypatch):
    config = SessionConfig("open", "evl", 0, steps=60, ppo=TINY)
    episodes = []
    log_dir = tmp_path / "log"
    learner = Learner(
        config, BoardEnv("open", human=make_subject(0, "open", 0), steps=60),
        record=lambda env: EpisodeLog(env, log_dir, {}, episodes.append),
    )  # fmt: skip
    monkeypatch.chdir(tmp_path)
    before = files_under(tmp_path)
    play_episode(learner.policy, learner.env, deterministic=False, seed=0)
    written = files_under(tmp_path)
    assert written == sorted([*before, log_dir.relative_to(tmp_path) / "episode_0000.npz"])  # the recording alone
    goal, reward = learner.goal.copy(), learner.reward
    new = learner.learn_from(episodes[0])
    assert new is not None and new.episodes == 1
    assert learner.reward is not reward and not np.array_equal(learner.goal, goal)
    assert files_under(tmp_path) == written, "the learner wrote nothing"


@pytest.mark.timeout(120)
def test_a_learner_with_a_goal_step_climbs_the_new_map_by_that_step_where_the_default_jumps_to_its_peak(tmp_path):
    episodes = []

    def learner(**options) -> Learner:
        config = SessionConfig("open", "bayes", 0, steps=60, ppo=TINY, **options)
        env = BoardEnv("open", human=make_subject(0, "open", 0), steps=60)
        return Learner(config, env, record=lambda env: EpisodeLog(env, tmp_path / "log", {}, episodes.append))

    jumping, climbing = learner(), learner(goal_step=0.01)
    play_episode(jumping.policy, jumping.env, deterministic=False, seed=0)
    start = climbing.goal.copy()
    new = jumping.learn_from(episodes[0])
    climbing.learn_from(episodes[0])
    np.testing.assert_array_equal(jumping.goal, map_peak(new))
    np.testing.assert_array_equal(climbing.goal, climbed_peak(new.grid, new.values, start, 0.01))
    assert np.hypot(*(climbing.goal - start)) <= 0.01 < np.hypot(*(jumping.goal - start))


@pytest.mark.timeout(120)
def test_a_learner_climbing_from_the_ball_starts_where_the_partner_left_it(tmp_path):
    episodes = []
    config = SessionConfig("open", "bayes", 0, steps=60, ppo=TINY, goal_step=0.01, climb_from="ball")
    env = BoardEnv("open", human=make_subject(0, "open", 0), steps=60)
    learner = Learner(config, env, record=lambda env: EpisodeLog(env, tmp_path / "log", {}, episodes.append))
    play_episode(learner.policy, learner.env, deterministic=False, seed=0)
    new = learner.learn_from(episodes[0])
    left = episodes[0]["ball_position"][:, :2].mean(axis=0)
    np.testing.assert_array_equal(learner.goal, climbed_peak(new.grid, new.values, left, 0.01))
    assert np.hypot(*(learner.goal - left)) <= 0.01


@pytest.mark.timeout(120)
def test_the_episode_handed_over_is_the_recording_as_read_back(tmp_path):
    env = BoardEnv("walled", human=make_subject(1, "walled", 0), steps=40)
    handed = []
    log = EpisodeLog(env, tmp_path, {"seed": 0}, handed.append)
    learner = Learner(SessionConfig("walled", "fixed", 1, steps=40), env)
    play_episode(learner.policy, log, deterministic=True, seed=0)
    [episode] = handed
    read = read_episode(episode.path)
    assert sorted(episode.arrays) == sorted(read.arrays)
    assert all(np.array_equal(episode[name], read[name]) for name in read.arrays)  # serialised, not recomputed
    assert {k: read.meta[k] for k in episode.meta} == episode.meta


def test_a_session_folder_names_the_files_of_one_session(tmp_path):
    folder = SessionFolder(tmp_path / "s")
    assert folder.map_path(3).name == "map_0003.npz" and folder.recordings.name == "recordings"
    path = folder.write_progress({"iterations": []})
    assert folder.read_progress() == {"iterations": []} and path.name == "progress.json"


def test_a_study_schedule_has_the_session_s_defaults_written_once():
    schedule, session = StudySchedule(), SessionConfig("open", "evl", 0)
    for field in dataclasses.fields(StudySchedule):
        assert getattr(schedule, field.name) == getattr(session, field.name), field.name


def test_a_study_s_sessions_differ_from_their_board_and_method_s_template_in_the_subject_alone():
    config = ExperimentConfig(boards=("walled",), methods=("evl", "fixed"), subjects=3, iterations=4, memory=7)
    sessions = config.sessions()
    assert [(s.method, s.subject) for s in sessions] == [(m, k) for m in ("evl", "fixed") for k in range(3)]
    for s in sessions:
        assert s == dataclasses.replace(config.template("walled", s.method), subject=s.subject)
        assert (s.iterations, s.memory) == (4, 7)
