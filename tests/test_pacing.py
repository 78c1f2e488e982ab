"""The one pacer of every wall-clock loop, driven by a fake clock: no test sleeps."""

from __future__ import annotations

import numpy as np
import pytest

from robots.mico.errors import ConfigError
from robots.pacing import FakeClock, Pacer


def test_ticks_are_due_a_whole_number_of_periods_after_the_start_so_work_does_not_drift():
    clock = FakeClock(100.0)
    pacer = Pacer(0.02, clock)
    for _ in range(25):
        clock.advance(0.005)  # the step's own work
        pacer.wait()
    assert clock.now() == pytest.approx(100.5)
    assert pacer.steps == 25 and pacer.overruns == 0
    assert np.allclose(clock.slept, 0.015)
    assert pacer.mean_rate_hz() == pytest.approx(50.0)


def test_a_tick_more_than_a_period_late_is_an_overrun_and_the_missed_ticks_are_dropped():
    clock = FakeClock()
    pacer = Pacer(0.02, clock)
    pacer.wait()
    clock.advance(0.1)  # a step five periods long
    late = pacer.wait()
    assert late == pytest.approx(0.08) and pacer.overruns == 1
    t = clock.now()
    pacer.wait()
    assert clock.now() - t == pytest.approx(0.02)  # one period, no burst to catch up


def test_a_tick_less_than_a_period_late_is_made_up_by_the_next_ones():
    clock = FakeClock()
    pacer = Pacer(0.02, clock)
    clock.advance(0.03)  # 10 ms late at the first tick
    pacer.wait()
    pacer.wait()
    assert pacer.overruns == 0 and clock.now() == pytest.approx(0.04)


def test_a_polling_loop_ticks_when_due_without_sleeping():
    clock = FakeClock()
    pacer = Pacer(0.01, clock)
    done = 0
    for _ in range(100):
        clock.advance(0.001)
        if clock.now() >= pacer.next_due - 1e-12:
            pacer.tick()
            done += 1
    assert done == 10 and clock.slept == []


def test_the_pacer_is_a_step_observer_that_restarts_its_schedule_on_reset():
    clock = FakeClock()
    pacer = Pacer(0.05, clock)
    pacer.on_step(None)
    clock.advance(3.0)
    pacer.on_reset(None)
    pacer.on_step(None)
    assert pacer.steps == 1 and pacer.overruns == 0 and clock.now() == pytest.approx(3.1)


@pytest.mark.parametrize("period", [0, -0.1, float("nan"), float("inf")])
def test_a_period_that_is_not_a_finite_positive_number_is_refused(period):
    with pytest.raises(ConfigError, match="finite number > 0"):
        Pacer(period)
