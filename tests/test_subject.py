"""The simulated subject: a general goal it specifies while cooperating, like a person would.

Partners used here (robot policies): ``level`` holds the board level (passive),
``mirror`` copies the subject's last command (helpful: the board goes where the subject's
hand goes), and :func:`twin.policies.hold_ball_at` steers the ball to one place of its own
choosing.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import twin
from cli.main import main
from control.belief import BeliefParameters, GoalBelief
from control.errors import InputError
from control.goal import BoardSides, GoalRegion
from control.subject import ACCEPT_COMFORT, STOP_AFTER, SimulatedHuman
from learning.study.metrics import goal_specificity
from twin.humans import make_human, make_subject, population
from twin.policies import hold_ball_at, level_command
from twin.scene import load_model

DT = 0.05
pytestmark = pytest.mark.timeout(120)


PARTNERS = {
    "level": lambda: level_command,
    "mirror": lambda: lambda observation: np.asarray(observation["human_action"]),
}


@dataclasses.dataclass(frozen=True)
class EpisodeLog:
    ball: np.ndarray  # (N, 2) [m]
    action: np.ndarray  # (N, 2) the subject's commands
    correcting: np.ndarray  # (N, 2) bool
    fell: bool
    stopped: bool
    intended_goal: np.ndarray
    goal_spread: float


@functools.lru_cache(maxsize=None)
def session(
    board: str, partner: str | tuple[float, float], index: int = 0, episodes: int = 1, steps: int = 400
) -> tuple[SimulatedHuman, tuple[EpisodeLog, ...]]:
    """One session of subject ``index`` with ``partner``; shared by the tests that read it."""
    subject = make_subject(index, board, seed=0)
    policy = hold_ball_at(partner) if isinstance(partner, tuple) else PARTNERS[partner]()
    env = twin.load(board, seed=0, human=subject, steps=steps)
    logs = []
    for _ in range(episodes):
        ts = env.reset()
        ball, action, correcting = [], [], []
        while not ts.last():
            ts = env.step(policy(ts.observation))
            ball.append(ts.observation["ball_position"].copy())
            action.append(subject.action.copy())
            correcting.append(subject.correcting.copy())
        logs.append(
            EpisodeLog(
                np.array(ball), np.array(action), np.array(correcting), bool(env.task.fell),
                subject.wants_to_stop, subject.intended_goal, subject.goal_spread,
            )
        )
    return subject, tuple(logs)


def first_step_in_region(subject: SimulatedHuman, ball: np.ndarray) -> int | None:
    inside = subject.region.contains(ball)
    return int(np.argmax(inside)) if inside.any() else None


# -- the general goal ------------------------------------------------------------------


def test_the_open_board_has_open_edges_at_plus_x_and_plus_y_and_the_walled_board_none():
    walled = BoardSides.from_info(load_model("walled")[1])
    open_ = BoardSides.from_info(load_model("open")[1])
    assert not walled.has_open_edge
    assert open_.open_upper.tolist() == [True, True] and open_.open_lower.tolist() == [False, False]


def test_the_general_goal_lies_away_from_the_start_along_the_long_axis_or_in_the_walled_corner():
    walled = GoalRegion.for_board(load_model("walled")[1])
    np.testing.assert_allclose(walled.upper, [0.12 - 0.15, 0.17])
    np.testing.assert_allclose(walled.lower, [-0.27, -0.17])
    corner = GoalRegion.for_board(load_model("open")[1])
    np.testing.assert_allclose(corner.upper, [-0.03, -0.03])
    np.testing.assert_allclose(corner.lower, [-0.22, -0.22])


def test_comfort_is_low_at_walls_and_outside_the_region_and_high_inside():
    subject = make_subject(0, "open")
    comfort = subject.comfort
    assert comfort(np.array([-0.219, -0.12])) < 0.1  # touching the -x wall
    assert comfort(np.array([0.1, 0.1])) < 0.01  # outside the corner region
    assert comfort(subject.comfort.preferred) > 0.8


def test_a_good_place_visited_long_ago_stays_the_best_while_the_ball_is_kept_at_a_poor_one():
    region = GoalRegion(np.array([-0.2, -0.2]), np.array([0.2, 0.2]))
    belief = GoalBelief(region, np.array([[-0.2, 0.2], [-0.2, 0.2]]), BeliefParameters())
    good, other = np.array([-0.1, -0.1]), np.array([0.1, 0.1])
    for _ in range(200):
        belief.observe(good, 0.95, DT)
    i = int(np.argmin(np.linalg.norm(belief.cells - good, axis=1)))
    kept = belief.value[i], belief.experience[i]
    for _ in range(2000):
        belief.observe(other, 0.4, DT)
    assert (belief.value[i], belief.experience[i]) == kept
    assert belief.scores()[i] == belief.scores().max()  # still the best place it knows


# -- acting like a person ------------------------------------------------------------


def quiet(subject: SimulatedHuman) -> SimulatedHuman:
    """The same subject without motor noise, for step-by-step checks."""
    traits = dataclasses.replace(subject.traits, noise_std=0.0)
    return SimulatedHuman(subject.info, traits, subject.entropy)


def observation(p, v=(0.0, 0.0), angles=(0.0, 0.0)) -> dict[str, np.ndarray]:
    return {
        "ball_position": np.array(p, dtype=float), "ball_velocity": np.array(v, dtype=float),
        "board_angles": np.array(angles, dtype=float), "human_action": np.zeros(2),
        "grip_force": np.zeros(3),
    }


def test_a_subject_reacts_to_what_it_saw_one_reaction_delay_ago():
    still, moved = observation((-0.1, -0.1)), observation((-0.1, -0.1), v=(0.1, 0.0))
    a, b = quiet(make_subject(2, "open")), quiet(make_subject(2, "open"))
    delay = a.delay_steps
    assert 2 <= delay <= 6  # 100-300 ms
    for _ in range(10):
        np.testing.assert_array_equal(a.act(still), b.act(still))
    for k in range(delay + 1):
        same = np.array_equal(a.act(still), b.act(moved))
        assert same == (k < delay), k


def test_a_ball_racing_for_an_open_edge_gets_a_correction_at_full_effort_sooner_than_a_reaction():
    subject = quiet(make_subject(0, "open"))
    assert subject.reflex_steps < subject.delay_steps
    for _ in range(10):
        subject.act(observation((0.12, -0.1)))
    racing = observation((0.12, -0.1), v=(0.3, 0.0))  # 0.13 m from the open +x edge
    commands, alarms = [], []
    for _ in range(subject.delay_steps):
        commands.append(subject.act(racing))
        alarms.append(subject.correcting[0])
    assert alarms.index(True) == subject.reflex_steps
    assert commands[subject.reflex_steps][1] == -1.0  # pitch down hard: back toward -x


def test_the_subject_feels_its_hand_exactly_where_the_task_has_put_it():
    subject = make_subject(0, "open")
    env = twin.load("open", seed=0, human=subject, steps=40)
    ts = env.reset()
    while not ts.last():
        ts = env.step(level_command(ts.observation))
        np.testing.assert_allclose(subject.hand, env.task.human_target, atol=1e-12)
    # It did move: about 0.75 deg in these 2 s, as the board follows its hand closely.
    assert np.abs(subject.hand).max() > np.deg2rad(0.5)


@pytest.mark.slow
def test_commands_saturate_at_the_subjects_effort_limit_except_in_a_fast_correction():
    subject, logs = session("walled", "mirror", index=0)
    log = logs[0]
    fast = log.correcting[:, ::-1]  # per (roll, pitch)
    assert np.all(np.abs(log.action[~fast]) <= subject.traits.effort_limit + 1e-12)
    assert np.all(np.abs(log.action) <= 1.0)


@pytest.mark.slow
def test_a_partner_who_holds_the_ball_at_the_start_makes_subjects_yield_and_a_helpful_one_does_not():
    # The paper's fixed partner keeps the ball at its start, outside every subject's region.
    start = tuple(load_model("open")[1].p_board_ball_start[:2])
    opposed = [session("open", start, index=i, steps=300)[0].yields for i in range(4)]
    helped = [session("open", "mirror", index=i, steps=200)[0].yields for i in range(3)]
    assert sum(y > 0 for y in opposed) >= 3, opposed
    assert helped == [0, 0, 0]


# -- reaching, specifying, adapting, stopping ----------------------------------------


@pytest.mark.parametrize("board", ["walled", "open"])
@pytest.mark.slow
def test_against_a_level_holding_partner_the_subject_still_brings_the_ball_into_its_region(board):
    subject, (log,) = session(board, "level", index=0)
    assert not log.fell
    assert first_step_in_region(subject, log.ball) is not None


# A known defect of the candidate-place subjects, kept visible rather than re-targeted: with a
# helpful partner subject 0 on the open board, turning to another candidate place mid-episode,
# overshoots it and the region's edge by up to 5 cm; with a level partner U over a session falls
# to 0.82 of its start, not below 0.75 (docs/subject.md, "Not yet mended"). strict: the day the
# steering is mended, these pass and the marks must go.
OVERSHOOT = pytest.mark.xfail(strict=True, reason="candidate-place subjects overshoot between places (docs/subject.md)")


@pytest.mark.parametrize("board", ["walled", pytest.param("open", marks=OVERSHOOT)])
def test_with_a_helpful_partner_every_subject_reaches_its_region_within_5_s_and_stays(board):
    for index in range(3):
        subject, (log,) = session(board, "mirror", index=index, steps=200)
        assert not log.fell
        assert first_step_in_region(subject, log.ball) <= 100, index
        assert subject.region.contains(log.ball[100:]).mean() >= 0.9, index


@pytest.mark.parametrize("board", [pytest.param("walled", marks=OVERSHOOT), pytest.param("open", marks=OVERSHOOT)])
@pytest.mark.slow
def test_with_a_level_holding_partner_the_goal_specificity_u_shrinks_over_a_session(board):
    _, logs = session(board, "level", index=0, episodes=8)
    u = [goal_specificity(log.ball) for log in logs]
    spread = [log.goal_spread for log in logs]
    assert np.mean(u[-2:]) < 0.75 * np.mean(u[:2]), u
    assert spread[-1] < 0.5 * spread[0], spread
    assert all(later <= earlier + 1e-9 for earlier, later in zip(spread, spread[1:])), spread


@pytest.mark.slow
def test_with_a_helpful_partner_on_the_walled_board_subjects_specify_their_goal_and_stop():
    ratios = []
    for index in range(3):
        subject, logs = session("walled", "mirror", index=index, episodes=6)
        u = [goal_specificity(log.ball) for log in logs]
        ratios.append(np.mean(u[-2:]) / np.mean(u[:2]))
        assert ratios[-1] < 1.0, (index, u)
        assert logs[-1].goal_spread < 0.5 * logs[0].goal_spread, index
        assert not logs[0].stopped and logs[-1].stopped, index
        for log in logs:
            if log.stopped:
                assert len(log.ball) * DT >= STOP_AFTER
                dwell = log.ball[-round(subject.traits.stop_dwell / DT):]
                assert subject.comfort(dwell.mean(axis=0)) >= ACCEPT_COMFORT
    assert np.median(ratios) < 0.6, ratios


@pytest.mark.slow
def test_the_memory_lasts_across_the_episodes_of_a_session_and_a_new_subject_starts_general():
    subject, logs = session("open", "level", index=0, episodes=8)
    assert subject.belief.total_experience == pytest.approx(DT * sum(len(log.ball) for log in logs))
    fresh = make_subject(0, "open")
    assert fresh.goal_spread > 2.0 * subject.goal_spread
    np.testing.assert_allclose(fresh.intended_goal, fresh.region.centre, atol=0.005)


@pytest.mark.slow
def test_two_partners_who_hold_the_ball_at_different_acceptable_places_leave_different_goals():
    subject = make_subject(0, "open")
    cells = subject.belief.cells[subject.comfort(subject.belief.cells) >= ACCEPT_COMFORT]
    # Two acceptable places far apart: the most -x and the most -y corner of that set.
    a = tuple(cells[np.argmin(cells[:, 0] - cells[:, 1])])
    b = tuple(cells[np.argmin(cells[:, 1] - cells[:, 0])])
    assert np.linalg.norm(np.subtract(a, b)) > 0.1
    goal_a = session("open", a, index=0, episodes=4)[1][-1].intended_goal
    goal_b = session("open", b, index=0, episodes=4)[1][-1].intended_goal
    assert np.linalg.norm(goal_a - goal_b) > 0.05
    assert np.linalg.norm(goal_a - a) < np.linalg.norm(goal_a - b)
    assert np.linalg.norm(goal_b - b) < np.linalg.norm(goal_b - a)


# -- identity ------------------------------------------------------------------------


def test_a_population_holds_distinct_subjects_each_reproducible_from_its_seed():
    subjects = population(3, seed=0, board="open")
    delays = {s.traits.reaction_delay for s in subjects}
    assert len(delays) == 3
    again = population(3, seed=0, board="open")
    assert [s.traits.reaction_delay for s in again] == [s.traits.reaction_delay for s in subjects]
    assert population(1, seed=1, board="open")[0].traits.reaction_delay not in delays

    def actions(subject: SimulatedHuman) -> np.ndarray:
        env = twin.load("open", seed=0, human=subject, steps=60)
        ts, out = env.reset(), []
        while not ts.last():
            ts = env.step(level_command(ts.observation))
            out.append(subject.action.copy())
        return np.array(out)

    np.testing.assert_array_equal(actions(make_subject(1, "open")), actions(make_subject(1, "open")))
    assert not np.allclose(actions(make_subject(1, "open")), actions(make_subject(2, "open")))


def test_make_human_gives_subject_number_seed_on_the_board_it_is_given():
    human = make_human("subject", 3, "walled")
    assert isinstance(human, SimulatedHuman) and human.info.name == "walled"
    assert human.traits == make_subject(3, "walled").traits != make_subject(4, "walled").traits
    with pytest.raises(InputError, match="needs the board"):
        make_human("subject", 3)


def test_twin_run_puts_the_simulated_subject_on_the_human_edge_by_default(capsys):
    assert main(["run", "--board", "walled", "--steps", "20", "--seed", "1"]) == 0
    assert "episode 0: 20 steps" in capsys.readouterr().out
