"""Speed of the control loop: ``realtime_factor`` and ``overhead_vs_physics``.

Both come from one run on one core: the full loop (physics, mink IK, the level-holding
human, a random robot policy) for one episode, then the same number of physics steps
alone from the same start state.
"""

from __future__ import annotations

import contextlib
import os
import time
from typing import Iterator

import numpy as np

from twin.policies import random_policy


@contextlib.contextmanager
def one_core() -> Iterator[None]:
    """Pins this process to one core for the duration (where the OS allows it)."""
    if not hasattr(os, "sched_getaffinity"):
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(before)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def bench_loop(board: str = "open", steps: int = 800, repeats: int = 3) -> dict[str, float]:
    import twin

    env = twin.load(board, seed=0)
    n_sub = int(round(env.control_timestep() / env.physics.model.opt.timestep))
    loop_times, physics_times = [], []
    with one_core():
        for r in range(repeats):
            policy = random_policy(r)
            ts = env.reset()
            done = 0
            t0 = time.perf_counter()
            while done < steps:
                ts = env.step(policy(ts.observation))
                done += 1
                if ts.last():
                    ts = env.reset()
            loop_times.append(time.perf_counter() - t0)

            env.reset()
            physics = env.physics
            t0 = time.perf_counter()
            for _ in range(steps):
                physics.step(n_sub)
            physics_times.append(time.perf_counter() - t0)
    loop = float(np.median(loop_times))
    phys = float(np.median(physics_times))
    sim_seconds = steps * env.control_timestep()
    return {
        "realtime_factor": sim_seconds / loop,
        "overhead_vs_physics": loop / phys,
    }
