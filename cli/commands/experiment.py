"""``twin experiment``: the paper's study over boards, methods and simulated subjects.

    twin experiment --boards walled open --methods evl bayes fixed --subjects 15 --out DIR
        [--workers W] [--ray ADDRESS] [--quick] [--iterations K] [--seed S | --seeds S ...]
        [--no-goal-frame] [--policies DIR] [--posterior-memory K]

Writes Table II (``table.md``, ``results.json``), the figures and every session's files
to DIR (see :mod:`learning.experiment`). DIR holding an interrupted run of the same
options resumes it. ``--seeds`` runs one experiment per seed into DIR/seed_S and pools the
comparison of the methods into DIR/pooled.md (:mod:`learning.sweep`). ``--ray`` runs the
sessions as Ray tasks (:mod:`learning.cluster`).
"""

from __future__ import annotations

import argparse
import os

from cli.commands.common import add_learner_arguments, non_negative_int, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    # Defaults stay with learning.experiment.ExperimentConfig; importing it here would
    # load torch for every twin command.
    p = subparsers.add_parser(
        "experiment",
        help="run the paper's experiment (every board, method and subject) in parallel",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--boards", nargs="+", metavar="BOARD", help="boards (default: walled open)")
    p.add_argument("--methods", nargs="+", metavar="METHOD", help="methods (default: evl bayes fixed)")
    p.add_argument("--subjects", type=positive_int, help="subjects per board and method (default: 15)")
    p.add_argument("--iterations", type=positive_int, help="most training episodes per session (default: 15)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default: 0)")
    seeds.add_argument("--seeds", type=non_negative_int, nargs="+", metavar="S",
                       help="a sweep: one experiment per seed into DIR/seed_S, pooled into DIR/pooled.md")
    p.add_argument("--workers", type=positive_int, default=None,
                   help=f"sessions at a time (default and at most: all cores, {os.cpu_count()}, "
                   "or the Ray cluster's CPUs, and the sessions to run)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="run the sessions as Ray tasks: local (a Ray instance on this machine), "
                   "auto (the cluster this machine joined), ray://HOST:10001 (a remote one); "
                   "needs pip install 'mico-board-twin[cluster]'")
    p.add_argument("--quick", action="store_true",
                   help="2 subjects, 3 iterations of 20 s: checks the pipeline in a few minutes")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="experiment folder to write, or an interrupted run's folder to resume")
    add_learner_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import dataclasses
    import time
    from pathlib import Path

    from learning.experiment import ExperimentConfig, run_experiment

    config = ExperimentConfig.quick() if args.quick else ExperimentConfig()
    given = {
        "boards": args.boards and tuple(args.boards),
        "methods": args.methods and tuple(args.methods),
        "subjects": args.subjects,
        "iterations": args.iterations,
        "seed": args.seed,
        "goal_frame": args.goal_frame,
        "policies": args.policies,
        "posterior_memory": args.posterior_memory,
    }
    config = dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None})
    engine = {"workers": args.workers, "ray": args.ray, "note": _note}
    if args.seeds is not None:
        from learning.sweep import run_sweep

        start = time.perf_counter()
        run_sweep(config, args.seeds, args.out, **engine)
        print((Path(args.out) / "pooled.md").read_text(), end="")
        minutes = (time.perf_counter() - start) / 60.0
    else:
        report = run_experiment(config, args.out, **engine)
        print((Path(args.out) / "table.md").read_text(), end="")
        minutes = report["experiment_minutes"]
    print(f"experiment_minutes: {minutes:.1f}; wrote {args.out}")
    return 0


def _note(line: str) -> None:
    import sys

    print(f"twin experiment: {line}", file=sys.stderr)
