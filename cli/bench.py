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
    "learning.bench:bench_evl",
    "learning.bench:bench_rehearsal",
    "twin.bench.teleop:bench_teleop",
    "twin.bench.camera:bench_tracker",
    "twin.bench.meshcat:bench_meshcat",
)


def resolve(entry: str) -> Callable[[], Mapping[str, float]]:
    module, func = entry.split(":")
    return getattr(importlib.import_module(module), func)


def run_all(only: set[str] | None = None) -> dict[str, float]:
    """Runs every figure function (or those whose entry names match ``only``)."""
    results: dict[str, float] = {}
    for entry in FIGURES:
        if only and not any(o in entry for o in only):
            continue
        results.update(resolve(entry)())
    return results
