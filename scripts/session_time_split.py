"""Where one study session's time goes: timers around its parts, no profiler.

A short warm-up session runs first in the same process, as in a pool worker, which
imports once and then runs session after session; then the measured session
(``run_session`` of the study, default length). Prints each part's wall time [s], its
share of the session and its calls. The parts nest (the physics, the subject and the IK
are inside the environment's step, which is inside the rollouts), so the shares do not
add up to 100 %.

    PYTHONPATH=$PWD MUJOCO_GL=egl python scripts/session_time_split.py --method evl --board open
"""

from __future__ import annotations

import argparse
import collections
import functools
import shutil
import tempfile
import time
from pathlib import Path

from dm_control.rl import control as dm_control
from stable_baselines3 import PPO
from stable_baselines3.common import buffers, on_policy_algorithm, policies

from control import ik, subject
from learning.evl import model as evl_model
from learning.study import learner, session, session_folder
from learning.study.config import SessionConfig
from twin import recording, task

# (class, method, label) of each part timed, by area: the environment's step, the
# recording, PPO and its policy, SMBI/EVL, the session folder's writes, the set-up.
PARTS = (
    (task.BoardPhysics, "step", "physics (mj_step)"), (subject.SimulatedHuman, "act", "the subject"),
    (ik.GripIK, "step", "mink IK"), (dm_control.Environment, "step", "the environment's step (all of the above)"),
    (recording.EpisodeRecording, "on_step", "recording a step"), (recording.EpisodeRecording, "end", "writing a recording"),
    (policies.ActorCriticPolicy, "forward", "policy, rollout step"),
    (policies.BasePolicy, "predict", "policy, predict"), (buffers.RolloutBuffer, "add", "rollout buffer"),
    (PPO, "train", "PPO updates"), (on_policy_algorithm.OnPolicyAlgorithm, "collect_rollouts", "PPO rollouts (all)"),
    (evl_model.EvlModel, "update", "SMBI/EVL update"),
    (session_folder.SessionFolder, "save_map", "writing a reward map"),
    (session_folder.SessionFolder, "save_policy", "writing the policy"),
    (session_folder.SessionFolder, "write_session", "writing session.json"),
    (learner.Learner, "__init__", "the learner's set-up (policy load)"), (session.Session, "validate", "the validation episode"),
)


def timed(totals: dict[str, float], calls: dict[str, int]) -> None:
    """Wraps each part's method so that its outermost calls add to ``totals`` [s]."""
    inside: set[str] = set()
    for owner, name, label in PARTS:
        method = getattr(owner, name)

        def wrapper(*args, _method=method, _label=label, **kwargs):
            if _label in inside:
                return _method(*args, **kwargs)
            inside.add(_label)
            t0 = time.perf_counter()
            try:
                return _method(*args, **kwargs)
            finally:
                inside.discard(_label)
                totals[_label] += time.perf_counter() - t0
                calls[_label] += 1

        setattr(owner, name, functools.wraps(method)(wrapper))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="evl", help="evl, bayes or fixed (default: evl)")
    parser.add_argument("--board", default="open", help="walled or open (default: open)")
    parser.add_argument("--subject", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    totals: dict[str, float] = collections.defaultdict(float)
    calls: dict[str, int] = collections.defaultdict(int)
    timed(totals, calls)
    out = Path(tempfile.mkdtemp(prefix="session_time_split."))
    try:
        warm = SessionConfig("walled", args.method, 1, seed=args.seed, iterations=1, steps=100, validation_steps=100)
        session.run_session(warm, out / "warm-up")
        totals.clear(), calls.clear()
        config = SessionConfig(args.board, args.method, args.subject, seed=args.seed)
        t0, c0 = time.perf_counter(), time.process_time()
        session.run_session(config, out / "session")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    print(f"{args.method} {args.board} subject {args.subject}: {wall:.2f} s wall, {cpu:.2f} s CPU")
    for label in dict.fromkeys(label for _, _, label in PARTS):
        if calls[label]:
            print(f"  {label:44s} {totals[label]:7.2f} s {100 * totals[label] / wall:5.1f} %  ({calls[label]} calls)")


if __name__ == "__main__":
    main()
