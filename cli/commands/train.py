"""``twin train``: one cooperation session (Algorithm 1) of a simulated subject or a person.

    twin train --board open --method evl --subject 3 --seed 0 --out DIR [--iterations K]
        [--rehearsal-steps N] [--reward-shape log|eq10] [--profile simulation|physical]
    twin train --backend can|kinova ... --camera ... [--emulate-arm] ...
    twin train --human keyboard|gamepad[:DEVICE]|udp:[HOST:]PORT --out DIR ...

With ``--human`` a person holds the human's edge in real time and the robot learns between
their episodes (:mod:`learning.study.live`); q or Ctrl-C pauses, and the same command on the
same DIR continues. With ``--human`` and ``--backend can|kinova`` the person holds the arm's
board with their own hand: the input gives its buttons only (ready, done, pause, keep), its
commands are sent nowhere (with ``--emulate-arm`` the emulated person, simulated subject
``--subject``, holds the board).

Writes the policy, the reward maps, the recordings and ``session.json`` to DIR (see
:mod:`learning.study.session`). With ``--meshcat`` the session is shown live, with the reward map
after every episode (docs/viewer.md). ``--profile physical`` takes Table I's physical column
(0.1 s, 400 steps, horizon 256, minibatch 128, entropy 0.04), on the twin or the arm.
``--backend can`` runs the session on a MICO over CAN (:mod:`learning.study.arm_session`;
with ``--emulate-arm`` the emulated person is simulated subject ``--subject``).
"""

from __future__ import annotations

import argparse

from cli.commands.live_session import add_live_arguments, check_gamepad_map, exit_as_signalled, input_name, live_summary, run_live
from cli.commands.common import (
    add_learner_arguments,
    add_viewer_arguments,
    description,
    int_in_range,
    learner_options,
    rehearsal_summary,
    seed_int,
    session_viewer,
    viewer_requested,
)
from cli.commands.run_arm import add_hardware_arguments
from twin.task import MAX_EPISODE_STEPS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train the robot with one simulated subject (one session)",
        description=description(__doc__),
    )
    p.add_argument("--board", default="open", help="walled or open (default: open)")
    p.add_argument("--method", default="evl", help="evl, bayes, fixed or oracle (a bound: held at the subject's intended goal) (default: evl)")
    p.add_argument("--subject", type=int_in_range(0, 10_000), default=0, help="subject index (default: 0)")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write")
    add_live_arguments(p)
    add_learner_arguments(p)
    # Defaults stay with learning.study.session.SessionConfig; importing it here would load
    # torch for every twin command.
    p.add_argument("--iterations", type=int_in_range(1, 1000), help="most training episodes (default: 15)")
    p.add_argument("--steps", type=int_in_range(1, MAX_EPISODE_STEPS),
                   help=f"control steps per episode, at most {MAX_EPISODE_STEPS} (default: the profile's, 800 or 400)")
    p.add_argument(
        "--profile", choices=("simulation", "physical"), default="simulation",
        help="Table I's column: simulation (0.05 s, 800 steps; default) or physical (0.1 s, 400 steps, "
        "horizon 256, minibatch 128, entropy 0.04)",
    )
    # Training runs as fast as it goes; the view fast-forwards (frames drop, never the run).
    add_viewer_arguments(p, pace=False)
    add_hardware_arguments(p)
    p.set_defaults(func=main)


def _config(args: argparse.Namespace):
    """The session's :class:`~learning.study.session.SessionConfig` from the arguments."""
    from learning.agent.ppo import ppo_profile
    from learning.study.session import SessionConfig

    ppo = ppo_profile(args.profile)
    steps = args.steps if args.steps is not None else ppo.episode_steps
    lengths = {"iterations": args.iterations, "steps": steps, "validation_steps": steps}
    return SessionConfig(
        args.board, args.method, args.subject, seed=args.seed, ppo=ppo, **learner_options(args),
        **{k: v for k, v in lengths.items() if v is not None},
    )


def _hardware(args: argparse.Namespace, config):
    """With ``--backend can|kinova``: the hardware run's configuration, checked; else None."""
    if args.backend == "sim":
        return None
    from cli.commands.run_arm import HardwareArgumentError, hardware_config

    if viewer_requested(args):
        raise HardwareArgumentError(f"twin train --backend {args.backend} has no viewer yet; leave out --meshcat and --meshcat-url.")
    return hardware_config(args, config.ppo.control_timestep, person=("subject", args.subject), steps=config.steps)


def _run(args: argparse.Namespace, config, hardware, on_episode):
    """The session on the twin, or with a hardware configuration on the arm."""
    if hardware is not None:
        from learning.study.arm_session import run_arm_session
        from robots.mico.bus import favour_io_threads

        favour_io_threads()
        return run_arm_session(config, hardware, args.out, on_episode=on_episode)
    from learning.study.session import run_session

    with session_viewer(args) as viewer_factory:
        return run_session(config, args.out, on_episode=on_episode, viewer_factory=viewer_factory)


def main(args: argparse.Namespace) -> int:
    check_gamepad_map(args, args.human)
    if args.human is not None:
        return live_main(args)
    from tqdm import tqdm

    from learning.study.folder import check_session_folder
    from learning.study.metrics import episode_text, metric_text
    from twin.outputs import holding_folder

    config = _config(args)
    hardware = _hardware(args, config)  # a bad hardware option ends here, one line
    check_session_folder(args.out, config, live=False)
    # Checked and held before the progress bar starts: a second train into it is refused.
    with holding_folder(args.out, "Session folder"), tqdm(total=config.iterations + 1, unit="episode") as bar:
        def report(row: dict) -> None:
            bar.set_postfix(U=metric_text(row), stopped=row["stopped"])
            bar.update(1)

        result = _run(args, config, hardware, report)
        bar.total = bar.n  # a subject who stopped early ends the bar there
        bar.refresh()
    print(
        f"{len(result.iterations)} training episodes"
        + (" (the subject stopped)" if result.to_json()["stopped"] else "")
        + f", {result.wall_seconds:.0f} s; validation: {episode_text(result.validation)}; "
        + (f"{rehearsal_summary([result.to_json()])}; " if config.rehearsal_steps else "")
        + f"wrote {args.out}"
    )
    return 0


def live_main(args: argparse.Namespace) -> int:
    """``twin train --human``: one live session, paused or finished; with ``--backend
    can|kinova`` on the arm, the person's input giving its buttons only."""
    from learning.study.folder import check_session_folder
    from twin.outputs import holding_folder

    config = _config(args)
    hardware = _hardware(args, config)  # a bad hardware option ends here, one line
    check_session_folder(args.out, config, live=True)
    # Held from before the person's first episode: a second session into it is refused.
    with holding_folder(args.out, "Session folder"):
        result = run_live(args, config, args.out, {"input": input_name(args.human)}, hardware=hardware)
    print(live_summary(result), flush=True)
    exit_as_signalled(result)
    return 0
