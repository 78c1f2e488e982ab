"""Speed figures of the learning package, for ``twin bench``.

``evl_update_ms``, the time of one EVL reward update: the workload is the paper's simulation setting (Table I): an 800-step episode at a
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
import torch

from control.board import CONTROL_TIMESTEP
from learning.evl.model import EvlModel
from learning.evl.grid import StateGrid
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


def bench_rehearsal(steps: int = 4096, copies: int | None = None, board: str = "open") -> dict[str, float]:
    """``rehearsal_steps_per_s``: twin + PPO steps per wall second of a rehearsal, one core.

    The workload is a session's (:class:`learning.agent.rehearsal.Rehearsal`): Table I's PPO from
    the board's pretrained policy, on the twin with a partner model fitted on 400 steps of
    a simulated subject (:func:`partner_episode`) and the reward of the ball's start;
    ``copies`` twins side by side (default :data:`learning.agent.rehearsal.REHEARSAL_COPIES`).
    """
    from learning.agent.ppo import load_ppo
    from learning.agent.rehearsal import REHEARSAL_COPIES, Rehearsal
    from learning.agent.reward_env import start_reward
    from learning.study.session import pretrained_policy_path
    from twin.bench.loop import one_core
    from twin.gym_env import BoardEnv

    torch.set_num_threads(1)
    env = BoardEnv(board, steps=EPISODE_STEPS)
    start = env.task.info.p_board_ball_start[:2]
    model = load_ppo(pretrained_policy_path(board), env)
    rehearse = Rehearsal(model, board, steps, EPISODE_STEPS, start, 0, copies=copies or REHEARSAL_COPIES)
    with one_core():
        row = rehearse([partner_episode(board)], start_reward(env), start)
    return {"rehearsal_steps_per_s": row["rehearsal_steps"] / row["rehearsal_seconds"]}


def partner_episode(board: str = "open", steps: int = 400) -> dict[str, np.ndarray]:
    """Series of one episode of simulated subject 0 with a still robot, as a recording has them."""
    from twin.gym_env import BoardEnv
    from twin.humans import make_subject

    env = BoardEnv(board, human=make_subject(0, board), steps=steps)
    env.reset(seed=0)
    task, physics = env.task, env.physics
    rows = [task.get_observation(physics)]
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        rows.append(task.get_observation(physics))
        if terminated or truncated:
            break
    return {k: np.array([row[k] for row in rows], dtype=float) for k in rows[0]}
