"""Two methods compared subject by subject, pooled over several runs of the experiment.

Subject ``k`` of the population drawn with seed ``s`` is the same person for every
method, so the fair comparison of methods ``a`` and ``b`` is the paired difference of
their validation metrics, ``a - b`` per (seed, subject), here pooled over the
``results.json`` of any number of ``twin experiment`` runs (each run one seed)::

    sessions = load_sessions(["run_s0/results.json", "run_s1/results.json"])
    rows = paired_differences(sessions, "evl", "bayes")

Each row gives both means, the mean difference and its standard error (the standard
deviation of the differences over the square root of their number), so whether a gap
as large as the paper's is within the noise can be read off, and a two-sided sign test.

The fall rule (docs/experiment.md) holds: a pair in which one method's episode fell is a
loss of that method (in the "better" count and the sign test) and is left out of the mean
difference; a pair in which both fell is left out of both. Falls are counted per method.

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

from scipy import stats

from learning.errors import InvalidParameterError
from learning.study.experiment import BETTER, goal_error, paired_outcome
from learning.study.metrics import goal_jump
from learning.study.session import SessionConfig

# Metrics compared (docs/experiment.md's endpoints): the final U of the last training
# episode and of the validation, the validation's goal error, its Table II metrics, the
# training episodes before the subject stopped and the goal's jump between them.
POOLED_METRICS: tuple[str, ...] = (
    "U_last", "U", "goal_error", "L", "delta", "sigma", "phi", "iterations", "goal_jump",
)
_LOWER_IS_BETTER = {name for name, sign in BETTER.items() if sign < 0} | {
    "U_last", "goal_error", "iterations", "goal_jump",
}
# Which episode's fall fails a metric: the last training episode's, the validation's, or
# none (the session's own measures).
_FELL_KEY = {"U_last": "last_fell", **{name: "fell" for name in (*BETTER, "goal_error")}}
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
        a_better: Subjects for whom ``a`` is strictly better (a fall of ``b``'s counts).
        subjects: Subjects judged: both with a finite value, or exactly one fallen.
        skipped: Subjects both ran whose value (of ``a`` or ``b``) is NaN or infinite, left out.
        a_fell: Pairs decided by a fall of ``a``'s episode alone (a loss of ``a``).
        b_fell: Pairs decided by a fall of ``b``'s alone.
        both_fell: Pairs in which both fell, left out.
        sign_p: Two-sided sign test of ``a`` better against ``b`` better (ties left out).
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
    a_fell: int = 0
    b_fell: int = 0
    both_fell: int = 0
    sign_p: float = float("nan")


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
            missing += [] if isinstance(session.get("iterations"), list) and session["iterations"] else ["iterations"]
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
            fell_key = _FELL_KEY.get(metric)
            fa = np.array([bool(fell_key and first[k][fell_key]) for k in common])
            fb = np.array([bool(fell_key and second[k][fell_key]) for k in common])
            x = np.array([first[k][metric] for k in common])
            y = np.array([second[k][metric] for k in common])
            finite = np.isfinite(x) & np.isfinite(y) & ~fa & ~fb
            skipped = int(np.sum(~finite & ~fa & ~fb))
            sign = -1 if metric in _LOWER_IS_BETTER else 1
            outcomes = [
                o for o in (paired_outcome(x[i], y[i], fa[i], fb[i], sign) for i in range(len(common)))
                if o is not None
            ]
            if not outcomes:
                continue
            wins, losses = sum(o > 0 for o in outcomes), sum(o < 0 for o in outcomes)
            d = x[finite] - y[finite]
            rows.append(PairedDifference(
                board=board, metric=metric,
                mean_a=float(x[finite].mean()) if d.size else float("nan"),
                mean_b=float(y[finite].mean()) if d.size else float("nan"),
                difference=float(d.mean()) if d.size else float("nan"),
                standard_error=float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan"),
                a_better=int(wins), subjects=len(outcomes), skipped=skipped,
                a_fell=int(np.sum(fa & ~fb)), b_fell=int(np.sum(fb & ~fa)), both_fell=int(np.sum(fa & fb)),
                sign_p=float(stats.binomtest(wins, wins + losses).pvalue) if wins + losses else float("nan"),
            ))
    if not rows:
        methods = sorted({m for _, m in values})
        raise InvalidParameterError(
            f"No subject ran both {a!r} and {b!r} on one board with finite metrics; the sessions "
            f"have methods {methods}."
        )
    return rows


def _number(value: float, spec: str) -> str:
    """``value`` formatted by ``spec``; "-" where there is none (NaN: one pair for a
    standard error, every pair decided by a fall for a mean, every pair a tie for the sign
    test)."""
    return format(value, spec) if np.isfinite(value) else "-"


def markdown(rows: Sequence[PairedDifference], a: str, b: str) -> str:
    """The rows as a Markdown table."""
    lines = [
        f"| Board | Metric | {a} | {b} | {a} - {b} (± standard error) | {a} better | sign test p "
        f"| fell: {a} only / {b} only / both |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        falls = f"{r.a_fell} / {r.b_fell} / {r.both_fell}" if r.metric in _FELL_KEY else "-"
        lines.append(
            f"| {r.board} | {r.metric} | {_number(r.mean_a, '.3g')} | {_number(r.mean_b, '.3g')} | "
            f"{_number(r.difference, '+.3g')} ± {_number(r.standard_error, '.2g')} | "
            f"{r.a_better}/{r.subjects} | {_number(r.sign_p, '.2g')} | {falls} |"
        )
    lines += [
        "",
        "Means and differences over the pairs in which neither episode fell; a pair in which "
        "one fell is a loss of that method (the fall rule, docs/experiment.md). U_last: the "
        "last training episode's final U; U: the validation's.",
    ]
    skipped = [f"{r.board} {r.metric} {r.skipped}" for r in rows if r.skipped]
    if skipped:
        lines.append("")
        lines.append(f"Left out, subjects with a NaN or infinite value: {', '.join(skipped)}.")
    return "\n".join(lines) + "\n"


def _key(session: dict[str, Any]) -> tuple:
    config = session["config"]
    return config["board"], int(config["seed"]), int(config["subject"])


def _metrics(session: dict[str, Any]) -> dict[str, float]:
    validation, last = session["validation"], session["iterations"][-1]
    # JSON null (failed by a fall, or not computable) counts as NaN; falls are flagged.
    row: dict[str, Any] = {
        name: float("nan") if validation[name] is None else float(validation[name]) for name in BETTER
    }
    row["U_last"] = float("nan") if last["U"] is None else float(last["U"])
    row["goal_error"] = goal_error(validation)
    row["iterations"] = float(len(session["iterations"]))
    row["goal_jump"] = goal_jump(session["iterations"])
    row["fell"], row["last_fell"] = bool(validation.get("fell")), bool(last.get("fell"))
    return row
