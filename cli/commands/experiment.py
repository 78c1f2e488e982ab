"""``twin experiment``: the paper's study over boards, methods and simulated subjects.

    twin experiment --boards walled open --methods evl bayes fixed --subjects 15 --out DIR
        [--workers W] [--ray ADDRESS] [--quick] [--iterations K] [--seed S | --seeds S ...]
        [--no-goal-frame] [--goal-step M [--climb-from goal|ball]] [--policies DIR] [--memory K]
        [--posterior-memory K|all]
        [--rehearsal-steps N]
        [--reward-shape log|eq10] [--meshcat [--view-session BOARD/METHOD/SUBJECT]]

Writes Table II (``table.md``, ``results.json``), the figures and every session's files
to DIR (see :mod:`learning.study.experiment`). DIR holding an interrupted run of the same
options resumes it. ``--seeds`` runs one experiment per seed into DIR/seed_S and pools the
comparison of the methods into DIR/pooled.md (:mod:`learning.study.sweep`). ``--ray`` runs the
sessions as Ray tasks (:mod:`learning.study.cluster`).
"""

from __future__ import annotations

import argparse
import os

from cli.commands.common import (
    add_learner_arguments,
    add_viewer_arguments,
    description,
    int_in_range,
    learner_options,
    rehearsal_summary,
    seed_int,
    session_viewer,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    # Defaults stay with learning.study.experiment.ExperimentConfig; importing it here would
    # load torch for every twin command.
    p = subparsers.add_parser(
        "experiment",
        help="run the paper's experiment (every board, method and subject) in parallel",
        description=description(__doc__),
    )
    p.add_argument("--boards", nargs="+", metavar="BOARD", help="boards (default: walled open)")
    p.add_argument("--methods", nargs="+", metavar="METHOD", help="methods: evl bayes fixed oracle (default: evl bayes fixed)")
    p.add_argument("--subjects", type=int_in_range(1, 1000), help="subjects per board and method (default: 15)")
    p.add_argument("--iterations", type=int_in_range(1, 1000), help="most training episodes per session (default: 15)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    seeds.add_argument("--seeds", type=seed_int, nargs="+", metavar="S",
                       help="a sweep: one experiment per seed into DIR/seed_S, pooled into DIR/pooled.md")
    p.add_argument("--workers", type=int_in_range(1, 10**6), default=None,
                   help=f"sessions at a time (default and at most: all cores, {os.cpu_count()}, "
                   "or the Ray cluster's CPUs, and the sessions to run)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="run the sessions as Ray tasks: local (a Ray instance on this machine), "
                   "auto (the cluster this machine joined), ray://HOST:10001 (a remote one); "
                   "needs pip install 'mico-board-twin[cluster]'")
    p.add_argument("--quick", action="store_true",
                   help="2 subjects, 3 iterations of 20 s: checks the whole pipeline in about 30 s "
                   "(docs/experiment.md)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="experiment folder to write, or an interrupted run's folder to resume")
    add_learner_arguments(p)
    add_viewer_arguments(p, pace=False)
    p.add_argument(
        "--view-session", metavar="BOARD/METHOD/SUBJECT",
        help="with a viewer, the session shown live, e.g. open/evl/3 (default: the first)",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from learning.study.experiment import check_view_session, session_key
    from twin.outputs import holding_folder

    config = experiment_config(args)
    key = check_view_session(config, args.view_session) if args.view_session else session_key(config.sessions()[0])
    with holding_folder(args.out, "Experiment folder"):  # before the sessions start
        minutes, sessions = _run(args, config, key)
    rehearsal = f"{rehearsal_summary(sessions)}; " if config.rehearsal_steps else ""
    print(f"experiment_minutes: {minutes:.1f}; {rehearsal}wrote {args.out}")
    return 0


def experiment_config(args: argparse.Namespace):
    """The :class:`~learning.study.experiment.ExperimentConfig` the arguments ask for."""
    import dataclasses

    from learning.study.experiment import ExperimentConfig

    config = ExperimentConfig.quick() if args.quick else ExperimentConfig()
    given = {
        "boards": args.boards and tuple(args.boards),
        "methods": args.methods and tuple(args.methods),
        "subjects": args.subjects,
        "iterations": args.iterations,
        "seed": args.seed,
    }
    # The learner's options keep their None ("--posterior-memory all"): learner_options
    # leaves out only those not given.
    return dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None}, **learner_options(args))


def _run(args: argparse.Namespace, config, key: str) -> tuple[float, list[dict]]:
    """Runs the study (or the sweep) the arguments ask for; returns its minutes and sessions."""
    import json
    import time
    from pathlib import Path

    from learning.study.experiment import EngineOptions, run_experiment

    engine = EngineOptions(workers=args.workers, ray=args.ray, note=_note)
    with session_viewer(args) as viewer_factory:
        if viewer_factory is None and args.view_session:
            print("--view-session is shown by the viewer; add --meshcat or --meshcat-url to see it")
        if args.seeds is None:
            view = None if viewer_factory is None else (key, viewer_factory)
            report = run_experiment(config, args.out, engine, view=view)
            print((Path(args.out) / "table.md").read_text(), end="")
            return report["experiment_minutes"], report["sessions"]
        from learning.study.sweep import run_sweep, seed_dir

        if viewer_factory is not None:
            _note("the viewer shows one session of one experiment; a sweep runs without it")
        start = time.perf_counter()
        run_sweep(config, args.seeds, args.out, engine)
        print((Path(args.out) / "pooled.md").read_text(), end="")
        sessions = [
            s for seed in args.seeds
            for s in json.loads((seed_dir(Path(args.out), seed) / "results.json").read_text())["sessions"]
        ]
        return (time.perf_counter() - start) / 60.0, sessions


def _note(line: str) -> None:
    import sys

    print(f"twin experiment: {line}", file=sys.stderr)
