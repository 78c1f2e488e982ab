"""The ``twin`` command line: one subcommand per job.

Each command lives in its own module, which provides
``register(subparsers) -> None``; the parser it adds sets ``func=handler`` where
``handler(args) -> int`` returns the exit code. Errors of the project's packages (all
derive from :class:`robots.errors.ProjectError`) end the command with one line on stderr
and exit code 2, as does an ``OSError`` (a full disk, a permission, a device gone: the
machine's state, named with its file). SIGTERM ends a command as Ctrl-C does (exit 143), so
its ``finally`` blocks run: a local meshcat server it started is closed.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import signal
import sys
import threading
from typing import Sequence

from twin.errors import Terminated, raise_terminated
from robots.errors import ProjectError

# Modules that register subcommands, in the order `twin --help` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "cli.commands.run",
    "cli.commands.bench",
    "cli.commands.emulate_arm",
    "cli.commands.evl_plot",
    "cli.commands.teleop",
    "cli.commands.train",
    "cli.commands.participant",
    "cli.commands.experiment",
    "cli.commands.compare",
    "cli.commands.calibrate_camera",
    "cli.commands.replay",
    "cli.commands.export",
)


def one_line(exc: BaseException) -> str:
    """The error's message on one line (a message from a library may span several)."""
    return "; ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def os_error_line(exc: OSError) -> str:
    """An ``OSError`` as one line: its reason and the file(s) it names."""
    names = [repr(str(n)) for n in (exc.filename, exc.filename2) if n is not None]
    reason = exc.strerror or one_line(exc) or type(exc).__name__
    return f"{reason}: {' -> '.join(names)}." if names else f"{reason}."


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twin",
        description="MuJoCo twin of a Kinova MICO and a person cooperating on a ball-on-board task.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


@contextlib.contextmanager
def _sigterm_unwinds():
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # the command's usage, not the top level's: the option was given to it
        subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        subparsers.choices[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        with _sigterm_unwinds():
            return int(args.func(args) or 0)
    except ProjectError as exc:  # the root of every package's errors
        code, line = 2, f"error: {one_line(exc)}"
    except OSError as exc:
        code, line = 2, f"error: {os_error_line(exc)}"
    except Terminated:
        code, line = 143, "terminated"
    except KeyboardInterrupt:
        code, line = 130, "interrupted"
    # What the command left behind goes now, with the exception's frames, so that its
    # warnings (python-can's "bus was not properly shut down") stand above the last line.
    gc.collect()
    print(f"twin {args.command}: {line}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
