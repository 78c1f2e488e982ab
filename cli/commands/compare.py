"""``twin compare``: two methods subject by subject, pooled over experiment runs.

    twin compare RUN_S0/results.json RUN_S1/results.json ... [--methods evl bayes]

Prints, per board and metric, both methods' means over the subjects both ran, the mean
paired difference with its standard error, and for how many subjects the first method
is better (see :mod:`learning.study.pooling`). Runs of different ``--seed`` pool into more
subjects.
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "compare",
        help="compare two methods subject by subject over one or more experiment runs",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("results", nargs="+", metavar="RESULTS_JSON",
                   help="results.json files written by `twin experiment`")
    p.add_argument("--methods", nargs=2, metavar=("A", "B"), default=("evl", "bayes"),
                   help="the two methods, A - B is reported (default: evl bayes)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from learning.study.pooling import load_sessions, markdown, paired_differences

    a, b = args.methods
    rows = paired_differences(load_sessions(args.results), a, b)
    print(markdown(rows, a, b), end="")
    return 0
