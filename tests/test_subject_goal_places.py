"""The simulated subject's general goal as the paper's people show it: two or three
candidate places, episodes spent trying or retreating to one it does not aim at, a place
left and chosen again later, and yields that do not last.

Partners here never learn: ``mirror`` copies the subject's last command (helpful),
``level`` holds the board level, :func:`twin.policies.hold_ball_at` keeps the ball at one place.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import twin
from control.dwell import PLACE_RADIUS, dwell_peak, dwell_place, recalls
from control.goal import CANDIDATE_SEPARATION, PREFERENCE_FLOOR
from control.subject import SimulatedHuman
from twin.humans import make_subject, population
from twin.policies import hold_ball_at, level_command

pytestmark = pytest.mark.timeout(180)


def mirror(observation) -> np.ndarray:
    return np.asarray(observation["human_action"])


def with_traits(subject: SimulatedHuman, **changes) -> SimulatedHuman:
    return SimulatedHuman(subject.info, dataclasses.replace(subject.traits, **changes), subject.entropy)


def episode(env, subject: SimulatedHuman, policy) -> tuple[np.ndarray, float]:
    """One episode: the ball's trajectory (N, 2) [m] and the subject's effort (Eq. 15)."""
    ts, ball, effort = env.reset(), [], 0.0
    while not ts.last():
        ts = env.step(policy(ts.observation))
        ball.append(ts.observation["ball_position"].copy())
        effort += float(np.abs(subject.action).sum())
    return np.array(ball), effort


def test_every_subject_has_two_or_three_candidate_places_apart_inside_its_region():
    for board in ("walled", "open"):
        for subject in population(15, seed=0, board=board):
            places = subject.places
            assert len(places) in (2, 3)
            assert np.all(subject.region.contains(places))
            for a, b in itertools.combinations(places, 2):
                assert np.hypot(*(a - b)) >= CANDIDATE_SEPARATION
    counts = {len(s.places) for s in population(15, seed=0, board="walled")}
    assert counts == {2, 3}


def test_the_favourite_place_appeals_most_and_a_rival_by_its_appeal():
    subject = make_subject(0, "walled")
    comfort = subject.comfort
    favourite, rival = subject.places[0], subject.places[1]
    # Comfort without the region and the walls: the preference alone.
    preference = lambda p: comfort(p) / (comfort.region.membership(p) * comfort.safety(p))  # noqa: E731
    assert preference(favourite) == pytest.approx(1.0, abs=0.02)
    expected = PREFERENCE_FLOOR + (1 - PREFERENCE_FLOOR) * subject.traits.rival_appeal
    assert preference(rival) == pytest.approx(expected, abs=0.02)


@pytest.mark.slow
def test_a_subject_that_tries_a_place_spends_the_trial_there_and_one_that_never_tries_does_not():
    trying = with_traits(make_subject(1, "walled"), trial_share=1.0, trial_time=30.0)
    env = twin.load("walled", seed=0, human=trying, steps=800)
    before = len(trying.detours)  # loading the twin resets the subject once already
    ball, _ = episode(env, trying, mirror)
    (_, reason, place), = trying.detours[before:]
    assert reason == "trial"
    assert any(np.allclose(place, p) for p in trying.places)
    assert np.hypot(*(dwell_peak(ball) - place)) < PLACE_RADIUS
    never = with_traits(make_subject(1, "walled"), trial_share=0.0, retreat_share=0.0)
    env = twin.load("walled", seed=0, human=never, steps=800)
    episode(env, never, mirror)
    assert never.detours == []


@pytest.mark.slow
def test_a_scare_at_a_wall_sends_the_subject_to_its_safest_unaimed_place_for_its_retreat_time():
    subject = with_traits(make_subject(2, "walled"), trial_share=0.0, retreat_share=1.0, retreat_time=20.0)
    env = twin.load("walled", seed=0, human=subject, steps=300)
    # A partner that tilts the board toward the -x wall at its full rate throws the ball
    # at that wall and scares the subject.
    ts = env.reset()
    thrower = lambda observation: np.array([0.0, -1.0])  # noqa: E731
    while not ts.last():
        ts = env.step(thrower(ts.observation))
    (_, reason, place), = subject.detours
    assert reason == "retreat"
    unaimed = [p for p in subject.places if np.hypot(*(p - subject.belief.mean())) > 0.05]
    assert any(np.allclose(place, p) for p in subject.places)
    assert subject.comfort.safety(place) == pytest.approx(max(subject.comfort.safety(np.array(unaimed))), rel=0.5)
    assert np.allclose(subject.target, place)  # 20 s not yet over within the 15 s episode
    calm = with_traits(make_subject(2, "walled"), trial_share=0.0, retreat_share=0.0)
    env = twin.load("walled", seed=0, human=calm, steps=300)
    ts = env.reset()
    while not ts.last():
        ts = env.step(thrower(ts.observation))
    assert calm.detours == []


def test_recall_is_a_place_then_another_then_the_first_again():
    assert recalls([0, 1, 0])
    assert recalls([0, None, 1, 1, None, 0])
    assert not recalls([0, 0, 1, 1])
    assert not recalls([0, None, 0])
    assert dwell_place(np.array([0.0, 0.0]), np.array([[0.1, 0.0], [0.03, 0.0]])) == 1
    assert dwell_place(np.array([0.0, 0.0]), np.array([[0.1, 0.0]])) is None


@pytest.mark.slow
def test_a_place_left_for_a_trial_is_chosen_again_after_it():
    subject = with_traits(make_subject(1, "walled"), trial_share=0.0, retreat_share=0.0)
    env = twin.load("walled", seed=0, human=subject, steps=800)
    places = []
    for trial in (False, True, False):
        subject.traits = dataclasses.replace(subject.traits, trial_share=float(trial), trial_time=30.0)
        ball, _ = episode(env, subject, mirror)
        places.append(dwell_place(dwell_peak(ball), subject.places))
    assert places[0] is not None and places[1] not in (None, places[0])
    assert recalls(places)


@pytest.mark.slow
def test_a_subject_held_where_it_does_not_want_the_ball_pushes_again_after_yielding_and_pays_in_effort():
    subject = make_subject(0, "open")
    start = subject.info.p_board_ball_start[:2]
    env = twin.load("open", seed=0, human=subject, steps=800)
    _, effort = episode(env, subject, hold_ball_at(start))
    # Every yield but perhaps one still on at the end is followed by a new push.
    assert subject.yields >= 1 and subject.reasserts >= subject.yields - 1
    assert subject.reasserts >= 1
    level = make_subject(0, "open")
    env = twin.load("open", seed=0, human=level, steps=800)
    _, effort_level = episode(env, level, level_command)
    assert effort > effort_level
