"""twin bench's grip figures: the squeeze a partner's push makes, arbitration off and on."""

from __future__ import annotations

import numpy as np
import pytest

from cli.bench import parts
from learning.grip_bench import PUSH_COMMAND, pushing_person_p95, push_profile, subject_p95


def test_the_push_profile_pushes_three_seconds_then_rests_two_again_and_again():
    assert push_profile(0.0) == PUSH_COMMAND and push_profile(2.9) == PUSH_COMMAND
    assert push_profile(3.1) == (0.0, 0.0) and push_profile(4.9) == (0.0, 0.0)
    assert push_profile(5.1) == PUSH_COMMAND


def test_twin_bench_has_the_grip_part():
    assert "grip_bench" in parts()


@pytest.mark.slow
def test_a_sure_robot_that_arbitrates_squeezes_a_simulated_subject_less_than_one_that_only_leads():
    off, on = subject_p95(False, steps=200), subject_p95(True, steps=200)
    assert np.isfinite(off) and np.isfinite(on)
    assert on < off


@pytest.mark.slow
def test_a_person_pushing_over_udp_makes_a_grip_force_figure():
    assert pushing_person_p95(False, seconds=1.0) > 0.0
