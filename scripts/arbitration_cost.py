"""What yielding costs a perfect leader: the oracle (the pretrained holder at the subject's
intended goal, a non-learning partner) with its command blended with the follower at a
fixed confidence, against the oracle as the study runs it.

    python scripts/arbitration_cost.py --board walled --seeds 0 1 2 3 4 5 --confidences none 1 0.87 --out DIR
    python scripts/arbitration_cost.py ... --push-onset 4 --push-full 12   # other parameters

Each (seed, subject) is a whole oracle session (training episodes until the subject stops,
then the validation), as ``twin experiment --methods oracle`` runs it; ``none`` is that
session itself (its validation U must equal the study's), a number ``c`` the same session
with every episode's command through :class:`learning.agent.arbitrated_env.ArbitratedEnv`
at confidence ``c`` (the authority: ``c`` less the partner's push), with the arbitration's
parameters (:class:`control.arbitration.ArbitrationParameters`, the defaults unless given).
Prints one line per confidence: the validation U (mean), the goal error (median) and the
falls; and, for the parameters, the grip bench's two unpaced figures (a scripted pusher,
:func:`learning.grip_bench.push_profile`, and subject 0) with the robot fully sure.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from control.arbitration import ArbitrationParameters
from learning.agent.arbitrated_env import ArbitratedEnv
from learning.study.config import SessionConfig
from learning.study.session import Session, _NoStop
from twin.gym_env import BoardEnv
from twin.humans import make_subject

SUBJECTS = 15


def oracle_session(
    board: str, subject: int, seed: int, confidence: float | None, out: Path, parameters: ArbitrationParameters
) -> dict:
    """One oracle session, arbitrated at ``confidence`` (None: as the study runs it);
    returns its validation row."""
    config = SessionConfig(board=board, method="oracle", subject=subject, seed=seed)
    human = make_subject(subject, board, seed)

    def env(partner, steps: int):
        base = BoardEnv(board, human=partner, steps=steps, control_timestep=config.ppo.control_timestep)
        return base if confidence is None else ArbitratedEnv(base, confidence, parameters)

    session = Session(config, out, human=human, env=env(human, config.steps))
    try:
        session.train()
        return session.validate(None if confidence is None else env(_NoStop(human), config.validation_steps))
    finally:
        session.close()


def goal_error(row: dict) -> float | None:
    if row.get("fell") or row.get("mu_x") is None:
        return None
    return math.hypot(row["mu_x"] - row["intended_goal"][0], row["mu_y"] - row["intended_goal"][1])


def unpaced_grip(parameters: ArbitrationParameters) -> dict[str, float]:
    """The grip force's p95 [N] of a scripted pusher (8 s) and of subject 0 (800 steps), on
    the open board against the pretrained holder at confidence 1 with ``parameters``."""
    import twin
    from control.board import CONTROL_TIMESTEP
    from control.human import ScriptedHuman
    from learning.grip_bench import PUSH_RUN_SECONDS, GripForces, push_profile, robot_policy, subject_p95
    from twin.run import run_episode

    pusher = ScriptedHuman(lambda t: np.array(push_profile(t)))
    env = twin.load("open", seed=0, human=pusher, steps=round(PUSH_RUN_SECONDS / CONTROL_TIMESTEP))
    forces = GripForces()
    run_episode(env, robot_policy(env, True, parameters), observers=[forces])
    return {"pusher": forces.p95(), "subject": subject_p95(True, parameters=parameters)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--board", default="walled")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(SUBJECTS)))
    parser.add_argument("--confidences", nargs="+", default=["none", "1", "0.87"])
    parser.add_argument("--out", type=Path, required=True, help="a JSON file of every validation row")
    defaults = ArbitrationParameters()
    for field in ("deadband", "torque_full_rate", "push_onset", "push_full", "push_time_constant"):
        parser.add_argument(f"--{field.replace('_', '-')}", type=float, default=getattr(defaults, field))
    args = parser.parse_args()
    parameters = ArbitrationParameters(
        deadband=args.deadband, torque_full_rate=args.torque_full_rate, push_onset=args.push_onset,
        push_full=args.push_full, push_time_constant=args.push_time_constant,
    )
    grip = unpaced_grip(parameters)
    print(f"{parameters}: grip force p95, scripted pusher {grip['pusher']:.1f} N, subject 0 {grip['subject']:.1f} N", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for text in args.confidences:
            confidence = None if text == "none" else float(text)
            for seed in args.seeds:
                for subject in args.subjects:
                    folder = Path(scratch) / f"{text}_{seed}_{subject}"
                    row = oracle_session(args.board, subject, seed, confidence, folder, parameters)
                    rows.append({"confidence": text, "seed": seed, "subject": subject, **row})
            mine = [r for r in rows if r["confidence"] == text]
            u = [r["U"] for r in mine if r.get("U") is not None and not r.get("fell")]
            e = [x for x in map(goal_error, mine) if x is not None]
            print(f"{args.board} oracle, confidence {text}: validation U mean {np.mean(u):.2f} m (n {len(u)}), "
                  f"goal error median {np.median(e) * 100:.2f} cm, fell {sum(bool(r.get('fell')) for r in mine)}", flush=True)
    args.out.write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
