"""``twin bench``: the project's speed figures, one JSON object, one key per figure.

Each figure comes from a function in :data:`FIGURES` that returns a mapping of figure
names to numbers. Figures that are ratios are measured inside one function, in one run,
so the machine's state is the same for both sides of the ratio.
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping

# "module:function" entries; each function takes no argument and returns {name: value}.
FIGURES: tuple[str, ...] = (
    "twin.bench.loop:bench_loop",
    "robots.mico.bench:bench_can",
    "robots.mico.bench:bench_can_feedback",
    "robots.mico.kinova.bench:bench_kinova",
    "learning.bench:bench_can_learning",
    "learning.bench:bench_evl",
    "learning.bench:bench_rehearsal",
    "learning.bench:bench_live",
    "twin.bench.teleop:bench_teleop",
    "learning.grip_bench:bench_grip",
    "twin.bench.camera:bench_tracker",
    "twin.bench.meshcat:bench_meshcat",
    "twin.bench.export:bench_export",
)


def resolve(entry: str) -> Callable[[], Mapping[str, float]]:
    module, func = entry.split(":")
    return getattr(importlib.import_module(module), func)


def part_name(entry: str) -> str:
    """The part a figure entry measures, as ``twin bench --only`` names it: its module's
    last name (``twin.bench.loop`` -> loop), or for an area's ``bench`` module the
    function's name after ``bench_`` (``robots.mico.bench:bench_can`` -> can)."""
    module, func = entry.split(":")
    last = module.rsplit(".", 1)[-1]
    return func.removeprefix("bench_") if last == "bench" else last


def parts() -> list[str]:
    """The part names, in the order the figures run."""
    return [part_name(entry) for entry in FIGURES]


def run_all(only: set[str] | None = None) -> dict[str, float]:
    """Runs every figure function (or those of the parts named in ``only``).

    Raises:
        UnknownNameError: If a name in ``only`` is not one of :func:`parts`.
    """
    from twin.errors import UnknownNameError

    unknown = sorted(set(only or ()) - set(parts()))
    if unknown:
        raise UnknownNameError("bench part", " ".join(unknown), parts())
    results: dict[str, float] = {}
    for entry in FIGURES:
        if only and part_name(entry) not in only:
            continue
        results.update(resolve(entry)())
    return results
