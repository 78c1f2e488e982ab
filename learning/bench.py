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


# Table I's physical column: horizon, minibatch and entropy of the arm's sessions.
PHYSICAL_PPO = {"n_steps": 256, "batch_size": 128, "ent_coef": 0.04}


def bench_can_learning(seconds: float = 10.0) -> dict[str, float]:
    """``can_feedback_gap_p99_ms_learning``: CanMico's feedback gaps while a learner works.

    Between two episodes of a session on the arm the run's main thread learns (PPO on the
    twin: rollouts in MuJoCo and gradient updates, Table I's physical column) while the arm
    holds the board, its heartbeat and feedback kept by the CAN I/O process. The emulator
    (the arm alone) runs in its own process on ``udp_multicast``; the run, its I/O process
    included, at normal priority (``--no-realtime``). ``_loaded``: with two busy processes
    (``nice -n 10``) on the cores. The feedback timeout is 50 ms; the state period 10 ms.

    The emulator stands in for the gateway, a microcontroller that no PC process delays:
    its loop runs real-time where allowed, so the figure is the PC side's. The
    ``_normal_gateway`` figures keep it at normal priority too, on the same two cores
    (the stand-in's own lateness then counts); ``can_gateway_gap_max_ms_*`` are the
    emulator's own longest gaps between its cycles. Also the largest gap (``_max``) and the
    learner's steps per second (the premise: it did work).
    """
    from learning.agent.ppo import PPOConfig, make_ppo
    from robots.mico.bench import feedback_gaps_ms
    from twin.gym_env import BoardEnv

    torch.set_num_threads(1)
    model = make_ppo(BoardEnv("walled", steps=EPISODE_STEPS), PPOConfig(**PHYSICAL_PPO), seed=0)
    learned = []

    def learn(arm, seconds: float) -> None:
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            model.learn(PHYSICAL_PPO["n_steps"], reset_num_timesteps=False)
        learned.append(model.num_timesteps / (time.monotonic() - start))

    learn(None, 0.0)  # the first update builds torch's kernels: not part of the figure
    figures: dict[str, float] = {}
    for suffix, busy, gateway in (("", 0, True), ("_loaded", 2, True),
                                  ("_normal_gateway", 0, False), ("_loaded_normal_gateway", 2, False)):
        model.num_timesteps, learned[:] = 0, []
        run = feedback_gaps_ms(seconds, busy=busy, realtime=False, main_thread=learn, gateway_realtime=gateway)
        figures[f"can_feedback_gap_p99_ms_learning{suffix}"] = float(np.percentile(run.gaps_ms, 99))
        figures[f"can_feedback_gap_max_ms_learning{suffix}"] = float(run.gaps_ms.max())
        figures[f"can_gateway_gap_max_ms_learning{suffix}"] = run.gateway_gap_max_ms
        figures[f"can_learning_steps_per_s{suffix}"] = learned[0]
        if gateway:
            figures["can_gateway_realtime"] = float(run.gateway_realtime)
    return figures


def bench_live(board: str = "walled", iterations: int = 15, steps: int = EPISODE_STEPS) -> dict[str, float]:
    """``live_update_wait_s``: the 95th percentile [s] of the waits between the episodes of
    one live session (:class:`learning.study.live.LiveSession`: the EVL update, the PPO
    update on the whole episode, saving the policy and the progress), no rehearsal.

    The session's partner is simulated subject 0, unpaced: the wait does not depend on who
    held the board, and the bench need not take 40 s of wall clock per episode.
    """
    import tempfile

    from learning.study.live import LiveOptions, LiveSession, update_wait_p95
    from learning.study.session import SessionConfig
    from twin.humans import make_subject

    config = SessionConfig(board, "evl", 0, iterations=iterations, steps=steps, validation_steps=steps)
    with tempfile.TemporaryDirectory() as out:
        result = LiveSession(config, out, make_subject(0, board), LiveOptions(pace=False)).run()
    return {"live_update_wait_s": update_wait_p95([result.record])}
