"""The loop benchmark compares the full loop with the very physics steps it made."""

from __future__ import annotations

import numpy as np

import twin
from twin.bench.loop import bench_loop, time_loop, time_physics
from twin.policies import random_policy


def test_the_physics_alone_run_replays_the_loops_motion_to_the_same_state():
    env = twin.load("open", seed=0)
    run = time_loop(env, random_policy(0), steps=40)
    after_loop = env.physics.get_state().copy()
    time_physics(env, run)
    np.testing.assert_array_equal(env.physics.get_state(), after_loop)
    # The loop moved the board: the replay is of motion, not of a board at rest.
    assert np.ptp(run.ctrl, axis=0).max() > 1e-3


def test_the_loop_benchmark_reports_both_figures_as_positive_numbers():
    figures = bench_loop(steps=20, repeats=2)
    assert set(figures) == {"realtime_factor", "overhead_vs_physics"}
    assert all(isinstance(v, float) and np.isfinite(v) and v > 0 for v in figures.values())
