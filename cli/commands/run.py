"""``twin run``: headless cooperation episodes on one board."""

from __future__ import annotations

import argparse

from cli.commands.common import (
    add_viewer_arguments,
    int_in_range,
    make_viewer,
    seed_int,
    viewer_requested,
    viewing,
)
from cli.commands.run_arm import add_hardware_arguments
from twin.humans import HUMANS, make_human
from twin.policies import POLICIES, make_policy
from twin.scene import BOARDS
from twin.task import EPISODE_STEPS, MAX_EPISODE_STEPS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run cooperation episodes headless",
        description="Run cooperation episodes headless and print a summary of each.",
    )
    p.add_argument("--board", choices=BOARDS, default="open", help="board (default: open)")
    p.add_argument("--episodes", type=int_in_range(1, 100_000), default=1, help="episodes (default: 1)")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    p.add_argument(
        "--steps", type=int_in_range(1, MAX_EPISODE_STEPS), default=EPISODE_STEPS,
        help=f"control steps of 0.05 s per episode, at most {MAX_EPISODE_STEPS} (default: {EPISODE_STEPS})",
    )
    p.add_argument(
        "--robot", default="level", metavar="POLICY",
        help=f"robot policy: {', '.join(sorted(POLICIES))} or the path of a saved PPO .zip (default: level)",
    )
    p.add_argument(
        "--human", choices=sorted(HUMANS), default="subject",
        help="human partner (default: subject, the simulated subject number --seed)",
    )
    p.add_argument(
        "--record", metavar="DIR",
        help="write each episode to DIR/episode_NNNN.npz, numbered on after those already there "
        "(never replaced; see docs/recordings.md)",
    )
    add_viewer_arguments(p)
    p.add_argument(
        "--reward-map", metavar="MAP.npz",
        help="with a viewer, draw this saved reward map on the board (e.g. a session's "
        "reward_maps/map_NNNN.npz); the heads-up line reads the reward at the ball from it",
    )
    add_hardware_arguments(p)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    if args.backend != "sim":
        from cli.commands.run_arm import run_arm

        return run_arm(args)
    import twin
    from twin.recording import open_recording_folder
    from twin.run import run

    if args.reward_map:
        from twin.viewer import load_reward_map

        load_reward_map(args.reward_map)  # a bad file ends the command before the run
        if not viewer_requested(args):
            print("--reward-map is drawn by the viewer; add --meshcat or --meshcat-url to see it")
    human = make_human(args.human, args.seed, args.board)
    env = twin.load(args.board, seed=args.seed, human=human, steps=args.steps)
    policy = make_policy(args.robot, args.seed)
    folder = open_recording_folder(args.record)
    meta = {"seed": args.seed, "human": args.human, "robot": args.robot}
    with viewing(args, make_viewer(args, env)) as observers:
        # Each summary as its episode ends: after Ctrl-C the finished ones stand above "interrupted".
        run(
            env, policy, episodes=args.episodes, record_dir=folder, meta=meta, observers=observers,
            on_episode=lambda summary: print(summary.line(), flush=True),
        )
    return 0
