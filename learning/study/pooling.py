"""Two methods compared subject by subject, pooled over several runs of the experiment.

Subject ``k`` of the population drawn with seed ``s`` is the same person for every
method, so the fair comparison of methods ``a`` and ``b`` is the paired difference of
their validation metrics, ``a - b`` per (seed, subject), here pooled over the
``results.json`` of any number of ``twin experiment`` runs (each run one seed)::

    sessions = load_sessions(["run_s0/results.json", "run_s1/results.json"])
    rows = paired_differences(sessions, "evl", "bayes")

Each row gives both means, the mean difference and its standard error (the standard
deviation of the differences over the square root of their number), so whether a gap
as large as the paper's is within the noise can be read off.

A session is named by its method and any learner option of its run that is not the
default (:func:`session_label`), e.g. ``bayes[posterior_memory=0]``, so a variant from a
run of its own pools against the other methods of the main runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from learning.errors import InvalidParameterError
from learning.study.experiment import BETTER, goal_error
from learning.study.session import SessionConfig

# Metrics compared: the validation's Table II metrics, its final U and goal error, and
# the number of training episodes before the subject stopped.
POOLED_METRICS: tuple[str, ...] = ("U", "L", "delta", "sigma", "phi", "goal_error", "iterations")
_LOWER_IS_BETTER = {name for name, sign in BETTER.items() if sign < 0} | {"goal_error", "iterations"}
# The options of a session that change the learner (not who or where it cooperates).
LEARNER_OPTIONS: tuple[str, ...] = (
    "goal_frame", "policies", "memory", "posterior_memory", "rehearsal_steps", "reward_shape",
)
# What a session's validation must hold to be compared (the Table II metrics, U, the goal).
_VALIDATION_KEYS: tuple[str, ...] = (*BETTER, "mu_x", "mu_y")
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(SessionConfig) if f.name in LEARNER_OPTIONS}


def session_label(config: dict[str, Any]) -> str:
    """The method, with the learner options that differ from the defaults in brackets."""
    changed = [
        f"{name}={config[name]}" for name in LEARNER_OPTIONS
        if name in config and config[name] != _DEFAULTS[name]
    ]
    return config["method"] + (f"[{','.join(changed)}]" if changed else "")


@dataclasses.dataclass(frozen=True)
class PairedDifference:
    """Method ``a`` against method ``b`` on one metric of one board.

    Attributes:
        board: The board.
        metric: One of :data:`POOLED_METRICS`.
        mean_a: Mean of ``a`` over the paired subjects.
        mean_b: Mean of ``b``.
        difference: Mean of ``a - b``.
        standard_error: Standard error of ``difference`` (NaN for one subject).
        a_better: Subjects for whom ``a`` is strictly better.
        subjects: Subjects both methods ran with a finite value of the metric.
        skipped: Subjects both ran whose value (of ``a`` or ``b``) is NaN or infinite, left out.
    """

    board: str
    metric: str
    mean_a: float
    mean_b: float
    difference: float
    standard_error: float
    a_better: int
    subjects: int
    skipped: int = 0


def load_sessions(paths: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """The sessions of ``twin experiment`` results files, in order.

    Raises:
        InvalidParameterError: If a file is missing, not JSON or holds no ``sessions``;
            or if two files ran the same (board, method, seed, subject).
    """
    if not paths:
        raise InvalidParameterError("Give at least one results.json of `twin experiment`.")
    sessions: list[dict[str, Any]] = []
    seen: dict[tuple, str] = {}
    for path in paths:
        if Path(path).is_dir():
            raise InvalidParameterError(f"{path} is a folder; give the results.json `twin experiment` wrote in it.")
        if not Path(path).is_file():
            raise InvalidParameterError(f"{path} does not exist; give a results.json of `twin experiment`.")
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
            runs = data["sessions"]
            keys = [_key(s) + (session_label(s["config"]),) for s in runs]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InvalidParameterError(
                f"{path} is not the results.json of `twin experiment` (a JSON object whose "
                f"'sessions' each have a 'config' with board, method, seed and subject): {exc!r}"
            ) from exc
        for session, key in zip(runs, keys):
            validation = session.get("validation")
            if isinstance(validation, dict):
                missing = [f"validation {m}" for m in _VALIDATION_KEYS if m not in validation]
            else:
                missing = ["validation"]
            missing += [] if isinstance(session.get("iterations"), list) else ["iterations"]
            if missing:
                raise InvalidParameterError(
                    f"{path}: the session of board {key[0]!r}, seed {key[1]}, subject {key[2]}, method "
                    f"{key[3]!r} has no {', '.join(missing)}; was it interrupted? Every session needs "
                    f"its validation ({', '.join(_VALIDATION_KEYS)}) and iterations."
                )
            if key in seen:
                raise InvalidParameterError(
                    f"{path} and {seen[key]} both ran board {key[0]!r}, seed {key[1]}, subject "
                    f"{key[2]}, method {key[3]!r}: pool runs of different seeds or learners."
                )
            seen[key] = str(path)
        sessions.extend(runs)
    return sessions


def paired_differences(
    sessions: Sequence[dict[str, Any]], a: str, b: str
) -> list[PairedDifference]:
    """``a - b`` on each of :data:`POOLED_METRICS`, per board, over the subjects both ran.

    ``a`` and ``b`` are :func:`session_label` names.

    Raises:
        InvalidParameterError: If no subject ran both methods; the message lists the
            methods the sessions have.
    """
    values: dict[tuple[str, str], dict[tuple, dict[str, float]]] = {}
    for s in sessions:
        values.setdefault((s["config"]["board"], session_label(s["config"])), {})[_key(s)] = _metrics(s)
    boards = sorted({board for board, _ in values})
    rows: list[PairedDifference] = []
    for board in boards:
        first, second = values.get((board, a), {}), values.get((board, b), {})
        common = sorted(set(first) & set(second))
        if not common:
            continue
        for metric in POOLED_METRICS:
            x = np.array([first[k][metric] for k in common])
            y = np.array([second[k][metric] for k in common])
            finite = np.isfinite(x) & np.isfinite(y)
            skipped = int(np.sum(~finite))
            if not finite.any():
                continue
            x, y = x[finite], y[finite]
            d = x - y
            sign = -1.0 if metric in _LOWER_IS_BETTER else 1.0
            rows.append(PairedDifference(
                board=board, metric=metric, mean_a=float(x.mean()), mean_b=float(y.mean()),
                difference=float(d.mean()),
                standard_error=float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan"),
                a_better=int(np.sum(sign * d > 0)), subjects=int(d.size), skipped=skipped,
            ))
    if not rows:
        methods = sorted({m for _, m in values})
        raise InvalidParameterError(
            f"No subject ran both {a!r} and {b!r} on one board with finite metrics; the sessions "
            f"have methods {methods}."
        )
    return rows


def markdown(rows: Sequence[PairedDifference], a: str, b: str) -> str:
    """The rows as a Markdown table."""
    lines = [
        f"| Board | Metric | {a} | {b} | {a} - {b} (± standard error) | {a} better |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.board} | {r.metric} | {r.mean_a:.3g} | {r.mean_b:.3g} | "
            f"{r.difference:+.3g} ± {r.standard_error:.2g} | {r.a_better}/{r.subjects} |"
        )
    skipped = [f"{r.board} {r.metric} {r.skipped}" for r in rows if r.skipped]
    if skipped:
        lines.append("")
        lines.append(f"Left out, subjects with a NaN or infinite value: {', '.join(skipped)}.")
    return "\n".join(lines) + "\n"


def _key(session: dict[str, Any]) -> tuple:
    config = session["config"]
    return config["board"], int(config["seed"]), int(config["subject"])


def _metrics(session: dict[str, Any]) -> dict[str, float]:
    validation = session["validation"]
    # JSON null (a metric that could not be computed) counts as NaN, left out with a count.
    row = {name: float("nan") if validation[name] is None else float(validation[name]) for name in BETTER}
    row["goal_error"] = goal_error(validation)
    row["iterations"] = float(len(session["iterations"]))
    return row
