"""The paper's experiment: every (board, method, subject) session, then Table II and the figures.

Each session (:func:`learning.study.session.run_session`) trains one simulated subject with one
method, then runs the validation episode with the policy frozen. Sessions run in
parallel, each on one CPU and one torch thread, in a process pool on this machine
(:mod:`learning.study.processes`) or as Ray tasks on a cluster (:mod:`learning.study.cluster`); one
progress bar counts the episodes of all.

The folder resumes (:mod:`learning.study.folder`): the configuration is written first,
each session's ``session.json`` last, so a run into the folder of an interrupted run of
the same configuration keeps its finished sessions and runs the rest.

Outputs in the experiment folder::

    experiment.json                         the configuration (written first)
    sessions/{board}/{method}/subject_NN/   one session folder each (see learning.study.session)
    results.json                            per-session metrics, Table II, final U, timing
    table.md                                Table II and the final U as Markdown
    figures/goal_traces.png                 Fig. 3c-d: (mu_x, mu_y) per iteration
    figures/specificity.png                 Fig. 3e-f: U per iteration, mean and spread
    figures/validation.png                  Fig. 6: validation trajectories over reward maps

Table II and the final ``U`` come from the validation episodes (one per subject), as
mean +- standard deviation over the subjects, next to :func:`goal_error` (how far the
validation's goal position is from where the subject meant the ball to go) and the final
U of the last training episode. The fall rule (docs/experiment.md) holds throughout: a
fallen episode's U, L, delta, sigma, phi and goal error are failed, left out of the means
and counted beside them, and in a pair of methods the one whose episode fell loses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from tqdm import tqdm

from learning.errors import InvalidParameterError, StudyEngineError
from learning.evl.reward import METHODS
from learning.study.metrics import gap_closed
from learning.study.session import SessionConfig, StudySchedule
from learning.study.folder import check_folder, claim_folder, finished_session, set_aside
from twin.outputs import write_atomic, write_json_atomic
from twin.scene import BOARDS

TABLE_METRICS: tuple[str, ...] = ("L", "delta", "sigma", "phi")
# The paper's Table II and final U (section V-A), for comparison.
PAPER_TABLE: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "walled": {
        "evl": {"L": (3.44, 0.34), "delta": (0.23, 0.06), "sigma": (48.66, 3.21), "phi": (0.68, 0.12)},
        "bayes": {"L": (4.84, 0.42), "delta": (0.16, 0.09), "sigma": (57.59, 4.56), "phi": (0.63, 0.19)},
        "fixed": {"L": (3.82, 0.67), "delta": (0.18, 0.07), "sigma": (53.79, 6.28), "phi": (0.45, 0.13)},
    },
    "open": {
        "evl": {"L": (2.14, 0.26), "delta": (0.40, 0.07), "sigma": (34.75, 4.69), "phi": (0.64, 0.17)},
        "bayes": {"L": (5.15, 0.37), "delta": (0.14, 0.05), "sigma": (50.82, 7.15), "phi": (0.59, 0.22)},
        "fixed": {"L": (4.78, 0.72), "delta": (0.11, 0.06), "sigma": (47.04, 6.84), "phi": (0.40, 0.16)},
    },
}
PAPER_FINAL_U: dict[str, dict[str, float]] = {
    "walled": {"evl": 141.0, "bayes": 165.0, "fixed": 193.0},
    "open": {"evl": 127.0, "bayes": 147.0, "fixed": 207.0},
}


@dataclasses.dataclass(frozen=True)
class ExperimentConfig(StudySchedule):
    """What the experiment runs.

    Attributes:
        boards: Boards, each of :data:`twin.scene.BOARDS`.
        methods: Methods, each of :data:`learning.evl.reward.METHODS`.
        subjects: Subjects per (board, method); subject k is the same person for every
            method (same index and seed).
        iterations: Most training episodes per session.
        steps: Control steps per training episode.
        validation_steps: Control steps of each validation episode.
        seed: Seeds the population and the sessions.
        goal_frame, goal_step, climb_from, policies, memory, posterior_memory, rehearsal_steps,
        reward_shape: As in
            :class:`learning.study.session.SessionConfig` (the schedule,
            :class:`learning.study.session.StudySchedule`).
    """

    boards: tuple[str, ...] = BOARDS
    methods: tuple[str, ...] = METHODS
    subjects: int = 15

    def __post_init__(self) -> None:
        if not self.boards or not self.methods or self.subjects < 1:
            raise InvalidParameterError(
                f"An experiment needs at least one board, one method and one subject; got {self!r}."
            )
        for name in ("boards", "methods"):
            given = list(getattr(self, name))
            repeated = sorted({v for v in given if given.count(v) > 1})
            if repeated:
                raise InvalidParameterError(
                    f"{name} must each be named once; {', '.join(map(repr, repeated))} given more than once "
                    f"(one session would be counted as several subjects)."
                )
        # Each session checks its board, method, options and the policies folder, so a bad
        # experiment stops here, before its output folder is made.
        self.sessions()

    @classmethod
    def quick(cls) -> ExperimentConfig:
        """A small version (2 subjects, 3 iterations of 20 s) that checks the whole pipeline."""
        return cls(subjects=2, iterations=3, steps=400, validation_steps=400)

    def sessions(self) -> list[SessionConfig]:
        """Every session, board by board and method by method: one template each, whose
        subjects differ in their index alone."""
        templates = [self.template(board, method) for board in self.boards for method in self.methods]
        return [dataclasses.replace(t, subject=subject) for t in templates for subject in range(self.subjects)]


def session_dir(out: Path, config: SessionConfig) -> Path:
    return out / "sessions" / config.board / config.method / f"subject_{config.subject:02d}"


def check_view_session(config: "ExperimentConfig", key: str) -> str:
    """Returns ``key`` if the experiment runs that session (:func:`session_key`).

    Raises:
        InvalidParameterError: Naming the sessions it does run.
    """
    keys = [session_key(s) for s in config.sessions()]
    if key not in keys:
        raise InvalidParameterError(
            f"The experiment runs no session {key!r}; it runs {', '.join(keys)} (BOARD/METHOD/SUBJECT)."
        )
    return key


def session_key(config: SessionConfig) -> str:
    """``BOARD/METHOD/SUBJECT``, as ``twin experiment --view-session`` names a session."""
    return f"{config.board}/{config.method}/{config.subject}"


def mean_std(values: Sequence[float | None]) -> tuple[float, float]:
    """Mean and (population) standard deviation of the values that are not failed (None,
    NaN); NaN for none."""
    a = np.array([np.nan if v is None else v for v in values], dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std())


def goal_error(row: dict[str, Any]) -> float:
    """Distance [m] from an episode's goal position (Eq. 11) to the subject's intended goal.

    Not one of the paper's metrics (its subjects could not say where they aimed); a
    simulated subject can, so this says whether the cooperation went where the human meant.
    """
    if row.get("intended_goal") is None or row.get("fell"):
        return float("nan")  # a fallen episode's goal error is failed (the fall rule)
    return float(np.hypot(row["mu_x"] - row["intended_goal"][0], row["mu_y"] - row["intended_goal"][1]))


def summarize(sessions: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Table II (L, delta, sigma, phi) and the final U per board and method, over subjects."""
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for s in sessions:
        board, method = s["config"]["board"], s["config"]["method"]
        table.setdefault(board, {}).setdefault(method, {"_rows": []})["_rows"].append(s)
    for board, methods in table.items():
        for method, cell in methods.items():
            rows = cell.pop("_rows")
            for name in (*TABLE_METRICS, "U"):
                cell[name] = mean_std([r["validation"][name] for r in rows])
            cell["U_last"] = mean_std([r["iterations"][-1]["U"] for r in rows])
            cell["last_fell"] = sum(bool(r["iterations"][-1]["fell"]) for r in rows)
            cell["goal_error"] = mean_std([goal_error(r["validation"]) for r in rows])
            cell["_u"] = [r["validation"]["U"] for r in rows]  # for the share of the gap
            cell["subjects"] = len(rows)
            cell["iterations"] = mean_std([len(r["iterations"]) for r in rows])
            cell["stopped"] = sum(bool(r["stopped"]) for r in rows)
            cell["fell"] = sum(sum(bool(i["fell"]) for i in r["iterations"]) for r in rows)
            cell["validation_fell"] = sum(bool(r["validation"]["fell"]) for r in rows)
    for board, methods in table.items():
        if {"fixed", "oracle"} <= set(methods):
            for cell in methods.values():
                cell["gap_closed"] = gap_closed(
                    cell.pop("_u"), methods["fixed"]["U"][0], methods["oracle"]["U"][0]
                )
        for cell in methods.values():
            cell.pop("_u", None)
    ordering = {}
    for board, methods in table.items():
        if {"evl", "bayes", "fixed"} <= set(methods):
            u = {m: methods[m]["U"][0] for m in ("evl", "bayes", "fixed")}
            ordering[board] = bool(u["evl"] < u["bayes"] < u["fixed"])
    return {
        "table": table, "U_ordering_evl_bayes_fixed": ordering, "paired_wins": paired_wins(sessions),
    }


# Which way is better for each metric: -1 lower (U, L, sigma), +1 higher (delta, phi).
BETTER: dict[str, int] = {"U": -1, "L": -1, "delta": 1, "sigma": -1, "phi": 1}


def paired_outcome(a: float | None, b: float | None, a_fell: bool, b_fell: bool, sign: int) -> int | None:
    """One subject's pair under the fall rule: +1 if ``a`` is better, -1 if ``b`` is, 0 a
    tie, None if neither can be judged (both fell, or a value is missing). The method whose
    episode fell loses; ``sign`` is :data:`BETTER`'s (-1: lower is better)."""
    if a_fell or b_fell:
        return None if a_fell and b_fell else (-1 if a_fell else 1)
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
        return None
    return int(np.sign(sign * (a - b)))
PAIRS: tuple[tuple[str, str], ...] = (("evl", "bayes"), ("bayes", "fixed"), ("evl", "fixed"))


def paired_wins(sessions: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, list[int]]]]:
    """Per board and method pair ``a>b``: for each metric, [subjects where a's validation
    is better than b's, subjects judged] under the fall rule (:func:`paired_outcome`: a
    fallen validation loses, two fallen ones are not judged). Subject k is the same person
    for every method, so this reads the ordering subject by subject, where the means mix
    people.
    """
    validation = {
        (s["config"]["board"], s["config"]["method"], s["config"]["subject"]): s["validation"]
        for s in sessions
    }
    wins: dict[str, dict[str, dict[str, list[int]]]] = {}
    for board in dict.fromkeys(key[0] for key in validation):
        for a, b in PAIRS:
            subjects = sorted(
                k for (bd, m, k) in validation if bd == board and m == a and (board, b, k) in validation
            )
            if not subjects:
                continue
            cell = wins.setdefault(board, {})[f"{a}>{b}"] = {}
            for name, sign in BETTER.items():
                outcomes = [
                    paired_outcome(
                        validation[(board, a, k)][name], validation[(board, b, k)][name],
                        bool(validation[(board, a, k)]["fell"]), bool(validation[(board, b, k)]["fell"]), sign,
                    )
                    for k in subjects
                ]
                judged = [o for o in outcomes if o is not None]
                cell[name] = [sum(o > 0 for o in judged), len(judged)]
    return wins


def markdown_table(summary: dict[str, Any], paper: bool = True) -> str:
    """Table II and the final U as Markdown, with the paper's values beside ours if asked."""
    table = summary["table"]
    lines = [
        "| Board | Method | final U, last training [m] | fell | final U, validation [m] | fell | "
        "goal error [m] | L [m] | delta | sigma [deg] | phi | iterations | stopped |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for board in table:
        for method, cell in table[board].items():
            def fmt(name: str, d: int = 2) -> str:
                mean, std = cell[name]
                # No value left under the fall rule: every subject's episode fell.
                return "fell" if math.isnan(mean) else f"{mean:.{d}f} ± {std:.{d}f}"

            n = cell["subjects"]
            last = f"{fmt('U_last', 1)} | {cell['last_fell']}/{n}" if "U_last" in cell else "- | -"
            lines.append(
                f"| {board} | {method} | {last} | {fmt('U', 1)} | {cell['validation_fell']}/{n} | "
                f"{fmt('goal_error', 3)} | {fmt('L')} | {fmt('delta')} | {fmt('sigma', 1)} | "
                f"{fmt('phi')} | {fmt('iterations', 1)} | {cell['stopped']}/{n} |"
            )
    lines += [
        "",
        "Means and standard deviations over the subjects whose episode did not fall; a fallen "
        "episode's U, L, delta, sigma, phi and goal error are failed (the fall rule, "
        "docs/experiment.md), counted in the fell columns.",
    ]
    bounded = [(b, m, c["gap_closed"]) for b in table for m, c in table[b].items() if "gap_closed" in c]
    if bounded:
        lines += [
            "",
            "Share of the gap between the bounds closed in validation U, (U_fixed - U) / "
            "(U_fixed - U_oracle), a fallen validation counted as Fixed's mean U:",
            "",
            "| Board | Method | share of the gap closed |",
            "|---|---|---|",
        ]
        lines += [f"| {b} | {m} | {share:.2f} |" for b, m, share in bounded]
    wins = summary.get("paired_wins", {})
    if wins:
        lines += [
            "",
            "Subjects for whom the first method's validation is better (lower U, L, sigma; "
            "higher delta, phi; a fallen validation loses, two fallen ones are not counted):",
            "",
            "| Board | Methods | U | L | delta | sigma | phi |",
            "|---|---|---|---|---|---|---|",
        ]
        for board, pairs in wins.items():
            for pair, cell in pairs.items():
                counts = " | ".join(f"{cell[k][0]}/{cell[k][1]}" for k in BETTER)
                lines.append(f"| {board} | {pair.replace('>', ' better than ')} | {counts} |")
    if paper:
        lines += ["", "The paper's Table II and final U (simulation, 15 subjects):", ""]
        lines += [
            "| Board | Method | L [m] | delta | sigma | phi | final U |",
            "|---|---|---|---|---|---|---|",
        ]
        for board, methods in PAPER_TABLE.items():
            for method, cell in methods.items():
                values = " | ".join(f"{m:.2f} ± {s:.2f}" for m, s in (cell[k] for k in TABLE_METRICS))
                lines.append(f"| {board} | {method} | {values} | {PAPER_FINAL_U[board][method]:.0f} |")
    return "\n".join(lines) + "\n"


EXPERIMENT_FILE = "experiment.json"
# results.json names its format; files of older runs have neither key (read as version 1).
RESULTS_FORMAT = "twin-experiment-results"
RESULTS_VERSION = 1


def _say(line: str) -> None:
    print(line, file=sys.stderr)


@dataclasses.dataclass(frozen=True)
class EngineOptions:
    """Where and how a study's sessions run (not what they are: that is the study's config).

    Attributes:
        workers: Sessions at a time; None: the cores (the cluster's CPUs on Ray). Always
            at most the sessions to run.
        ray: None runs the sessions in a process pool here; else the Ray address
            (:mod:`learning.study.cluster`: ``local``, ``auto``, ``ray://HOST:10001``).
        progress: Whether to show the progress bar.
        note: Told each remark worth a line (workers capped, a study resumed).
    """

    workers: int | None = None
    ray: str | None = None
    progress: bool = True
    note: Callable[[str], None] = _say

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise InvalidParameterError(f"workers must be >= 1; got {self.workers!r}.")


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | os.PathLike[str],
    engine: EngineOptions = EngineOptions(),
    view: tuple[str, Callable[[Any], Any]] | None = None,
) -> dict[str, Any]:
    """Runs every session, then writes the table, the JSON and the figures.

    ``out_dir`` holding an earlier run of the same configuration (``experiment.json``)
    continues it: its finished sessions are kept, the others run (again).

    Args:
        config: The experiment.
        out_dir: The experiment folder: new, empty, or an earlier run of ``config``.
        engine: Where the sessions run, how many at a time.
        view: (:func:`session_key` of one session, a picklable viewer factory as
            :func:`learning.study.session.run_session` takes): that session is watched.

    Returns:
        The contents of ``results.json``.

    Raises:
        StudyFolderError: If ``out_dir`` holds something else (the message names it).
        InvalidParameterError: If ``view`` names a session the experiment does not run.
        StudyEngineError: If the engine cannot run (Ray missing or unreachable, a
            worker died).
    """
    if view is not None:
        check_view_session(config, view[0])
    return run_studies([(config, Path(out_dir))], engine, view=view)[0]


def run_studies(
    studies: Sequence[tuple[ExperimentConfig, Path]],
    engine: EngineOptions = EngineOptions(),
    ready: Callable[[], None] = lambda: None,
    view: tuple[str, Callable[[Any], Any]] | None = None,
) -> list[dict[str, Any]]:
    """:func:`run_experiment` of several experiments at once: their sessions share one
    engine and one progress bar. Returns each experiment's ``results.json``.

    ``ready`` is called once the engine is up, before the folders are claimed.
    """
    start = time.perf_counter()
    resumed = [check_folder(out, EXPERIMENT_FILE, config) for config, out in studies]
    planned = [(s, session_dir(out, s)) for config, out in studies for s in config.sessions()]
    jobs = [(s, folder) for s, folder in planned if finished_session(folder, s) is None]
    if any(resumed):
        engine.note(
            f"resuming: {len(planned) - len(jobs)} of {len(planned)} sessions finished in "
            f"an earlier run, {len(jobs)} to run"
        )

    def claim() -> None:  # once the engine is up: a Ray that cannot be reached claims no folder
        ready()
        for config, out in studies:
            claim_folder(out, EXPERIMENT_FILE, config)

    used = run_sessions(jobs, engine, ready=claim, view=view)
    minutes = (time.perf_counter() - start) / 60.0
    return [
        _write_results(config, out, {**used, "sessions_run": sum(f.is_relative_to(out) for _, f in jobs)}, minutes)
        for config, out in studies
    ]


def run_sessions(
    jobs: Sequence[tuple[SessionConfig, Path]],
    engine: EngineOptions,
    ready: Callable[[], None] = lambda: None,
    view: tuple[str, Callable[[Any], Any]] | None = None,
) -> dict[str, Any]:
    """Runs each ``(config, folder)`` of ``jobs`` (any folder there first set aside) on the
    process pool or on Ray, with one progress bar; returns the engine and its workers.
    ``ready`` is called once the engine is up, before any session starts; the session
    ``view`` names (:func:`session_key`) gets its viewer factory.
    """

    def viewer_for(config: SessionConfig) -> Callable[[Any], Any] | None:
        return view[1] if view is not None and session_key(config) == view[0] else None

    report = {"engine": "pool" if engine.ray is None else f"ray:{engine.ray}", "workers": 0}
    if not jobs:
        ready()
        return report
    expected = sum(config.iterations + 1 for config, _ in jobs)  # if no subject stops early
    with _engine(engine, len(jobs)) as (run, used):
        report["workers"] = used
        ready()
        for _, folder in jobs:
            aside = set_aside(folder)  # an unfinished session, run again from the start
            if aside is not None:
                engine.note(f"kept the files of the unfinished session {folder} in {aside.name}")
        with tqdm(total=expected, unit="episode", disable=not engine.progress, smoothing=0.05) as bar:

            def finished(i: int) -> None:
                config, folder = jobs[i]
                session = json.loads((folder / "session.json").read_text(encoding="utf-8"))
                # A subject who stopped early leaves episodes the bar counted on.
                bar.update(config.iterations - len(session["iterations"]))

            run(jobs, used, bar.update, finished, viewer_for)
    return report


@contextlib.contextmanager
def _engine(engine: EngineOptions, sessions: int):
    """The engine, up: yields its ``run`` function and the workers; disconnects Ray at the end."""
    cores = os.cpu_count() or 1
    workers, note = engine.workers, engine.note
    if engine.ray is None:
        from learning.study.processes import run_in_pool

        yield run_in_pool, cap_workers(workers, sessions, cores, "cores", note)
        return
    from learning.study import cluster

    local = cap_workers(workers, sessions, cores, "cores", note) if engine.ray == "local" else None
    cpus = cluster.connect(engine.ray, local)
    try:
        yield cluster.run_on_ray, local or cap_workers(workers, sessions, cpus, "CPUs in the Ray cluster", note)
    finally:
        cluster.disconnect()


def cap_workers(
    requested: int | None, sessions: int, cores: int, cores_name: str, note: Callable[[str], None]
) -> int:
    """``requested`` workers (default all), at most ``sessions`` and ``cores``; a note if capped.

    Raises:
        StudyEngineError: If there are no cores (a Ray cluster without CPUs).
    """
    if cores < 1:
        raise StudyEngineError(f"No {cores_name} to run sessions on; got {cores}.")
    limit = min(sessions, cores)
    if requested is None or requested <= limit:
        return requested or limit
    note(f"{requested} workers capped at {limit} ({sessions} sessions to run, {cores} {cores_name})")
    return limit


def _write_results(
    config: ExperimentConfig, out: Path, engine: dict[str, Any], minutes: float
) -> dict[str, Any]:
    from learning.study.figures import draw_figures

    results = []
    for s in config.sessions():
        session = finished_session(session_dir(out, s), s)
        if session is None:
            raise StudyEngineError(f"The session in {session_dir(out, s)} did not finish.")
        results.append(session)
    results.sort(key=lambda r: (r["config"]["board"], r["config"]["method"], r["config"]["subject"]))
    summary = summarize(results)
    report = {
        "format": RESULTS_FORMAT,
        "version": RESULTS_VERSION,
        "config": dataclasses.asdict(config),
        **engine,
        "experiment_minutes": round(minutes, 2),
        **summary,
        "sessions": results,
    }
    write_json_atomic(out / "results.json", report)
    write_atomic(out / "table.md", markdown_table(summary).encode("utf-8"))
    draw_figures(report, out, out / "figures")
    return report

