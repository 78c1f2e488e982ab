"""Per-call time of the policy's rollout forward and ``predict``: SB3's against the lean ones.

The board's pretrained policy, loaded as a session loads it (a
:class:`learning.agent.lean_steps.LeanPolicy`); SB3's passes are run on the same object
through :class:`ActorCriticPolicy`'s methods. The two alternate in one process, ``--rounds``
rounds of ``--calls`` calls each, on one torch thread; prints the median and the least
per-call time [us] of each.

    PYTHONPATH=$PWD MUJOCO_GL=egl python scripts/policy_pass_cost.py --rounds 7 --calls 2000
"""

from __future__ import annotations

import argparse
import time
from typing import Callable

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from learning.agent.ppo import load_ppo
from learning.study.config import pretrained_policy_path
from twin.gym_env import BoardEnv


def per_call_us(call: Callable[[], object], calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - t0) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--board", default="open", help="walled or open (default: open)")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--calls", type=int, default=2000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = BoardEnv(args.board, steps=50)
    model = load_ppo(pretrained_policy_path(args.board), env)
    policy, lean = model.policy, type(model.policy)
    obs = torch.as_tensor(np.random.default_rng(0).normal(0.0, 0.2, (1, *env.observation_space.shape)).astype(np.float32))
    times: dict[str, list[float]] = {"SB3 forward": [], "lean forward": [], "SB3 predict": [], "lean predict": []}
    for _ in range(args.rounds):
        with torch.no_grad():
            times["SB3 forward"].append(per_call_us(lambda: ActorCriticPolicy.forward(policy, obs), args.calls))
            times["lean forward"].append(per_call_us(lambda: policy(obs), args.calls))
        policy.__class__ = ActorCriticPolicy
        times["SB3 predict"].append(per_call_us(lambda: model.predict(obs[0].numpy()), args.calls))
        policy.__class__ = lean
        times["lean predict"].append(per_call_us(lambda: model.predict(obs[0].numpy()), args.calls))
    for name, values in times.items():
        print(f"{name}: median {np.median(values):.1f} us, least {min(values):.1f} us")


if __name__ == "__main__":
    main()
