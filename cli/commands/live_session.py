"""What ``twin train --human`` and ``twin participant`` share: the live input and its session."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

from cli.commands.common import checked, meshcat_host
from control.teleop.inputs import INPUT_FORMS, InputSpec

if TYPE_CHECKING:  # the hardware modules load only for a session on the arm
    from twin.hardware.run import HardwareConfig

input_spec = checked("control.teleop.inputs:parse_input")
MAX_GAMEPAD_MAP_BYTES = 64 * 1024  # a map is a few hundred bytes
GAMEPAD_MAP_HINT = "give a JSON gamepad map (docs/participants.md, The gamepad map)"


def read_gamepad_map(path: str):
    """The :class:`control.teleop.gamepad_map.GamepadMap` in the JSON file ``path``, checked.

    Raises:
        InputFileError, InputError: (one line) the file is not a readable JSON file, or
            names an unknown entry, button, action or axis (the valid ones listed).
    """
    import json

    from control.errors import InputError
    from control.teleop.gamepad_map import parse_gamepad_map
    from twin.inputs import read_input_file

    data = read_input_file(path, "Gamepad map", MAX_GAMEPAD_MAP_BYTES, GAMEPAD_MAP_HINT)
    try:
        value = json.loads(data)
    except ValueError as exc:
        raise InputError(f"Gamepad map {path!r} is not JSON ({exc}); {GAMEPAD_MAP_HINT}.") from None
    return parse_gamepad_map(value, f"Gamepad map {path!r}")


def add_gamepad_map_argument(parser: argparse.ArgumentParser) -> None:
    """Adds ``--gamepad-map FILE``."""
    parser.add_argument(
        "--gamepad-map", type=checked(f"{__name__}:read_gamepad_map"), metavar="FILE",
        help="a JSON file of which gamepad buttons do what and which axes tilt the board "
        "(docs/participants.md; default: Start ready, A done, Y keep, X re-record, Select pause, left stick)",
    )


def check_gamepad_map(args: argparse.Namespace, spec: InputSpec | None) -> None:
    """Refuses ``--gamepad-map`` for an input that is not a gamepad (before anything is written)."""
    if getattr(args, "gamepad_map", None) is not None and (spec is None or spec.kind != "gamepad"):
        from control.errors import InputError

        given = "no live input" if spec is None else f"input {spec.kind}"
        raise InputError(f"--gamepad-map is for a gamepad's buttons and axes, given {given}; give the input as gamepad[:DEVICE] or leave --gamepad-map out.")


def input_name(spec: InputSpec) -> str:
    """The input as the recordings name it (``udp:127.0.0.1:9000``, ``gamepad``)."""
    if spec.kind == "udp":
        return f"udp:{spec.host}:{spec.port}"
    return f"gamepad:{spec.device}" if spec.device else spec.kind


def add_live_arguments(parser: argparse.ArgumentParser, required: bool = False, flag: str = "--human") -> None:
    """Adds the person's input (``--human`` or ``--input``)."""
    parser.add_argument(
        flag, dest="human", type=input_spec, required=required, metavar="|".join(INPUT_FORMS),
        help="a person holds the human's edge live: keyboard (this terminal), "
        "gamepad[:/dev/input/eventN] (evdev) or udp:[HOST:]PORT (udp:PORT listens on 127.0.0.1 "
        "only); SPACE / Start: ready, G / A: the ball is where I want it, R / X: discard the "
        "episode in play and play it again, q / Ctrl-C: pause",
    )
    add_gamepad_map_argument(parser)
    parser.add_argument(
        "--experimenter-page", action="store_true",
        help="with --meshcat or --meshcat-url, a second local meshcat page for the experimenter with "
        "everything the participant's page leaves out (reward map, goals, heads-up line); "
        "never show it to the participant",
    )
    parser.add_argument(
        "--experimenter-host", metavar="ADDR", type=meshcat_host, default="127.0.0.1",
        help="serve the experimenter's page on ADDR (default: 127.0.0.1, this machine only, "
        "whatever --meshcat-host opens the participant's page to)",
    )


@contextlib.contextmanager
def opened_input(spec: InputSpec, gamepad_map=None) -> Iterator[tuple[Any, Any]]:
    """The person's input (a gamepad with ``gamepad_map``) and where its buttons come
    from, closed at the end.

    A UDP sender has no buttons: the terminal's keyboard gives them if there is one
    (else a live sender counts as ready).
    """
    from control.teleop.inputs import open_input
    from control.teleop.keyboard import KeyboardHuman

    human = open_input(spec, gamepad_map)
    keys = human
    try:
        if spec.kind == "udp":
            keys = KeyboardHuman() if sys.stdin.isatty() else None
        yield human, keys
    finally:
        if keys is not None and keys is not human:
            keys.close()
        human.close()


@contextlib.contextmanager
def live_place(args: argparse.Namespace, config, hardware: HardwareConfig | None = None) -> Iterator[Any]:
    """Where the live session runs, as :class:`learning.study.live.LiveOptions`: the twin
    with its viewer, or with a hardware configuration the arm
    (:func:`learning.study.arm_session.live_on_arm`), open until the end."""
    if hardware is None:
        from cli.commands.common import session_viewer
        from learning.study.live import LiveOptions

        with session_viewer(args, participant=True) as viewer_factory:
            yield LiveOptions(viewer_factory=viewer_factory)
        return
    from learning.study.arm_session import live_on_arm
    from robots.mico.bus import favour_io_threads

    favour_io_threads()  # the CAN I/O thread gets the interpreter within 1 ms
    with live_on_arm(config, hardware) as place:
        yield place


def run_live(
    args: argparse.Namespace, config, out: str | Path, extra: dict[str, Any], screen=None,
    hardware: HardwareConfig | None = None,
):
    """Runs (or continues) the live session ``config`` into ``out`` with the person at
    ``args.human``, on the twin or with a hardware configuration
    (:class:`twin.hardware.run.HardwareConfig`) on the arm; returns its
    :class:`learning.study.live.LiveResult`.

    On the arm the person's hand holds the board's edge: their input gives its buttons
    only, its commands are sent nowhere.
    """
    from learning.study.live import LiveSession
    from twin.realtime.episode_status import StatusScreen
    from twin.realtime.teleop import stop_on_signals

    # The input first: a port in use ends the run before the arm is enabled.
    with opened_input(args.human, args.gamepad_map) as (human, keys), live_place(args, config, hardware) as place:
        options = dataclasses.replace(place, keys=keys, screen=screen or StatusScreen(sys.stdout), extra=extra)
        session = LiveSession(config, out, human, options)
        where = "" if hardware is None else f" on the arm (--backend {args.backend})"
        buttons = "" if hardware is None else ", its buttons only (the hand holds the board; its commands go nowhere)"
        print(
            f"live session on the {config.board} board ({config.method}){where}, input: {human.source}{buttons}"
            + (" (continuing)" if session.resuming else ""),
            flush=True,
        )
        # Ctrl-C pauses (the episode ends at its next step; on the arm the run then stops
        # the arm as it closes); a second Ctrl-C interrupts (the arm stops at once).
        with stop_on_signals(human):
            return session.run()


def datagrams_text(record: dict[str, Any]) -> str:
    """``; 12 of 400 datagrams dropped (10 malformed or stale, 2 by the kernel)`` for a UDP
    input that lost any; else empty."""
    counts = record.get("datagrams") or {}
    kernel = counts.get("kernel_dropped", 0)
    refused = counts.get("received", 0) - counts.get("accepted", 0)
    if not refused and not kernel:
        return ""
    return (
        f"; {refused + kernel} of {counts.get('received', 0) + kernel} datagrams dropped "
        f"({refused} malformed or stale, {kernel} by the kernel)"
    )


def live_summary(result) -> str:
    """One line: what the session did and where it is."""
    r = result.record
    if not result.finished:
        return (
            f"paused after {len(r['iterations'])} training episodes "
            f"({len(r['discarded'])} kept out of learning)"
            + (f": {result.reason}" if result.reason else "; run the same command to continue")
            + f"{datagrams_text(r)}; wrote {result.out_dir}"
        )
    from learning.study.metrics import episode_text

    waits = r["waits_s"]
    return (
        f"{len(r['iterations'])} training episodes"
        + (f" (stopped after episode {r['stopped_at']})" if r["stopped"] else "")
        + f"; validation: {episode_text(r['validation'])}"
        + (f"; wait between episodes at most {max(waits):.2f} s" if waits else "")
        + f"{datagrams_text(r)}; wrote {result.out_dir}"
    )


def exit_as_signalled(result) -> None:
    """A session paused by Ctrl-C or SIGTERM ends as ``twin run`` and ``teleop`` do (exit 130,
    143), its folder saved whole; one paused by q (or by itself) ends normally."""
    if not result.paused:
        return
    if result.stopped_by == "Ctrl-C":
        raise KeyboardInterrupt
    if result.stopped_by == "SIGTERM":
        from twin.errors import Terminated

        raise Terminated
