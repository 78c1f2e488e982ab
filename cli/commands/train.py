"""``twin train``: one cooperation session (Algorithm 1) of one simulated subject.

    twin train --board open --method evl --subject 3 --seed 0 --out DIR [--iterations K]
        [--rehearsal-steps N] [--reward-shape log|eq10]

Writes the policy, the reward maps, the recordings and ``session.json`` to DIR (see
:mod:`learning.study.session`). With ``--meshcat`` the session is shown live, with the reward map
after every episode (docs/viewer.md).
"""

from __future__ import annotations

import argparse

from cli.commands.common import (
    add_learner_arguments,
    add_viewer_arguments,
    learner_options,
    non_negative_int,
    positive_int,
    rehearsal_summary,
    session_viewer,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train the robot with one simulated subject (one session)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--board", default="open", help="walled or open (default: open)")
    p.add_argument("--method", default="evl", help="evl, bayes or fixed (default: evl)")
    p.add_argument("--subject", type=non_negative_int, default=0, help="subject index (default: 0)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write")
    add_learner_arguments(p)
    # Defaults stay with learning.study.session.SessionConfig; importing it here would load
    # torch for every twin command.
    p.add_argument("--iterations", type=positive_int, help="most training episodes (default: 15)")
    p.add_argument("--steps", type=positive_int, help="control steps of 0.05 s per episode (default: 800)")
    # Training runs as fast as it goes; the view fast-forwards (frames drop, never the run).
    add_viewer_arguments(p, pace=False)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from learning.study.session import SessionConfig, run_session
    from twin.outputs import check_writable_folder

    lengths = {"iterations": args.iterations, "steps": args.steps, "validation_steps": args.steps}
    config = SessionConfig(
        args.board, args.method, args.subject, seed=args.seed, **learner_options(args),
        **{k: v for k, v in lengths.items() if v is not None},
    )
    check_writable_folder(args.out, "Session folder")  # before the progress bar starts
    with session_viewer(args) as viewer_factory, tqdm(total=config.iterations + 1, unit="episode") as bar:
        def report(row: dict) -> None:
            bar.set_postfix(U=f"{row['U']:.1f}", stopped=row["stopped"])
            bar.update(1)

        result = run_session(config, args.out, on_episode=report, viewer_factory=viewer_factory)
        bar.total = bar.n  # a subject who stopped early ends the bar there
        bar.refresh()
    v = result.validation
    print(
        f"{len(result.iterations)} training episodes"
        + (" (the subject stopped)" if result.to_json()["stopped"] else "")
        + f", {result.wall_seconds:.0f} s; validation: U {v['U']:.1f} m, L {v['L']:.2f} m, "
        f"delta {v['delta']:.2f}, sigma {v['sigma']:.1f}, phi {v['phi']:.2f}; "
        + (f"{rehearsal_summary([result.to_json()])}; " if config.rehearsal_steps else "")
        + f"wrote {args.out}"
    )
    return 0
