"""The IK step through mink's own ``solve_ik`` against GripIK's stacked QP, on one core.

Both solve the same QP with daqp from the same configuration and targets; prints one JSON
object: per-step time of each [us] (median of ``--repeats`` runs of ``--steps`` steps), their
difference, and the largest difference between the two joint steps [rad].

    PYTHONPATH=$PWD python scripts/ik_solve_ik_cost.py --steps 2000 --repeats 7
"""

from __future__ import annotations

import argparse
import json
import time

import daqp
import mink
import numpy as np

import twin
from control.ik import GripIK


def targets(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Tool poses around the grip pose of the open board: the poses a session asks for."""
    env = twin.load("open", seed=seed)
    env.reset()
    ik = GripIK(env.physics.joint_positions())
    p0, R0 = ik.tool_pose()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        angle = rng.normal(scale=0.02, size=3)
        R = mink.SO3.exp(angle).as_matrix() @ R0
        out.append((p0 + rng.normal(scale=0.005, size=3), R))
    return out, env.physics.joint_positions().copy()


def run(ik: GripIK, poses, use_solve_ik: bool) -> tuple[float, list[np.ndarray]]:
    steps = []
    start = time.perf_counter()
    for p, R in poses:
        target = ik.frame_task.transform_target_to_world.wxyz_xyz
        import mujoco

        mujoco.mju_mat2Quat(target[:4], R.ravel())
        target[4:] = p
        if use_solve_ik:
            v = mink.solve_ik(ik.configuration, ik.tasks, ik.dt, solver="daqp", damping=ik.damping, limits=ik.limits)
            dq = v * ik.dt
        else:
            dq = daqp.solve(*ik._qp())[0]
        steps.append(dq.copy())
    return (time.perf_counter() - start) / len(poses), steps


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    poses, q0 = targets(args.steps)
    times = {"stacked": [], "solve_ik": []}
    worst = 0.0
    for _ in range(args.repeats):
        results = {}
        for name in ("stacked", "solve_ik"):  # same configuration for both: no integration
            ik = GripIK(q0)
            t, steps = run(ik, poses, name == "solve_ik")
            times[name].append(t)
            results[name] = steps
        worst = max(worst, max(float(np.abs(a - b).max()) for a, b in zip(results["stacked"], results["solve_ik"])))
    stacked, solve = (float(np.median(times[k])) * 1e6 for k in ("stacked", "solve_ik"))
    print(json.dumps({
        "stacked_qp_us": round(stacked, 1), "solve_ik_us": round(solve, 1),
        "solve_ik_extra_us": round(solve - stacked, 1), "max_step_difference_rad": worst,
    }))


if __name__ == "__main__":
    main()
