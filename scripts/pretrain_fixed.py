"""Pretrains the ``fixed`` policy of one board: PPO that keeps the ball where it starts.

The paper's baseline (section IV-A) is "a pretrained policy that keeps the ball in the
initial position, which is the midpoint of the two pivots"; ``evl`` and ``bayes`` start
from it too. It is trained on the reward :func:`learning.reward_env.start_reward` (a
Gaussian of the distance to the start, 5 cm wide by default) with the paper's Table I PPO
settings; half of the training episodes start with the ball anywhere on the board
(:class:`ScatteredStart`). It is saved
as ``assets/policies/fixed_{board}.zip`` next to a JSON with the command, the seed, the
budget and the measured result: the ball's distance from the start over one 800-step
episode, the policy deterministic, with a level-holding human and with one that pushes
the board at random (:class:`PushingHuman`, a robustness check).

    python scripts/pretrain_fixed.py --board walled --seed 0
    python scripts/pretrain_fixed.py --board open --seed 0 --agreement 0.3 --push-share 0.5 --throw 0.5

are the committed ones (120 000 steps, the default). The walled board's holder has a
level-holding partner and balls at rest. The open board's (the "catching holder") is
trained to yield and to catch: without that the ball's trajectory, which is all SMBI
reads, never leaves the start there, and a yielding holder that never saw a rolling ball
drops it off the open edges (README, "The experiment").

The options (``--width``, ``--push-share``, ``--agreement``, ``--throw``) are a wider
reward, a partner who pushes at random in a share of the episodes, a reward share for
going along with the partner's command (:class:`AgreementBonus`), and scattered starts
whose ball is already rolling (:class:`ScatteredStart`); with ``--out DIR``, try the
holder in the study with ``twin experiment --policies DIR``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import torch

import twin
from control.human import Human, LevelHuman, Observation
from learning.ppo import PPOConfig, make_ppo
from learning.reward_env import START_REWARD_WIDTH, RewardMapEnv, start_reward
from twin.commands.common import non_negative_float, positive_float, share
from twin.gym_env import flatten
from twin.policies import load_sb3_policy
from twin.run import new_recorder, run_episode

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "assets" / "policies"


class PushingHuman(Human):
    """Holds the board level and pushes it at random: ``-gain * angles + n(t)``, clipped.

    ``n`` is an Ornstein-Uhlenbeck process per axis (stationary std ``push``,
    correlation time ``tau`` [s]), restarted at 0 each episode.
    """

    def __init__(self, push: float = 0.6, tau: float = 1.0, gain: float = 5.0, dt: float = 0.05) -> None:
        self.push, self.gain = push, gain
        self.decay = np.exp(-dt / tau)
        self.random = np.random.default_rng(0)
        self.noise = np.zeros(2)

    def reset(self, random: np.random.Generator) -> None:
        self.random = random
        self.noise = np.zeros(2)

    def act(self, observation: Observation) -> np.ndarray:
        kick = self.push * np.sqrt(1.0 - self.decay**2) * self.random.standard_normal(2)
        self.noise = self.decay * self.noise + kick
        angles = np.asarray(observation["board_angles"], dtype=float)
        return np.clip(-self.gain * angles + self.noise, -1.0, 1.0)


class SometimesPushing(Human):
    """Each episode, a :class:`PushingHuman` with probability ``share``, else level-holding."""

    def __init__(self, share: float, push: float) -> None:
        self.share = share
        self.level, self.pushing = LevelHuman(), PushingHuman(push=push)
        self.active: Human = self.level

    def reset(self, random: np.random.Generator) -> None:
        self.active = self.pushing if random.uniform() < self.share else self.level
        self.active.reset(random)

    def act(self, observation: Observation) -> np.ndarray:
        return self.active.act(observation)


class AgreementBonus(gym.Wrapper):
    """Blends each step's reward with the robot's agreement with the partner's command.

    ``(1 - weight) * r + weight * agree``, ``agree`` = (1 + cos of the angle between
    the two (roll, pitch) commands) / 2, and 1 while the partner is idle (``|a_h| <
    idle``) or the robot is. A fall keeps the fall penalty. It rewards a holder for
    yielding to a partner's push rather than fighting it.
    """

    def __init__(self, env: gym.Env, weight: float, idle: float = 0.1) -> None:
        super().__init__(env)
        self.weight, self.idle = weight, idle

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info.get("fell", False):
            return obs, reward, terminated, truncated, info
        a_h = self.env.unwrapped.task.human_action
        a_r = np.asarray(action, dtype=float)
        n_h, n_r = float(np.linalg.norm(a_h)), float(np.linalg.norm(a_r))
        agree = 1.0 if n_h < self.idle or n_r < 1e-6 else 0.5 * (1.0 + float(a_h @ a_r) / (n_h * n_r))
        return obs, (1.0 - self.weight) * reward + self.weight * agree, terminated, truncated, info


class ScatteredStart(gym.Wrapper):
    """Starts a share of the episodes with the ball at rest anywhere on the board.

    A policy that only ever saw the ball near its start answers a ball that a human
    pushed away with arbitrary tilts (and drops it off the open board); from scattered
    starts it learns to bring the ball back from anywhere.

    With ``speed`` > 0 the scattered ball is thrown: it starts rolling (without slip)
    in a random direction at a speed drawn uniformly from [0, ``speed``], so the holder
    also learns to catch a ball that a partner's jerk sent toward an edge.

    Args:
        env: A :class:`twin.BoardEnv`.
        share: Share of the episodes that start scattered.
        margin: Distance from the edges of the ball's reachable extent [m].
        speed: Largest speed of a scattered ball [m/s]; 0: at rest.
    """

    def __init__(self, env: gym.Env, share: float = 0.5, margin: float = 0.03, speed: float = 0.0) -> None:
        super().__init__(env)
        self.share, self.margin, self.speed = share, margin, speed

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.np_random.uniform() >= self.share:
            return obs, info
        task, physics = self.env.unwrapped.task, self.env.unwrapped.physics
        extent = task.info.ball_extent
        target = self.np_random.uniform(extent[:, 0] + self.margin, extent[:, 1] - self.margin)
        model, data = physics.model.ptr, physics.data.ptr
        adr = model.jnt_qposadr[model.joint("ball").id]
        # The board is level at reset, its axes the world's (as for the start's jitter).
        data.qpos[adr : adr + 2] += target - task.info.p_board_ball_start[:2]
        if self.speed > 0:
            heading = self.np_random.uniform(0.0, 2.0 * np.pi)
            v_xy = self.np_random.uniform(0.0, self.speed) * np.array([np.cos(heading), np.sin(heading)])
            radius = float(model.geom_size[model.geom("ball").id][0])
            dof = model.jnt_dofadr[model.joint("ball").id]
            # Free joint: linear velocity (world), then angular velocity; rolling means
            # v = omega x (radius z), so omega = (-v_y, v_x, 0) / radius.
            data.qvel[dof : dof + 3] = [v_xy[0], v_xy[1], 0.0]
            data.qvel[dof + 3 : dof + 6] = [-v_xy[1] / radius, v_xy[0] / radius, 0.0]
        mujoco.mj_forward(model, data)
        return flatten(task.get_observation(physics)), info


def hold_distances(path: Path, board: str, seed: int, human: Human, steps: int = 800) -> np.ndarray:
    """The ball's distance [m] from its start at each step of one episode of the saved policy."""
    env = twin.load(board, seed=seed, human=human, steps=steps)
    recorder = new_recorder(env, {})
    run_episode(env, load_sb3_policy(path), recorder=recorder)
    start = env.task.info.p_board_ball_start[:2]
    return np.linalg.norm(recorder.arrays()["ball_position"] - start, axis=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--board", choices=twin.BOARDS, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timesteps", type=int, default=120_000)
    parser.add_argument("--out", type=Path, default=OUT_DIR, help="folder (default assets/policies)")
    parser.add_argument("--width", type=positive_float, default=START_REWARD_WIDTH,
                        help=f"[m] width of the start reward's Gaussian (default {START_REWARD_WIDTH})")
    parser.add_argument("--push-share", type=share, default=0.0,
                        help="share of the episodes with a randomly pushing partner (default 0)")
    parser.add_argument("--push", type=positive_float, default=0.6,
                        help="the pushing partner's push, std of its command (default 0.6)")
    parser.add_argument("--agreement", type=share, default=0.0,
                        help="reward share for agreeing with the partner's command (default 0)")
    parser.add_argument("--throw", type=non_negative_float, default=0.0,
                        help="[m/s] largest speed of the scattered starts' ball (default 0: at rest)")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)
    partner = SometimesPushing(args.push_share, args.push) if args.push_share > 0 else LevelHuman()
    base = twin.BoardEnv(args.board, human=partner)
    env = RewardMapEnv(ScatteredStart(base, speed=args.throw), start_reward(base, args.width))
    if args.agreement > 0:
        env = AgreementBonus(env, args.agreement)
    config = PPOConfig()
    model = make_ppo(env, config, seed=args.seed)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    minutes = (time.perf_counter() - start) / 60.0
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"fixed_{args.board}.zip"
    model.save(path)

    d = hold_distances(path, args.board, args.seed + 1, LevelHuman())
    pushed = hold_distances(path, args.board, args.seed + 1, PushingHuman())
    report = {
        "command": "python scripts/pretrain_fixed.py " + shlex.join(sys.argv[1:] if argv is None else argv),
        "board": args.board,
        "seed": args.seed,
        "timesteps": args.timesteps,
        "train_minutes": round(minutes, 2),
        "ppo": {k: v for k, v in vars(config).items()},
        "reward": f"learning.reward_env.start_reward (Gaussian, {100 * args.width:g} cm)"
        + (f", agreement share {args.agreement:g} (AgreementBonus)" if args.agreement > 0 else ""),
        "partner": f"SometimesPushing({args.push_share:g}, push {args.push:g})"
        if args.push_share > 0 else "LevelHuman()",
        "starts": "half at the start, half scattered (ScatteredStart, 3 cm margin"
        + (f", thrown at up to {args.throw:g} m/s)" if args.throw > 0 else ", at rest)"),
        "check": "one 800-step episode, deterministic policy, seed + 1; pushed: PushingHuman(0.6, 1 s)",
        "mean_distance_m": round(float(d.mean()), 4),
        "max_distance_m": round(float(d.max()), 4),
        "pushed_mean_distance_m": round(float(pushed.mean()), 4),
        "pushed_max_distance_m": round(float(pushed.max()), 4),
    }
    path.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
