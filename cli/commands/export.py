"""``twin export``: recordings as a LeRobot v3.0 dataset or as MCAP logs.

    twin export runs/today --format lerobot --out datasets/today
    twin export SESSION --format mcap --out logs/session

RECORDINGS are episode_NNNN.npz files, recording folders (``--record DIR``), session
folders (``twin train --out DIR``: its training then its validation episodes) and study
folders (``twin experiment --out DIR``: every session below), all of one board. OUT must not exist: it is written whole or not at all (docs/recordings.md, Export).
"""

from __future__ import annotations

import argparse

from cli.commands.common import description


def register(subparsers: argparse._SubParsersAction) -> None:
    from twin.export import FORMATS

    p = subparsers.add_parser(
        "export",
        help="write recordings as a LeRobot v3.0 dataset or as MCAP logs",
        description=description(__doc__),
    )
    p.add_argument("recordings", nargs="+", metavar="RECORDINGS",
                   help="episode_NNNN.npz files, recording, session or study folders")
    p.add_argument("--format", required=True, choices=FORMATS, dest="fmt",
                   help="lerobot: a LeRobot v3.0 dataset folder; mcap: a folder of episode_NNNN.mcap logs")
    p.add_argument("--out", required=True, metavar="PATH", help="the new folder to write (must not exist)")
    p.add_argument("--include-discarded", action="store_true",
                   help="keep a session's discarded training episodes (paused, re-recorded, input lost), "
                        "left out by default: nothing learned from them")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from twin.export import export

    folder, episodes, frames = export(args.recordings, args.fmt, args.out, args.include_discarded)
    print(f"exported {episodes} episodes, {frames} frames, as {args.fmt} to {folder}")
    return 0
