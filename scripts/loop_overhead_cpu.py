"""CPU time of the control loop's overhead per step, for comparing two trees on a busy machine.

``twin bench`` times the loop on the wall clock, which other processes on a shared machine
stretch; this runs the bench's own pairs (``twin.bench.loop.time_loop``, then
``time_physics`` on the same commands) and reads ``time.process_time`` around each, on one
core. Run it alternately on two trees (``PYTHONPATH=TREE``) and compare the medians
(docs/speed.md, "Loop overhead").

    PYTHONPATH=$PWD MUJOCO_GL=egl nice -n 5 python scripts/loop_overhead_cpu.py --board open --pairs 5
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import twin
from twin.bench.loop import one_core, time_loop, time_physics
from twin.policies import random_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--board", default="open", help="walled or open (default: open)")
    parser.add_argument("--pairs", type=int, default=5, help="loop/physics pairs (default: 5)")
    parser.add_argument("--steps", type=int, default=800, help="control steps per run (default: 800)")
    args = parser.parse_args()
    env = twin.load(args.board, seed=0)
    loop, physics = [], []
    with one_core():
        time_loop(env, random_policy(args.pairs), 100)  # warm-up
        for r in range(args.pairs):
            t0 = time.process_time()
            run = time_loop(env, random_policy(r), args.steps)
            t1 = time.process_time()
            time_physics(env, run)
            loop.append(t1 - t0)
            physics.append(time.process_time() - t1)
    loop_s, physics_s = np.array(loop), np.array(physics)
    per_step = 1e6 / args.steps
    print(
        f"{args.board}: loop {np.median(loop_s) * per_step:.1f} us/step, "
        f"physics {np.median(physics_s) * per_step:.1f} us/step, "
        f"overhead {np.median(loop_s - physics_s) * per_step:.1f} us/step, "
        f"CPU ratio {np.median(loop_s / physics_s):.3f}"
    )


if __name__ == "__main__":
    main()
