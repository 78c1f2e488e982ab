"""``evl_update_ms``: the time of one EVL reward update, for ``twin bench``.

The workload is the paper's simulation setting (Table I): an 800-step episode at a
0.05 s sample time, learned together with a memory of 50 earlier episodes, on a 64 x 64
grid. The trajectories are synthetic: a ball pulled toward targets scattered around a
goal, with noise. The timing does not depend on the board's size, so the bench uses a
synthetic 0.5 m square board; the memory is filled before timing, so every timed update
is a steady-state one (warm-started, one episode in and one out).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from control.board import CONTROL_TIMESTEP
from learning.evl import EvlModel
from learning.grid import StateGrid
from twin.task import EPISODE_STEPS


def synthetic_episode(
    random: np.random.Generator,
    goal: tuple[float, float],
    steps: int = EPISODE_STEPS,
    dt: float = CONTROL_TIMESTEP,
    spread: float = 0.05,
    half_size: float = 0.25,
) -> np.ndarray:
    """A ball trajectory that wanders between targets around ``goal``; (steps, 2) [m].

    Args:
        random: Source of randomness.
        goal: Centre of the targets (x, y) [m].
        steps: Number of states.
        dt: Sample time [s].
        spread: Standard deviation of the targets around the goal [m].
        half_size: Half the side of the square board the ball is kept on [m].
    """
    state = np.zeros(2)
    velocity = np.zeros(2)
    target = np.asarray(goal, dtype=float)
    out = np.empty((steps, 2))
    for t in range(steps):
        if t % 100 == 0:
            target = np.asarray(goal) + spread * random.standard_normal(2)
        pull = -3.0 * (state - target) - 2.0 * velocity
        velocity += dt * pull + 0.02 * random.standard_normal(2)
        state = np.clip(state + dt * velocity, -half_size, half_size)
        out[t] = state
    return out


def bench_evl(
    shape: tuple[int, int] = (64, 64),
    steps: int = EPISODE_STEPS,
    memory: int = 50,
    repetitions: int = 20,
    dt: float = CONTROL_TIMESTEP,
) -> dict[str, float]:
    """Median time of one steady-state EVL update [ms], as ``{"evl_update_ms": ...}``."""
    random = np.random.default_rng(0)
    grid = StateGrid((-0.25, 0.25), (-0.25, 0.25), shape)
    model = EvlModel(grid, method="evl", memory=memory)
    goal = (-0.1, 0.08)
    episodes = [synthetic_episode(random, goal, steps, dt) for _ in range(memory + repetitions)]
    for trajectory in episodes[:memory]:
        model.update(trajectory, dt)
    times = []
    for trajectory in episodes[memory:]:
        start = time.perf_counter()
        model.update(trajectory, dt)
        times.append(time.perf_counter() - start)
    return {"evl_update_ms": 1e3 * statistics.median(times)}
