"""The paper's experiment: every (board, method, subject) session, then Table II and the figures.

Each session (:func:`learning.session.run_session`) trains one simulated subject with one
method, then runs the validation episode with the policy frozen. Sessions run in
parallel in a process pool (spawned workers: torch and MuJoCo do not survive a fork
well), each worker on one torch thread; one progress bar counts the episodes of all.

Outputs in the experiment folder::

    sessions/{board}/{method}/subject_NN/   one session folder each (see learning.session)
    results.json                            per-session metrics, Table II, final U, timing
    table.md                                Table II and the final U as Markdown
    figures/goal_traces.png                 Fig. 3c-d: (mu_x, mu_y) per iteration
    figures/specificity.png                 Fig. 3e-f: U per iteration, mean and spread
    figures/validation.png                  Fig. 6: validation trajectories over reward maps

Table II and the final ``U`` come from the validation episodes (one per subject), as
mean +- standard deviation over the subjects, next to :func:`goal_error` (how far the
validation's goal position is from where the subject meant the ball to go).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import multiprocessing
import os
import queue
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from tqdm import tqdm

from learning.errors import InvalidParameterError
from learning.session import METHODS, SessionConfig, run_session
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
class ExperimentConfig:
    """What the experiment runs.

    Attributes:
        boards: Boards, each of :data:`twin.scene.BOARDS`.
        methods: Methods, each of :data:`learning.session.METHODS`.
        subjects: Subjects per (board, method); subject k is the same person for every
            method (same index and seed).
        iterations: Most training episodes per session.
        steps: Control steps per training episode.
        validation_steps: Control steps of each validation episode.
        seed: Seeds the population and the sessions.
        goal_frame: See :class:`learning.session.SessionConfig`.
        policies: See :class:`learning.session.SessionConfig`.
        posterior_memory: See :class:`learning.session.SessionConfig`.
        rehearsal_steps: See :class:`learning.session.SessionConfig`.
        reward_shape: See :class:`learning.session.SessionConfig`.
    """

    boards: tuple[str, ...] = BOARDS
    methods: tuple[str, ...] = METHODS
    subjects: int = 15
    iterations: int = 15
    steps: int = 800
    validation_steps: int = 800
    seed: int = 0
    goal_frame: bool = True
    policies: str | None = None
    posterior_memory: int | None = None
    rehearsal_steps: int = 0
    reward_shape: str = "log"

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
        return [
            SessionConfig(
                board, method, subject, seed=self.seed, iterations=self.iterations,
                steps=self.steps, validation_steps=self.validation_steps,
                goal_frame=self.goal_frame, policies=self.policies,
                posterior_memory=self.posterior_memory,
                rehearsal_steps=self.rehearsal_steps, reward_shape=self.reward_shape,
            )
            for board in self.boards
            for method in self.methods
            for subject in range(self.subjects)
        ]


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


def _run(config: SessionConfig, out_dir: str, progress, viewer_factory=None) -> dict[str, Any]:
    """One session in a worker process; reports each episode on ``progress``."""
    result = run_session(config, out_dir, on_episode=lambda row: progress.put(1), viewer_factory=viewer_factory)
    return result.to_json()


def session_key(config: SessionConfig) -> str:
    """``BOARD/METHOD/SUBJECT``, as ``twin experiment --view-session`` names a session."""
    return f"{config.board}/{config.method}/{config.subject}"


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and (population) standard deviation; NaN for no values."""
    if len(values) == 0:
        return float("nan"), float("nan")
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std())


def goal_error(row: dict[str, Any]) -> float:
    """Distance [m] from an episode's goal position (Eq. 11) to the subject's intended goal.

    Not one of the paper's metrics (its subjects could not say where they aimed); a
    simulated subject can, so this says whether the cooperation went where the human meant.
    """
    if row.get("intended_goal") is None:
        return float("nan")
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
            cell["goal_error"] = mean_std([goal_error(r["validation"]) for r in rows])
            cell["subjects"] = len(rows)
            cell["iterations"] = mean_std([len(r["iterations"]) for r in rows])
            cell["stopped"] = sum(bool(r["stopped"]) for r in rows)
            cell["fell"] = sum(sum(bool(i["fell"]) for i in r["iterations"]) for r in rows)
            cell["validation_fell"] = sum(bool(r["validation"]["fell"]) for r in rows)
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
PAIRS: tuple[tuple[str, str], ...] = (("evl", "bayes"), ("bayes", "fixed"), ("evl", "fixed"))


def paired_wins(sessions: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, list[int]]]]:
    """Per board and method pair ``a>b``: for each metric, [subjects where a's validation
    is better than b's, subjects both ran]. Subject k is the same person for every method,
    so this reads the ordering subject by subject, where the means mix people.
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
                better = sum(
                    sign * (validation[(board, a, k)][name] - validation[(board, b, k)][name]) > 0
                    for k in subjects
                )
                cell[name] = [int(better), len(subjects)]
    return wins


def markdown_table(summary: dict[str, Any], paper: bool = True) -> str:
    """Table II and the final U as Markdown, with the paper's values beside ours if asked."""
    table = summary["table"]
    lines = [
        "| Board | Method | L [m] | delta | sigma [deg] | phi | final U [m] | goal error [m] | iterations | stopped | fell (validation) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for board in table:
        for method, cell in table[board].items():
            fmt = lambda name, d=2: f"{cell[name][0]:.{d}f} ± {cell[name][1]:.{d}f}"  # noqa: E731
            lines.append(
                f"| {board} | {method} | {fmt('L')} | {fmt('delta')} | {fmt('sigma', 1)} | "
                f"{fmt('phi')} | {fmt('U', 1)} | {fmt('goal_error', 3)} | {fmt('iterations', 1)} | "
                f"{cell['stopped']}/{cell['subjects']} | {cell['validation_fell']}/{cell['subjects']} |"
            )
    wins = summary.get("paired_wins", {})
    if wins:
        lines += [
            "",
            "Subjects for whom the first method's validation is better (lower U, L, sigma; "
            "higher delta, phi):",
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


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | os.PathLike[str],
    workers: int | None = None,
    progress: bool = True,
    view: tuple[str, Callable[[Any], Any]] | None = None,
) -> dict[str, Any]:
    """Runs every session in a process pool, then writes the table, the JSON and the figures.

    Args:
        config: The experiment.
        out_dir: The experiment folder (created).
        workers: Worker processes; default ``os.cpu_count()``.
        progress: Whether to show the progress bar.
        view: (:func:`session_key` of one session, a picklable viewer factory as
            :func:`learning.session.run_session` takes): that session is watched.

    Raises:
        InvalidParameterError: If ``view`` names a session the experiment does not run.

    Returns:
        The contents of ``results.json``.
    """
    from learning.figures import draw_figures

    sessions = config.sessions()
    if view is not None:
        check_view_session(config, view[0])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise InvalidParameterError(f"workers must be >= 1; got {workers!r}.")
    start = time.perf_counter()
    expected = config.iterations + 1  # episodes of a session that does not stop early
    context = multiprocessing.get_context("spawn")
    results: list[dict[str, Any]] = []
    with context.Manager() as manager, tqdm(
        total=len(sessions) * expected, unit="episode", disable=not progress, smoothing=0.05
    ) as bar, concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
        ticks = manager.Queue()
        futures = {
            pool.submit(
                _run, s, str(session_dir(out, s)), ticks,
                view[1] if view is not None and session_key(s) == view[0] else None,
            ): s
            for s in sessions
        }
        pending = set(futures)
        while pending:
            done, pending = concurrent.futures.wait(pending, timeout=0.5)
            bar.update(_drain(ticks))
            for future in done:
                result = future.result()
                results.append(result)
                # A subject who stopped early leaves episodes the bar counted on.
                bar.update(config.iterations - len(result["iterations"]))
        bar.update(_drain(ticks))
    results.sort(key=lambda r: (r["config"]["board"], r["config"]["method"], r["config"]["subject"]))
    summary = summarize(results)
    minutes = (time.perf_counter() - start) / 60.0
    report = {
        "config": dataclasses.asdict(config),
        "workers": workers,
        "experiment_minutes": round(minutes, 2),
        **summary,
        "sessions": results,
    }
    (out / "results.json").write_text(json.dumps(report, indent=1))
    (out / "table.md").write_text(markdown_table(summary))
    draw_figures(report, out, out / "figures")
    return report


def _drain(ticks) -> int:
    n = 0
    while True:
        try:
            n += ticks.get_nowait()
        except queue.Empty:
            return n
