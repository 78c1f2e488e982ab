"""Argument types and the viewer options shared by the ``twin`` subcommands."""

from __future__ import annotations

import argparse
import contextlib
import math
from typing import TYPE_CHECKING, Callable, Iterator

if TYPE_CHECKING:
    from twin.observers import StepObserver


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread (cli.main) so that a command unwinds as after Ctrl-C."""


def _int_at_least(minimum: int, name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {name}, got {value}")
        return value

    parse.__name__ = name.replace(" ", "_")
    return parse


def int_in_range(low: int, high: int):
    """An argument type: an integer in [``low``, ``high``]."""
    name = f"an integer in {low}..{high}"

    def parse(text: str) -> int:
        value = _int_at_least(low, name)(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"expected {name}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


positive_int = _int_at_least(1, "a positive integer")
non_negative_int = _int_at_least(0, "an integer >= 0")


_UNSET = object()  # an option not given on the command line, where None has a meaning


def posterior_memory(text: str) -> int | None:
    """An argument type: an integer >= 0, or ``all`` (None: every remembered episode)."""
    if text == "all":
        return None
    try:
        return non_negative_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0 or 'all', got {text!r}") from None


def finite_float(name: str, valid: Callable[[float], bool]):
    """An argument type: a finite float for which ``valid`` holds; ``name`` describes the
    valid values in the error (e.g. "a finite number > 0")."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
        if not (math.isfinite(value) and valid(value)):
            raise argparse.ArgumentTypeError(f"expected {name}, got {value}")
        return value

    parse.__name__ = name.replace(" ", "_")
    return parse


non_negative_float = finite_float("a finite number >= 0", lambda value: value >= 0)
positive_float = finite_float("a finite number > 0", lambda value: value > 0)
share = finite_float("a share in [0, 1]", lambda value: 0 <= value <= 1)


def add_learner_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the learner's options of a session: ``--no-goal-frame``, ``--policies``,
    ``--memory``, ``--posterior-memory``, ``--rehearsal-steps`` and ``--reward-shape``."""
    parser.add_argument(
        "--no-goal-frame", dest="goal_frame", action="store_false",
        help="show evl/bayes policies the plain observation, not the ball relative "
        "to the reward map's peak (the ablation)",
    )
    parser.add_argument(
        "--policies", metavar="DIR",
        help="folder of the pretrained policies to start from, fixed_BOARD.zip as "
        "scripts/pretrain_fixed.py --out writes them (default: assets/policies)",
    )
    parser.add_argument(
        "--memory", type=non_negative_int, metavar="K",
        help="earlier episodes the EVL model remembers besides the latest (default: 50; "
        "0: the latest-only ablation, posterior and features from the latest episode alone)",
    )
    parser.add_argument(
        "--posterior-memory", type=posterior_memory, metavar="K|all",
        help="earlier episodes the SMBI posterior learns from, of those remembered (default: "
        "0, the paper's methods: bayes is the latest episode's posterior, evl adds H1-H4 over "
        "the history; all: the full-memory ablation)", default=_UNSET,
    )
    parser.add_argument(
        "--rehearsal-steps", type=non_negative_int, metavar="N",
        help="after each evl/bayes episode, N twin steps of PPO with a partner model fitted "
        "on the episodes so far (default: 0, off; at most 200000)",
    )
    parser.add_argument(
        "--reward-shape", metavar="SHAPE",
        help="how the learner sees each reward map: log (rescaled logarithmically) or eq10 "
        "(Eq. 10's shape, rescaled linearly) (default: log)",
    )


def learner_options(args: argparse.Namespace) -> dict:
    """The learner's options given on the command line, by their config field names."""
    given = {
        "goal_frame": args.goal_frame, "policies": args.policies,
        "memory": args.memory, "rehearsal_steps": args.rehearsal_steps,
        "reward_shape": args.reward_shape,
    }
    options = {k: v for k, v in given.items() if v is not None}
    if args.posterior_memory is not _UNSET:
        options["posterior_memory"] = args.posterior_memory  # None is "all"
    return options


def rehearsal_summary(sessions: list[dict]) -> str:
    """How many twin steps the sessions rehearsed and how long that took, as one phrase."""
    rows = [row for s in sessions for row in s["iterations"]]
    steps = sum(row.get("rehearsal_steps", 0) for row in rows)
    seconds = sum(row.get("rehearsal_seconds", 0.0) for row in rows)
    return f"rehearsal: {steps} twin steps in {seconds:.0f} s"


def zmq_url(text: str) -> str:
    from twin.viewer.connection import check_zmq_url
    from twin.viewer.errors import ViewerError

    try:
        return check_zmq_url(text)
    except ViewerError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_viewer_arguments(parser: argparse.ArgumentParser, *, live: bool = True, pace: bool = True) -> None:
    """Adds the meshcat viewer's options: ``--meshcat``, ``--meshcat-url``, ``--keep-open``
    and, for a live run (``live``), the overlay switches and (``pace``, for loops that do not
    pace themselves) ``--view-speed``."""
    group = parser.add_argument_group("viewer (meshcat, in a browser; docs/viewer.md)")
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--meshcat", action="store_true",
        help="start a local meshcat server, print its URL and show the twin there; its web page "
        "(port 7000 or the next free one) is served on every network interface, so any machine "
        "that reaches this one can watch (not steer); its command port stays on 127.0.0.1",
    )
    where.add_argument(
        "--meshcat-url", metavar="tcp://HOST:PORT", type=zmq_url,
        help="show the twin on a meshcat-server running elsewhere "
        "(start it there with: meshcat-server --zmq-url tcp://0.0.0.0:6000)",
    )
    if not live:
        return
    group.add_argument(
        "--keep-open", action="store_true",
        help="with --meshcat, keep the local server and page up after the run ends (Ctrl-C to leave)",
    )
    group.add_argument("--no-reward-overlay", action="store_true", help="do not draw the reward map on the board")
    group.add_argument("--no-goal-overlay", action="store_true", help="do not draw the intended and the policy's goal")
    group.add_argument("--no-hud", action="store_true", help="do not draw the heads-up line")
    group.add_argument("--no-trail", action="store_true", help="do not draw the ball's trail")
    group.add_argument("--no-force-arrow", action="store_true", help="do not draw the grip force arrow")
    if not pace:
        return
    group.add_argument(
        "--view-speed", type=non_negative_float, default=1.0, metavar="FACTOR",
        help="with a viewer, pace the run to FACTOR simulated seconds per wall-clock second "
        "(default: 1, real time; 0: as fast as it goes)",
    )


def viewer_requested(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "meshcat", False) or getattr(args, "meshcat_url", None))


@contextlib.contextmanager
def session_viewer(args: argparse.Namespace) -> Iterator[Callable | None]:
    """For ``twin train``/``experiment``: a picklable factory of the viewer a session hands
    its environments to (:func:`twin.viewer.board_viewer` on the server the arguments name),
    or None without a viewer. With ``--meshcat`` the local server is started here, outlives
    the sessions' viewers, and with ``--keep-open`` the page stays up after the block."""
    if not viewer_requested(args):
        yield None
        return
    import functools

    from twin.viewer import MeshcatConnection, board_viewer

    connection = MeshcatConnection(args.meshcat_url)
    try:
        print(f"meshcat: open {connection.web_url} (zmq {connection.zmq_url})", flush=True)
        yield functools.partial(board_viewer, zmq_url=connection.zmq_url, **viewer_options(args))
        if args.keep_open:
            keep_serving(connection)
    finally:
        connection.close()


def viewer_options(args: argparse.Namespace) -> dict:
    """The overlay switches of ``args`` as :class:`twin.viewer.MeshcatViewer` keywords."""
    return {
        "show_reward": not args.no_reward_overlay,
        "show_goal": not args.no_goal_overlay,
        "show_hud": not args.no_hud,
        "show_trail": not args.no_trail,
        "show_force": not args.no_force_arrow,
    }


def make_viewer(args: argparse.Namespace, env) -> list[StepObserver]:
    """The viewer observers the arguments ask for (none without ``--meshcat``/``--meshcat-url``).

    Starts a :func:`twin.viewer.board_viewer` on ``env`` (a :func:`twin.load` environment)
    and prints its URL; with ``--view-speed`` > 0 a :class:`robots.pacing.Pacer` holds the
    run to that speed. A reward map on the task is drawn on the board, and with
    ``--reward-map`` the saved map of that file. The caller closes the observers when
    done (:func:`viewing`).
    """
    if not viewer_requested(args):
        return []
    from robots.pacing import Pacer
    from twin.viewer import board_viewer, load_reward_map

    shown = load_reward_map(args.reward_map) if getattr(args, "reward_map", None) else None
    viewer = board_viewer(env, args.meshcat_url, **viewer_options(args))
    if shown is not None:
        viewer.set_reward_map(*shown)
    print(f"meshcat: open {viewer.web_url} (zmq {viewer.connection.zmq_url})", flush=True)
    observers: list[StepObserver] = [viewer]
    if getattr(args, "view_speed", 0) > 0:
        observers.append(Pacer(env.control_timestep() / args.view_speed))
    return observers


@contextlib.contextmanager
def viewing(args: argparse.Namespace, observers: list) -> Iterator[list]:
    """Closes ``observers`` at the end of the block; after a block that ended normally,
    with ``--keep-open``, first keeps the local server and page up until Ctrl-C."""
    try:
        yield observers
        connection = next((o.connection for o in observers if hasattr(o, "connection")), None)
        if connection is not None and getattr(args, "keep_open", False):
            for observer in observers:
                if hasattr(observer, "flush"):
                    observer.flush()
            keep_serving(connection)
    finally:
        for observer in observers:
            observer.close()


def keep_serving(connection) -> None:
    """Waits until Ctrl-C (or the local server's end) while the page stays up; returns at
    once for a remote server, which keeps the scene by itself.

    Raises:
        ViewerError: If the local server stops by itself.
    """
    from twin.viewer import ViewerError

    if connection.server is None:
        print(f"meshcat: the scene stays on the server at {connection.zmq_url}", flush=True)
        return
    try:
        print(f"meshcat: keeping {connection.web_url} open; press Ctrl-C to leave", flush=True)
        code = connection.server.wait()
    except Terminated:
        raise
    except KeyboardInterrupt:
        return
    raise ViewerError(f"The local meshcat server stopped (exit code {code}).")
