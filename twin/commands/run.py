"""``twin run``: headless cooperation episodes on one board."""

from __future__ import annotations

import argparse

from control.human import HUMANS, make_human
from twin.commands.common import non_negative_int, positive_int
from twin.policies import POLICIES, make_policy
from twin.scene import BOARDS
from twin.task import EPISODE_STEPS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run cooperation episodes headless",
        description="Run cooperation episodes headless and print a summary of each.",
    )
    p.add_argument("--board", choices=BOARDS, default="open", help="board (default: open)")
    p.add_argument("--episodes", type=positive_int, default=1, help="episodes (default: 1)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default: 0)")
    p.add_argument(
        "--steps", type=positive_int, default=EPISODE_STEPS,
        help=f"control steps of 0.05 s per episode (default: {EPISODE_STEPS})",
    )
    p.add_argument("--robot", choices=sorted(POLICIES), default="level", help="robot policy (default: level)")
    p.add_argument("--human", choices=sorted(HUMANS), default="level", help="human partner (default: level)")
    p.add_argument("--record", metavar="DIR", help="write each episode to DIR/episode_NNNN.npz")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import twin
    from twin.run import run

    human = make_human(args.human, args.seed)
    env = twin.load(args.board, seed=args.seed, human=human, steps=args.steps)
    policy = make_policy(args.robot, args.seed)
    meta = {"seed": args.seed, "human": args.human, "robot": args.robot}
    summaries = run(env, policy, episodes=args.episodes, record_dir=args.record, meta=meta)
    for s in summaries:
        print(s.line())
    return 0
