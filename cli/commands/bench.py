"""``twin bench``: the speed figures of every part, as one JSON object."""

from __future__ import annotations

import argparse
import json
import platform

from cli.bench import parts


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="measure the speed figures", description="Measure the project's speed figures."
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (one key per figure)")
    p.add_argument(
        "--only", nargs="+", metavar="PART",
        help=f"only these parts: {', '.join(parts())}",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from cli.bench import run_all

    results = run_all(set(args.only) if args.only else None)
    if args.json:
        print(json.dumps(results, sort_keys=True))
    else:
        print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}")
        for k, v in sorted(results.items()):
            print(f"{k:32s} {v:10.3f}")
    return 0
