"""Speed of the control loop: ``realtime_factor`` and ``overhead_vs_physics``.

Both come from one run on one core: the full loop (physics, mink IK, the level-holding
human, a random robot policy) for one episode, then the same number of physics steps
alone from the same start state.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from typing import Iterator, Sequence

import numpy as np

from twin.env import physics_steps_per_control_step
from twin.observers import StepObserver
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


@dataclasses.dataclass
class LoopRun:
    """One timed run of the full loop and the commands it sent to the physics.

    Attributes:
        seconds: Wall time of the loop [s].
        start: The physics state the loop started from.
        ctrl: Actuator commands after each control step, shape (steps, nu).
        mocap: The hand's pose (position [m], quaternion) after each step, shape (steps, 7).
    """

    seconds: float
    start: np.ndarray
    ctrl: np.ndarray
    mocap: np.ndarray


def time_loop(env, policy, steps: int, observers: Sequence[StepObserver] = ()) -> LoopRun:
    """Runs ``steps`` control steps of ``env`` under ``policy`` from a reset, timed.

    ``observers`` (e.g. a :class:`twin.viewer.MeshcatViewer`) see the reset and every step,
    inside the timing.
    """
    physics = env.physics
    d = physics.data.ptr
    ctrl = np.empty((steps, physics.model.nu))
    mocap = np.empty((steps, 7))
    ts = env.reset()
    for observer in observers:
        observer.on_reset(physics)
    start = physics.get_state()
    t0 = time.perf_counter()
    for k in range(steps):
        ts = env.step(policy(ts.observation))
        for observer in observers:
            observer.on_step(physics)
        ctrl[k] = d.ctrl
        mocap[k, :3] = d.mocap_pos[0]
        mocap[k, 3:] = d.mocap_quat[0]
        if ts.last():
            ts = env.reset()
    return LoopRun(time.perf_counter() - t0, start, ctrl, mocap)


def time_physics(env, run: LoopRun) -> float:
    """Replays ``run``'s commands on ``env``'s physics alone from its start state; wall time [s]."""
    physics = env.physics
    n_sub = physics_steps_per_control_step(env)
    d = physics.data.ptr
    with physics.reset_context():
        physics.set_state(run.start)
    t0 = time.perf_counter()
    for ctrl, mocap in zip(run.ctrl, run.mocap):
        d.ctrl[:] = ctrl
        d.mocap_pos[0] = mocap[:3]
        d.mocap_quat[0] = mocap[3:]
        physics.step(n_sub)
    return time.perf_counter() - t0


def bench_loop(board: str = "open", steps: int = 800, repeats: int = 5) -> dict[str, float]:
    """Times ``repeats`` pairs of (full loop, the same physics steps alone).

    The physics-alone run replays the actuator and hand commands the loop sent, from the
    loop's start state, so both runs step the same motion. Each pair runs back to back, so
    its ratio sees one machine state (this machine's speed drifts by tens of percent
    within a minute); the figures are medians over the pairs.
    """
    import twin

    env = twin.load(board, seed=0)
    loop_times, ratios = [], []
    with one_core():
        for r in range(repeats):
            run = time_loop(env, random_policy(r), steps)
            ratios.append(run.seconds / time_physics(env, run))
            loop_times.append(run.seconds)
    sim_seconds = steps * env.control_timestep()
    return {
        "realtime_factor": sim_seconds / float(np.median(loop_times)),
        "overhead_vs_physics": float(np.median(ratios)),
    }
