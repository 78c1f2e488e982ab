"""Argument types and the viewer options shared by the ``twin`` subcommands."""

from __future__ import annotations

import argparse
import contextlib
import math
import re
from typing import TYPE_CHECKING, Any, Callable, Iterator

from twin.errors import Terminated

if TYPE_CHECKING:
    from twin.observers import StepObserver


# Seeds go to numpy's legacy RandomState too, which takes 0..2**32 - 1.
SEED_MAX = 2**32 - 1
# int() and float() also read "1_0" and the digits of other scripts ("١٠", "１"); an
# argument is plain ASCII decimal, as it is written in the help and the docs.
_DECIMAL_INT = re.compile(r"[+-]?[0-9]{1,30}")


def int_in_range(low: int, high: int):
    """An argument type: a decimal integer of ASCII digits in [``low``, ``high``]."""
    name = f"an integer in {low}..{high}"

    def parse(text: str) -> int:
        if not _DECIMAL_INT.fullmatch(text.strip()):
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}")
        value = int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected {name}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


seed_int = int_in_range(0, SEED_MAX)


_UNSET = object()  # an option not given on the command line, where None has a meaning


def posterior_memory(text: str) -> int | None:
    """An argument type: an integer >= 0, or ``all`` (None: every remembered episode)."""
    if text == "all":
        return None
    try:
        return int_in_range(0, 10**6)(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0 or 'all', got {text!r}") from None


def finite_float(name: str, valid: Callable[[float], bool]):
    """An argument type: a finite float for which ``valid`` holds; ``name`` describes the
    valid values in the error (e.g. "a finite number > 0")."""

    def parse(text: str) -> float:
        try:
            if not text.isascii() or "_" in text:
                raise ValueError(text)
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


def description(doc: str) -> str:
    """A command's ``--help`` description from its module docstring: the first line
    without the leading ``twin CMD``: and without RST markup (the help is plain text)."""
    line = doc.strip().splitlines()[0]
    line = re.sub(r"^``[^`]*``:\s*", "", line).replace("``", "")
    return line[:1].upper() + line[1:]


def add_learner_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the learner's options of a session: ``--no-goal-frame``, ``--goal-step``,
    ``--climb-from``, ``--policies``, ``--memory``, ``--posterior-memory``,
    ``--rehearsal-steps``, ``--reward-shape`` and ``--arbitration``."""
    parser.add_argument(
        "--no-goal-frame", dest="goal_frame", action="store_false",
        help="show evl/bayes policies the plain observation, not the ball relative "
        "to the reward map's peak (the ablation)",
    )
    parser.add_argument(
        "--goal-step", type=positive_float, metavar="M",
        help="after each map the evl/bayes goal climbs to the map's highest cell within M "
        "metres of where it is (default: it jumps to the map's peak)",
    )
    parser.add_argument(
        "--climb-from", metavar="goal|ball",
        help="where that climb starts after each map: goal (where the goal was) or ball (where "
        "the partner left the ball, the episode's mean position) (default: goal)",
    )
    parser.add_argument(
        "--policies", metavar="DIR",
        help="folder of the pretrained policies to start from, fixed_BOARD.zip as "
        "scripts/pretrain_fixed.py --out writes them (default: assets/policies)",
    )
    parser.add_argument(
        "--memory", type=int_in_range(0, 10**6), metavar="K",  # the session checks it against the grid's budget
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
        "--rehearsal-steps", type=rehearsal_steps, metavar="N",
        help="after each evl/bayes episode, N twin steps of PPO with a partner model fitted "
        "on the episodes so far (default: 0, off; at most 200000)",
    )
    parser.add_argument(
        "--reward-shape", metavar="SHAPE",
        help="how the learner sees each reward map: log (rescaled logarithmically) or eq10 "
        "(Eq. 10's shape, rescaled linearly) (default: log)",
    )
    parser.add_argument(
        "--arbitration", metavar="off|confidence",
        help="off: the robot leads; confidence: evl/bayes blend their command with a follower "
        "of the partner's push, leading as their goal posterior narrows (default: off)",
    )


def learner_options(args: argparse.Namespace) -> dict:
    """The learner's options given on the command line, by their config field names."""
    given = {
        "goal_frame": args.goal_frame, "goal_step": args.goal_step, "climb_from": args.climb_from,
        "policies": _given_policies(args.policies),
        "memory": args.memory, "rehearsal_steps": args.rehearsal_steps,
        "reward_shape": args.reward_shape, "arbitration": args.arbitration,
    }
    options = {k: v for k, v in given.items() if v is not None}
    if args.posterior_memory is not _UNSET:
        options["posterior_memory"] = args.posterior_memory  # None is "all"
    return options


def _given_policies(folder: str | None) -> str | None:
    """``--policies``, None if it names the default folder: a study run without the option
    and one naming assets/policies are one configuration (and resume each other)."""
    import os

    from assets import ASSETS_DIR

    try:
        default = folder is not None and os.path.samefile(folder, ASSETS_DIR / "policies")
    except OSError:  # missing: refused later with the session's own message
        default = False
    return None if default else folder


def rehearsal_summary(sessions: list[dict]) -> str:
    """How many twin steps the sessions rehearsed and how long that took, as one phrase."""
    rows = [row for s in sessions for row in s["iterations"]]
    steps = sum(row.get("rehearsal_steps", 0) for row in rows)
    seconds = sum(row.get("rehearsal_seconds", 0.0) for row in rows)
    return f"rehearsal: {steps} twin steps in {seconds:.0f} s"


def checked(target: str) -> Callable[[str], Any]:
    """The check ``"module:function"`` as an argparse type: imported on first use (so
    building the parser loads nothing heavy), its project error a one-line usage error."""

    def convert(text: str) -> Any:
        import importlib

        from robots.errors import ProjectError

        module, name = target.split(":")
        try:
            return getattr(importlib.import_module(module), name)(text)
        except ProjectError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return convert


zmq_url = checked("twin.viewer.connection:check_zmq_url")
_check_rehearsal_steps = checked("learning.agent.rehearsal:check_rehearsal_steps")


def rehearsal_steps(text: str) -> int:
    """An argument type: ``--rehearsal-steps``, checked against the rehearsal's one bound."""
    # Text that is no decimal integer goes to the check as it is, so its message is the same.
    return _check_rehearsal_steps(int(text) if _DECIMAL_INT.fullmatch(text.strip()) else text)


def meshcat_host(text: str) -> str:
    """An address of this machine to serve the meshcat page on (checked by binding to it)."""
    import ipaddress
    import socket

    try:
        family = socket.AF_INET6 if ipaddress.ip_address(text).version == 6 else socket.AF_INET
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid address {text!r}; give an IP address of this machine: 127.0.0.1 (this machine "
            f"only), 0.0.0.0 (every interface) or one interface's address"
        ) from None
    try:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.bind((text, 0))
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"{text} is no address of this machine ({exc.strerror}); give 127.0.0.1 (this machine "
            f"only), 0.0.0.0 (every interface) or one interface's address"
        ) from None
    return text


def add_viewer_arguments(parser: argparse.ArgumentParser, *, live: bool = True, pace: bool = True) -> None:
    """Adds the meshcat viewer's options: ``--meshcat``, ``--meshcat-url``, ``--meshcat-host``,
    ``--keep-open``, ``--view`` and, for a live run (``live``), the preset, the overlay
    switches and (``pace``, for loops that do not pace themselves) ``--view-speed``."""
    from twin.viewer.options import PRESETS, VIEWS

    group = parser.add_argument_group("viewer (meshcat, in a browser; docs/viewer.md)")
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--meshcat", action="store_true",
        help="start a local meshcat server, print its URL and show the twin there; the page "
        "(port 7000 or the next free one) is served on 127.0.0.1 only, unless --meshcat-host "
        "opens it; the server ends with this command",
    )
    where.add_argument(
        "--meshcat-url", metavar="tcp://HOST:PORT", type=zmq_url,
        help="show the twin on a meshcat-server running elsewhere "
        "(start it there with: meshcat-server --zmq-url tcp://0.0.0.0:6000)",
    )
    group.add_argument(
        "--meshcat-host", metavar="ADDR", type=meshcat_host, default="127.0.0.1",
        help="with --meshcat, serve the page (HTTP and its websocket) on ADDR: 0.0.0.0 for "
        "every interface, so that other machines can watch (not steer), or one address of "
        "this machine (default: 127.0.0.1, this machine only); the command port stays on "
        "127.0.0.1, and the printed URL names the address a browser elsewhere would use",
    )
    group.add_argument(
        "--view", choices=VIEWS, default=None,
        help="the page's start view: perspective, top (the board from above), side (the arm "
        "from the side) or person (from the person's edge); the page's buttons switch between "
        "them (default: perspective; a participant's page: person)",
    )
    if not live:
        return
    group.add_argument(
        "--keep-open", action="store_true",
        help="with --meshcat, keep the local server and page up after the run ends (Ctrl-C to leave)",
    )
    group.add_argument(
        "--view-preset", choices=sorted(PRESETS), default="experimenter",
        help="experimenter: everything (default); participant: the board, ball, arm, hand and "
        "the episode's status, nothing of the robot's reward map, goals or commands",
    )
    group.add_argument("--no-reward-overlay", action="store_true", help="do not draw the reward map on the board")
    group.add_argument("--no-goal-overlay", action="store_true", help="do not draw the intended and the policy's goal")
    group.add_argument("--no-hud", action="store_true", help="do not draw the heads-up line")
    group.add_argument("--no-trail", action="store_true", help="do not draw the ball's trail")
    group.add_argument("--no-force-arrow", action="store_true", help="do not draw the grip force arrow")
    group.add_argument(
        "--show-collision", action="store_true",
        help="also draw the collision geometry (every geom that takes part in contacts, any group) as orange wireframes",
    )
    group.add_argument(
        "--contacts", action="store_true",
        help="draw the contact points (red dots) and their contact forces (red bars), sized to the board: the ball's weight is 0.4 of its half-width",
    )
    if not pace:
        return
    group.add_argument(
        "--view-speed", type=non_negative_float, default=1.0, metavar="FACTOR",
        help="with a viewer, pace the run to FACTOR simulated seconds per wall-clock second "
        "(default: 1, real time; 0: as fast as it goes)",
    )


def viewer_requested(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "meshcat", False) or getattr(args, "meshcat_url", None))


def viewer_options(args: argparse.Namespace):
    """The one :class:`twin.viewer.ViewerOptions` of the command line: the preset, then the
    switches that turn its parts off (or collisions and contacts on)."""
    from twin.viewer.options import preset

    options = preset(getattr(args, "view_preset", "experimenter"), view=getattr(args, "view", None) or "perspective")
    off = {
        "reward_map": "no_reward_overlay", "goals": "no_goal_overlay", "hud": "no_hud",
        "trail": "no_trail", "grip_arrow": "no_force_arrow",
    }
    changes = {field: False for field, flag in off.items() if getattr(args, flag, False)}
    changes.update(
        zmq_url=getattr(args, "meshcat_url", None), host=getattr(args, "meshcat_host", "127.0.0.1"),
        keep_open=bool(getattr(args, "keep_open", False)),
        collision=options.collision or bool(getattr(args, "show_collision", False)),
        contacts=options.contacts or bool(getattr(args, "contacts", False)),
    )
    return options.replace(**changes)


@contextlib.contextmanager
def session_viewer(args: argparse.Namespace, participant: bool = False) -> Iterator[Callable | None]:
    """For ``twin train``/``experiment``: a picklable factory of the viewer a session hands
    its environments to (:func:`twin.viewer.board_viewer` on the server the arguments name),
    or None without a viewer. With ``--meshcat`` the local server is started here, outlives
    the sessions' viewers, and with ``--keep-open`` the page stays up after the block.

    ``participant``: the page is the one the person at the board sees (a live session),
    so it shows the board, the ball, the arm, the hand and the session's status, never the
    robot's reward map, goals or commands: those overlays are off whatever the switches say.
    With ``--experimenter-page`` a second local server shows everything, for the experimenter.
    """
    if not viewer_requested(args):
        yield None
        return
    import functools

    from twin.viewer import MeshcatConnection, board_viewer
    from twin.viewer.options import ViewerOptions

    options = viewer_options(args)
    if participant:  # the person's page: the participant preset, whatever the switches say
        chosen = ("zmq_url", "host", "keep_open") + (("view",) if getattr(args, "view", None) else ())
        options = ViewerOptions.participant(**{f: getattr(options, f) for f in chosen})
    connection = MeshcatConnection(options.zmq_url, host=options.host)
    experimenter = None
    try:
        print(f"meshcat: open {connection.web_url} (zmq {connection.zmq_url})", flush=True)
        shown = options.replace(zmq_url=connection.zmq_url)
        if participant and getattr(args, "experimenter_page", False):
            from twin.viewer.board import paired_viewer

            from twin.viewer.options import experimenter_page

            # Its own host, never the participant's: the map and goals would unblind.
            everything = experimenter_page(viewer_options(args), getattr(args, "experimenter_host", "127.0.0.1"))
            experimenter = MeshcatConnection(host=everything.host)
            print(f"meshcat: the experimenter's page (everything; not for the participant): {experimenter.web_url}", flush=True)
            everything = everything.replace(zmq_url=experimenter.zmq_url)
            yield functools.partial(paired_viewer, options=shown, other_options=everything)
        else:
            yield functools.partial(board_viewer, options=shown)
        if options.keep_open:
            keep_serving(connection)
    finally:
        connection.close()
        if experimenter is not None:
            experimenter.close()


def make_viewer(args: argparse.Namespace, env, pace: bool = True) -> list[StepObserver]:
    """The viewer observers the arguments ask for (none without ``--meshcat``/``--meshcat-url``).

    Starts a :func:`twin.viewer.board_viewer` on ``env`` (a :func:`twin.load` environment)
    and prints its URL; with ``--view-speed`` > 0 and ``pace`` a :class:`robots.pacing.Pacer`
    holds the run to that speed (a loop that keeps wall-clock time itself passes False). A reward map on the task is drawn on the board, and with
    ``--reward-map`` the saved map of that file. The caller closes the observers when
    done (:func:`viewing`).
    """
    if not viewer_requested(args):
        return []
    from robots.pacing import Pacer
    from twin.viewer import board_viewer, load_reward_map

    shown = load_reward_map(args.reward_map) if getattr(args, "reward_map", None) else None
    viewer = board_viewer(env, viewer_options(args))
    if shown is not None:
        viewer.set_reward_map(*shown)
    print(f"meshcat: open {viewer.web_url} (zmq {viewer.connection.zmq_url})", flush=True)
    observers: list[StepObserver] = [viewer]
    if pace and getattr(args, "view_speed", 0) > 0:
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
