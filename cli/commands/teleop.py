"""``twin teleop``: take the human's edge yourself, in real time, with the robot on the other."""

from __future__ import annotations

import argparse
import sys

from cli.commands.common import add_viewer_arguments, finite_float, make_viewer, seed_int, viewing
from cli.commands.live_session import add_gamepad_map_argument, check_gamepad_map, input_name, input_spec
from control.teleop.inputs import INPUT_FORMS, InputSpec
from control.teleop.keyboard import HELP as KEYBOARD_HELP
from twin.errors import Terminated
from twin.policies import POLICIES
from twin.scene import BOARDS
from twin.task import CONTROL_TIMESTEP, EPISODE_STEPS


# A day: longer sessions are a typo (1e308 would overflow the step count).
MAX_SECONDS = 86_400.0
session_seconds = finite_float(f"seconds in (0, {MAX_SECONDS:g}]", lambda value: 0 < value <= MAX_SECONDS)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "teleop",
        help="steer the human's edge live (keyboard, gamepad or UDP)",
        description=(
            "Steer the human's edge of the board yourself in real time (20 Hz) while the robot "
            "policy holds the other edge. The episode ends when the ball falls, after --seconds, "
            "or on q / Ctrl-C; the recording is complete in every case. Keyboard: "
            f"{KEYBOARD_HELP}. The UDP datagram format is in control/teleop/PROTOCOL.md."
        ),
    )
    p.add_argument("--board", choices=BOARDS, default="open", help="board (default: open)")
    p.add_argument(
        "--input", type=input_spec, default=InputSpec("keyboard"), metavar="|".join(INPUT_FORMS),
        help="keyboard (this terminal), gamepad[:/dev/input/eventN] (evdev), or udp:[HOST:]PORT "
        "(udp:PORT listens on 127.0.0.1 only; udp:0.0.0.0:PORT lets any machine that reaches "
        "the port steer; default: keyboard)",
    )
    p.add_argument(
        "--robot", default="level", metavar="POLICY",
        help=f"robot policy: {', '.join(sorted(POLICIES))}, or a path to a stable-baselines3 PPO .zip "
        "(default: level)",
    )
    p.add_argument(
        "--record", metavar="DIR",
        help="write the episode to DIR/episode_NNNN.npz, numbered on after those already there "
        "(never replaced; see docs/recordings.md)",
    )
    p.add_argument(
        "--seconds", type=session_seconds, default=EPISODE_STEPS * CONTROL_TIMESTEP,
        help=f"length of the session [s], at most {MAX_SECONDS:g} (default: {EPISODE_STEPS * CONTROL_TIMESTEP:g}, the paper's episode)",
    )
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    add_gamepad_map_argument(p)
    add_viewer_arguments(p, pace=False)  # the teleop loop paces itself in real time
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    import twin
    from control.teleop.inputs import open_input
    from control.teleop.keyboard import HELP
    from twin.policies import make_policy
    from twin.recording import open_recording_folder
    from twin.realtime.teleop import episode_steps, run_teleop

    check_gamepad_map(args, args.input)
    policy = make_policy(args.robot, args.seed)
    steps = episode_steps(args.seconds, CONTROL_TIMESTEP)
    folder = open_recording_folder(args.record)  # a bad --record DIR stops here, before the session
    human = open_input(args.input, args.gamepad_map)
    try:
        env = twin.load(args.board, seed=args.seed, human=human, steps=steps)
        print(f"teleop on the {args.board} board, robot: {args.robot}, input: {human.source}", flush=True)
        if args.input.kind == "keyboard":
            print(HELP, flush=True)
        meta = {"seed": args.seed, "human": input_name(args.input), "robot": args.robot, "teleop": True}
        with viewing(args, make_viewer(args, env)) as observers:
            summary = run_teleop(
                env, policy, record_path=folder, meta=meta, status=sys.stdout, observers=observers
            )
    finally:
        human.close()
    print(summary.line(), flush=True)
    # The recording is whole; the exit code still says how the session ended, as twin run's.
    if summary.stop_reason == "Ctrl-C":
        raise KeyboardInterrupt
    if summary.stop_reason == "SIGTERM":
        raise Terminated
    return 0
