"""Argument types and the viewer options shared by the ``twin`` subcommands."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from twin.observers import StepObserver

# The scene camera the viewer starts from (assets/mjcf/room.xml), aimed at the board.
VIEW_CAMERA = "perspective"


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


positive_int = _int_at_least(1, "a positive integer")
non_negative_int = _int_at_least(0, "an integer >= 0")


def _finite_float(name: str, valid: Callable[[float], bool]):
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


non_negative_float = _finite_float("a finite number >= 0", lambda value: value >= 0)
positive_float = _finite_float("a finite number > 0", lambda value: value > 0)
share = _finite_float("a share in [0, 1]", lambda value: 0 <= value <= 1)


def add_learner_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the learner's options of a session: ``--no-goal-frame``, ``--policies``,
    ``--posterior-memory``, ``--rehearsal-steps`` and ``--reward-shape``."""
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
        "--posterior-memory", type=non_negative_int, metavar="K",
        help="earlier episodes the SMBI posterior learns from, of the 50 remembered "
        "(default: all; 0: the latest episode's posterior only, the features keep the history)",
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
        "posterior_memory": args.posterior_memory, "rehearsal_steps": args.rehearsal_steps,
        "reward_shape": args.reward_shape,
    }
    return {k: v for k, v in given.items() if v is not None}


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
    """Adds the meshcat viewer's options: ``--meshcat``, ``--meshcat-url`` and, for a live
    run (``live``), the overlay switches and (``pace``, for loops that do not pace
    themselves) ``--view-speed``."""
    group = parser.add_argument_group("viewer (meshcat, in a browser)")
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--meshcat", action="store_true",
        help="start a local meshcat server, print its URL and show the twin there",
    )
    where.add_argument(
        "--meshcat-url", metavar="tcp://HOST:PORT", type=zmq_url,
        help="show the twin on a meshcat-server running elsewhere "
        "(start it there with: meshcat-server --zmq-url tcp://0.0.0.0:6000)",
    )
    if not live:
        return
    group.add_argument("--no-reward-overlay", action="store_true", help="do not draw the reward map on the board")
    group.add_argument("--no-goal-overlay", action="store_true", help="do not draw the human's intended goal")
    if not pace:
        return
    group.add_argument(
        "--view-speed", type=non_negative_float, default=1.0, metavar="FACTOR",
        help="with a viewer, pace the run to FACTOR simulated seconds per wall-clock second "
        "(default: 1, real time; 0: as fast as it goes)",
    )


def viewer_requested(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "meshcat", False) or getattr(args, "meshcat_url", None))


def make_viewer(args: argparse.Namespace, env) -> list[StepObserver]:
    """The viewer observers the arguments ask for (none without ``--meshcat``/``--meshcat-url``).

    Starts the viewer on ``env`` (a :func:`twin.load` environment) and prints its URL;
    with ``--view-speed`` > 0 a :class:`twin.viewer.RealtimePacer` follows it. A task
    reward with ``values`` (nx, ny) and a ``grid`` (``x_range``, ``y_range``), such as
    :class:`learning.reward.RewardMap`, is drawn on the board; the goal marker follows
    ``env.task.human.intended_goal``. The caller closes the observers when done.
    """
    if not viewer_requested(args):
        return []
    from twin.viewer import MeshcatViewer, RealtimePacer

    task, model = env.task, env.physics.model.ptr
    viewer = MeshcatViewer(
        model,
        zmq_url=args.meshcat_url,
        show_reward=not args.no_reward_overlay,
        show_goal=not args.no_goal_overlay,
        goal_source=lambda: task.human.intended_goal,
        **board_view(model, task.info),
    )
    reward = task.reward_fn
    if hasattr(reward, "values") and hasattr(reward, "grid"):
        viewer.set_reward_map(reward.values, [reward.grid.x_range, reward.grid.y_range])
    print(f"meshcat: open {viewer.web_url}", flush=True)
    observers: list[StepObserver] = [viewer]
    if getattr(args, "view_speed", 0) > 0:
        observers.append(RealtimePacer(args.view_speed))
    return observers


def board_view(model, info) -> dict:
    """The viewer's start view of a board scene: from :data:`VIEW_CAMERA` (where the
    scene has it) towards the board; keyword arguments of the viewer's scene."""
    import mujoco

    has_camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, VIEW_CAMERA) >= 0
    return {"camera": VIEW_CAMERA if has_camera else None, "target": info.p_world_board}
