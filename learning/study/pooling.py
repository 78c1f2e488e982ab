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
from learning.study.experiment import BETTER, RESULTS_FORMAT, RESULTS_VERSION, goal_error, paired_outcome
from learning.study.metrics import goal_jump
from learning.study.session import SessionConfig
from twin.inputs import MiB, check_json_depth, read_input_file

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
    "goal_frame", "goal_step", "climb_from", "policies", "memory", "posterior_memory",
    "rehearsal_steps", "reward_shape", "arbitration",
)
# What a session's validation must hold to be compared (the Table II metrics, U, the goal).
_VALIDATION_KEYS: tuple[str, ...] = (*BETTER, "mu_x", "mu_y")
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(SessionConfig) if f.name in LEARNER_OPTIONS}
# A results.json is about 10 kB per session.
MAX_RESULTS_BYTES = 256 * MiB
# Nesting of [ and { in a results.json (it needs about 6); deeper is refused before parsing.
MAX_RESULTS_DEPTH = 64
# The keys every results.json has held, also those written before it named its format.
_RESULTS_KEYS = ("config", "table", "sessions")
_HINT = "give a results.json of `twin experiment`"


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
    """The sessions of ``twin experiment`` results files (or ``twin train``'s
    ``session.json``, one session each), in order.

    Raises:
        InvalidParameterError: If a file is missing, not JSON or holds no ``sessions``;
            or if two files ran the same (board, method, seed, subject).
    """
    if not paths:
        raise InvalidParameterError("Give at least one results.json of `twin experiment`.")
    sessions: list[dict[str, Any]] = []
    seen: dict[tuple, str] = {}
    given: list[str | os.PathLike[str]] = []
    for path in paths:
        if Path(path).is_dir():
            raise InvalidParameterError(f"{path} is a folder; give the results.json `twin experiment` wrote in it.")
        text = read_input_file(path, "Results file", MAX_RESULTS_BYTES, _HINT, InvalidParameterError)
        twice = next((other for other in given if os.path.samefile(other, path)), None)
        if twice is not None:
            same = "is given twice" if os.fspath(twice) == os.fspath(path) else f"is the same file as {twice}"
            raise InvalidParameterError(f"{path} {same}; give each results.json once.")
        given.append(path)
        check_json_depth(text, f"Results file {str(path)!r}", MAX_RESULTS_DEPTH, InvalidParameterError)
        try:
            data = json.loads(text)
            # A session.json of `twin train` (on the twin or the arm) is one session.
            one_session = isinstance(data, dict) and "sessions" not in data and "config" in data
            if not one_session:
                _check_format(path, data)
            runs = [data] if one_session else data["sessions"]
            keys = [_checked_key(path, s["config"]) + (session_label(s["config"]),) for s in runs]
        except (ValueError, KeyError, TypeError) as exc:
            if isinstance(exc, InvalidParameterError):
                raise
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
            where = f"{path}: the session of board {key[0]!r}, seed {key[1]}, subject {key[2]}, method {key[3]!r}"
            if missing:
                raise InvalidParameterError(
                    f"{where} has no {', '.join(missing)}; was it interrupted? Every session needs "
                    f"its validation ({', '.join(_VALIDATION_KEYS)}) and iterations."
                )
            odd = [f"{m} {validation[m]!r}" for m in _VALIDATION_KEYS if not _number_or_null(validation[m])]
            if odd:
                raise InvalidParameterError(
                    f"{where} has validation {', '.join(odd)}; each metric is a number (or null where "
                    "it could not be computed)."
                )
            if key in seen:
                raise InvalidParameterError(
                    f"{path} and {seen[key]} both ran board {key[0]!r}, seed {key[1]}, subject "
                    f"{key[2]}, method {key[3]!r}: pool runs of different seeds or learners."
                )
            seen[key] = str(path)
        sessions.extend(runs)
    return sessions


def _paired_row(
    board: str, metric: str, first: dict[tuple, dict[str, float]], second: dict[tuple, dict[str, float]],
    common: list[tuple],
) -> PairedDifference | None:
    """``first - second`` on ``metric`` over the ``common`` subjects of ``board``, the fall
    rule applied; None where no pair is judged and none left out."""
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
    nan = float("nan")
    if not outcomes:  # a row only for the note of left-out subjects, not drawn in the table
        return PairedDifference(
            board=board, metric=metric, mean_a=nan, mean_b=nan, difference=nan, standard_error=nan,
            a_better=0, subjects=0, skipped=skipped, a_fell=0, b_fell=0, both_fell=0, sign_p=nan,
        ) if skipped else None
    wins, losses = sum(o > 0 for o in outcomes), sum(o < 0 for o in outcomes)
    d = x[finite] - y[finite]
    return PairedDifference(
        board=board, metric=metric,
        mean_a=float(x[finite].mean()) if d.size else nan,
        mean_b=float(y[finite].mean()) if d.size else nan,
        difference=float(d.mean()) if d.size else nan,
        standard_error=float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else nan,
        a_better=int(wins), subjects=len(outcomes), skipped=skipped,
        a_fell=int(np.sum(fa & ~fb)), b_fell=int(np.sum(fb & ~fa)), both_fell=int(np.sum(fa & fb)),
        sign_p=float(stats.binomtest(wins, wins + losses).pvalue) if wins + losses else nan,
    )


def paired_differences(
    sessions: Sequence[dict[str, Any]], a: str, b: str
) -> list[PairedDifference]:
    """``a - b`` on each of :data:`POOLED_METRICS`, per board, over the subjects both ran.

    ``a`` and ``b`` are :func:`session_label` names.

    Raises:
        InvalidParameterError: If no subject ran both methods; the message lists the
            methods the sessions have.
    """
    if a == b:
        raise InvalidParameterError(f"Compare two different methods; got {a!r} twice (e.g. --methods evl bayes).")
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
            row = _paired_row(board, metric, first, second, common)
            if row is not None:
                rows.append(row)
    if not any(r.subjects for r in rows):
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
        if not r.subjects:
            continue
        falls = f"{r.a_fell} / {r.b_fell} / {r.both_fell}" if r.metric in _FELL_KEY else "-"
        # One subject has no standard error; "n/a", not a number that looks measured.
        error = _number(r.standard_error, ".2g") if r.subjects > 1 else "n/a"
        lines.append(
            f"| {r.board} | {r.metric} | {_number(r.mean_a, '.3g')} | {_number(r.mean_b, '.3g')} | "
            f"{_number(r.difference, '+.3g')} ± {error} | "
            f"{r.a_better}/{r.subjects} | {_number(r.sign_p, '.2g')} | {falls} |"
        )
    lines += [
        "",
        "Means and differences over the pairs in which neither episode fell; a pair in which "
        "one fell is a loss of that method (the fall rule, docs/experiment.md). U_last: the "
        "last training episode's final U; U: the validation's.",
    ]
    skipped = [f"{r.board} {r.metric} {r.skipped}" + ("" if r.subjects else " (all)") for r in rows if r.skipped]
    if skipped:
        lines.append("")
        lines.append(f"Left out, subjects with a NaN or infinite value: {', '.join(skipped)}.")
    if any(r.subjects == 1 for r in rows):
        lines.append("")
        lines.append("n/a: one subject, no standard error.")
    return "\n".join(lines) + "\n"


def other_methods(sessions: Sequence[dict[str, Any]], a: str, b: str) -> str:
    """A line naming the methods of ``sessions`` besides ``a`` and ``b`` (not compared),
    e.g. a rehearsal variant; "" if there are none."""
    counts: dict[str, int] = {}
    for s in sessions:
        label = session_label(s["config"])
        if label not in (a, b):
            counts[label] = counts.get(label, 0) + 1
    if not counts:
        return ""
    listed = ", ".join(f"{label} ({n} session{'s' * (n != 1)})" for label, n in sorted(counts.items()))
    return f"Not compared: {listed}; name two of them with --methods A B.\n"


def _check_format(path: str | os.PathLike[str], data: Any) -> None:
    """A results.json names :data:`RESULTS_FORMAT` and a version this reads (older ones name neither)."""
    if not isinstance(data, dict):
        raise InvalidParameterError(f"{path} holds a JSON {type(data).__name__}, not the object of a results.json; {_HINT}.")
    if "format" not in data:
        lacking = [key for key in _RESULTS_KEYS if key not in data]
        if lacking:
            raise InvalidParameterError(
                f"{path} names no format and lacks {', '.join(lacking)}; a results.json names format "
                f"{RESULTS_FORMAT!r} (or, written before it did, holds {', '.join(_RESULTS_KEYS)}); {_HINT}."
            )
    found, version = data.get("format", RESULTS_FORMAT), data.get("version", 1)
    if found != RESULTS_FORMAT:
        raise InvalidParameterError(f"{path} has format {found!r}; expected {RESULTS_FORMAT!r}; {_HINT}.")
    if not (isinstance(version, int) and not isinstance(version, bool) and 1 <= version <= RESULTS_VERSION):
        raise InvalidParameterError(
            f"{path} has version {version!r}; this twin reads results.json version 1..{RESULTS_VERSION}."
        )


def _number_or_null(value: Any) -> bool:
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))


def _checked_key(path: str | os.PathLike[str], config: Any) -> tuple:
    """:func:`_key` of a session's ``config``, whose board and method are names and seed and subject integers."""
    kinds = {"board": str, "method": str, "seed": int, "subject": int}
    odd = [
        f"{name} {config.get(name)!r}" for name, kind in kinds.items()
        if not isinstance(config.get(name), kind) or isinstance(config.get(name), bool)
    ] if isinstance(config, dict) else [f"config {config!r}"]
    if not odd:
        odd = [f"{name} {config[name]!r}" for name in ("seed", "subject") if config[name] < 0]
    if odd:
        raise InvalidParameterError(
            f"{path}: a session has {', '.join(odd)} in its config; board and method are names, "
            "seed and subject integers >= 0."
        )
    return _key({"config": config})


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
