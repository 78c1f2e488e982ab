"""Pretrains the ``fixed`` policy of one board: PPO that keeps the ball where it starts.

The paper's baseline (section IV-A) is "a pretrained policy that keeps the ball in the
initial position, which is the midpoint of the two pivots"; ``evl`` and ``bayes`` start
from it too. It is trained on the reward :func:`learning.agent.reward_env.start_reward` (a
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
drops it off the open edges (docs/experiment.md, "The open board before the catching holder").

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

import torch

import twin
from cli.commands.common import non_negative_float, positive_float, share
from control.human import LevelHuman
from learning.agent.ppo import PPOConfig, make_ppo
from learning.agent.pretraining import (
    AgreementBonus,
    PushingHuman,
    ScatteredStart,
    SometimesPushing,
    hold_distances,
)
from learning.agent.reward_env import START_REWARD_WIDTH, RewardMapEnv, start_reward

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "assets" / "policies"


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
        "reward": f"learning.agent.reward_env.start_reward (Gaussian, {100 * args.width:g} cm)"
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
