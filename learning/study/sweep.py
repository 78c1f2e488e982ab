"""The experiment over several seeds in one run, and the methods compared over all of them.

Each seed draws its own population, so a sweep over ``seeds`` pools ``len(seeds)`` times
the subjects of one experiment into the paired comparison of :mod:`learning.study.pooling`.
All seeds' sessions share one engine and one progress bar. Outputs in the sweep folder::

    sweep.json        the configuration without the seed (written first)
    seed_S/           one experiment folder per seed (see learning.study.experiment)
    pooled.md         per method pair, ``twin compare``'s table over all seeds
    pooled.json       the same rows as JSON

A sweep folder resumes like an experiment folder; more seeds may be added later.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Sequence

from learning.errors import InvalidParameterError
from learning.study.experiment import PAIRS, EngineOptions, ExperimentConfig, run_studies
from learning.study.pooling import (
    PairedDifference,
    load_sessions,
    markdown,
    paired_differences,
    session_label,
)
from learning.study.folder import as_json, check_folder, claim_folder
from twin.outputs import write_atomic, write_json_atomic

SWEEP_FILE = "sweep.json"


def seed_dir(out: Path, seed: int) -> Path:
    return out / f"seed_{seed}"


def run_sweep(
    config: ExperimentConfig,
    seeds: Sequence[int],
    out_dir: str | os.PathLike[str],
    engine: EngineOptions = EngineOptions(),
) -> dict[str, Any]:
    """Runs ``config`` once per seed into ``out_dir/seed_S``, then pools the comparison.

    Args:
        config: The experiment (its ``seed`` is ignored).
        seeds: Distinct seeds.
        out_dir: The sweep folder: new, empty, or an earlier sweep of ``config``.
        engine: Where the sessions run, how many at a time (one engine for every seed).

    Returns:
        The contents of ``pooled.json``.

    Raises:
        InvalidParameterError: If ``seeds`` is empty or repeats a seed.
        StudyFolderError: If ``out_dir`` or a seed's folder holds something else.
    """
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise InvalidParameterError(f"A sweep needs distinct seeds, at least one; got {seeds}.")
    out = Path(out_dir)
    shared = _without_seed(config)
    check_folder(out, SWEEP_FILE, shared)
    studies = [(dataclasses.replace(config, seed=s), seed_dir(out, s)) for s in seeds]
    run_studies(studies, engine, ready=lambda: claim_folder(out, SWEEP_FILE, shared))
    pooled = pool_seeds(out, seeds, config.methods)
    write_json_atomic(out / "pooled.json", pooled)
    write_atomic(out / "pooled.md", pooled_markdown(pooled).encode("utf-8"))
    return pooled


def pool_seeds(out: Path, seeds: Sequence[int], methods: Sequence[str]) -> dict[str, Any]:
    """The paired differences of each method pair of :data:`PAIRS` that ``methods`` has.

    A sweep with learner options of its own (an ablation) names its sessions by them,
    ``evl[memory=0]`` (:func:`~learning.study.pooling.session_label`); ``labels`` maps each
    method to that name, and the tables use it.
    """
    sessions = load_sessions([seed_dir(out, s) / "results.json" for s in seeds])
    labels = {s["config"]["method"]: session_label(s["config"]) for s in sessions}
    pairs = {
        f"{a}-{b}": [dataclasses.asdict(row) for row in paired_differences(sessions, labels[a], labels[b])]
        for a, b in PAIRS if a in methods and b in methods
    }
    return {"seeds": list(seeds), "labels": labels, "pairs": pairs}


def pooled_markdown(pooled: dict[str, Any]) -> str:
    """``pooled.json`` as Markdown: one ``twin compare`` table per method pair."""
    seeds = ", ".join(str(s) for s in pooled["seeds"])
    lines = [f"# Paired comparison pooled over seeds {seeds}", ""]
    if not pooled["pairs"]:
        lines.append("No two of the methods form a pair of evl, bayes, fixed.")
    labels = pooled.get("labels", {})  # absent from the sweeps before ablations were named
    for pair, rows in pooled["pairs"].items():
        a, b = (labels.get(method, method) for method in pair.split("-"))
        lines += [f"## {a} - {b}", "", markdown([PairedDifference(**r) for r in rows], a, b)]
    return "\n".join(lines).rstrip("\n") + "\n"


def _without_seed(config: ExperimentConfig) -> dict[str, Any]:
    return {k: v for k, v in as_json(config).items() if k != "seed"}
