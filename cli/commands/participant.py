"""``twin participant``: one person of a study with people meets every method, in a balanced order.

    twin participant --id P07 --board walled --input gamepad --out STUDY [--iterations K] [--steps N]

The person (known by a pseudonym only) cooperates with each method in their row of a
balanced Latin square (:mod:`learning.study.participants`), with a pause between methods.
STUDY gathers the participants in the layout of ``twin experiment`` (one table over all of
them; ``twin compare STUDY/results.json`` and scripts/study_summary.py read it). q or
Ctrl-C pauses; the same command continues where the person stopped. docs/participants.md
says how to run a study.
"""

from __future__ import annotations

import argparse

from cli.commands.common import (
    add_learner_arguments,
    add_viewer_arguments,
    checked,
    int_in_range,
    learner_options,
    seed_int,
)
from twin.task import MAX_EPISODE_STEPS
from cli.commands.live_session import add_live_arguments, check_gamepad_map, exit_as_signalled, input_name, opened_input


pseudonym = checked("learning.study.participants:check_participant_id")


def register(subparsers: argparse._SubParsersAction) -> None:
    from cli.commands.common import description  # plain text: --help shows no RST markup

    p = subparsers.add_parser(
        "participant",
        help="run one person of a study with people (every method, balanced order)",
        description=description(__doc__),
    )
    p.add_argument("--id", required=True, type=pseudonym, metavar="PSEUDONYM",
                   help="the participant's pseudonym: 1-4 letters then their number, e.g. P07 (no names)")
    p.add_argument("--board", default="walled", help="walled or open (default: walled)")
    p.add_argument("--methods", nargs="+", metavar="METHOD", help="methods (default: evl bayes fixed)")
    add_live_arguments(p, required=True, flag="--input")
    p.add_argument("--out", required=True, metavar="STUDY", help="the study folder (new, or this study's)")
    p.add_argument("--iterations", type=int_in_range(1, 1000), help="most training episodes per method (default: 15)")
    p.add_argument("--steps", type=int_in_range(1, MAX_EPISODE_STEPS), help="control steps of 0.05 s per episode (default: 800)")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    add_learner_arguments(p)
    add_viewer_arguments(p, pace=False)
    p.set_defaults(func=main)


def participant_config(args: argparse.Namespace):
    """The :class:`~learning.study.participants.ParticipantStudyConfig` the arguments ask for."""
    from learning.study.participants import ParticipantStudyConfig

    lengths = {"iterations": args.iterations, "steps": args.steps, "validation_steps": args.steps}
    given = {"methods": args.methods and tuple(args.methods), "seed": args.seed, **lengths}
    # The learner's options keep their None ("--posterior-memory all"): learner_options
    # leaves out only those not given.
    return ParticipantStudyConfig(args.board, **{k: v for k, v in given.items() if v is not None}, **learner_options(args))


def main(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learning.study.participants import check_participant_number, check_study, known_participants
    from twin.outputs import holding_folder

    name, number = args.id
    check_gamepad_map(args, args.human)
    config = participant_config(args)
    out = Path(args.out)
    # The study is held by one participant's command at a time (its results.json is over
    # all of them); every check before anything is written: a refused run leaves no trace.
    with holding_folder(out, "Study folder"):
        check_study(out, config)
        check_participant_number(known_participants(out), name, number)
        return _run_parts(args, config, out, name, number)


def _run_parts(args: argparse.Namespace, config, out: Path, name: str, number: int) -> int:
    """Runs the participant's parts not yet finished, in their order; 0 when paused or done."""
    import sys

    from cli.commands.common import session_viewer
    from learning.study.experiment import session_dir
    from learning.study.folder import finished_session
    from learning.study.live import LiveOptions, LiveSession
    from learning.study.participants import method_order, open_study, register_participant, write_study_results
    from twin.realtime.episode_status import StatusScreen
    from twin.realtime.teleop import stop_on_signals

    order = method_order(number, config.methods)
    screen = StatusScreen(sys.stdout)
    with opened_input(args.human, args.gamepad_map) as (human, keys), session_viewer(args, participant=True) as viewer_factory:
        open_study(out, config)
        register_participant(out, name, number, config.methods)
        print(f"participant {name}: {len(order)} parts on the {config.board} board, input: {human.source}", flush=True)
        with stop_on_signals(human):
            for part, method in enumerate(order, start=1):
                session = config.session(method, number)
                folder = session_dir(out, session)
                if finished_session(folder, session) is not None:
                    continue
                screen.say(f"part {part} of {len(order)}: take a break if you like; the next part starts when you are ready")
                extra = {"participant": name, "input": input_name(args.human), "order": list(order), "part": part}
                options = LiveOptions(keys=keys, screen=screen, viewer_factory=viewer_factory, extra=extra)
                live = LiveSession(session, folder, human, options)
                result = live.run()
                if not result.finished:
                    write_study_results(out, config)
                    why = f": {result.reason}" if result.reason else ""
                    screen.say(f"paused in part {part} of {len(order)}{why}; the same command continues; wrote {out}")
                    exit_as_signalled(result)
                    return 0
    report = write_study_results(out, config)
    print((out / "table.md").read_text(), end="")
    print(f"participant {name} finished all {len(order)} parts; {len(report['sessions'])} sessions in {out}")
    return 0
