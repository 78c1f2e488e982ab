"""Measures the simulated subject's behaviour over a population, for its calibration record.

The numbers of the calibration record (docs/subject.md) come from here: each
of ``--subjects`` subjects of ``population(n, 0)`` (``make_subject(i, board, 0)``) holds
the board with a partner, never a learning method:

* ``level``: the level-holding robot (``twin.policies.level_command``), passive;
* ``mirror``: copies the subject's last command (helpful: the board goes where the
  subject's hand goes);
* ``hold``: steers the ball to its start and keeps it there (the paper's fixed partner).

Parts (``--only``, default all):

* ``reach``: one episode per subject with ``level`` and ``mirror`` on both boards: how many
  reach their region, how fast (median / max [s]), falls, yields;
* ``yield``: one episode with ``hold``, ``level`` and ``mirror``: how often subjects yield,
  and the hand-board mismatch [deg] each partner causes (what a subject's tolerance is set by);
* ``detours``: sessions like the experiment's (``--steps 800``; they end when the subject
  stops, after at most ``--episodes``) with ``level`` and ``mirror`` on both boards: the
  share of episodes whose dwell peak lies > 5 cm from the session's final goal, sessions
  with a recall (``control.dwell``), trials and retreats, falls, stops;
* ``yield`` also counts the re-asserts after a yield and the effort (Eq. 15) with each partner;
* ``session``: ``--episodes``-episode sessions with ``level`` and ``mirror`` on both boards:
  ``U`` (Eq. 12, ``learning.study.metrics.goal_specificity``) of the first two over the last
  two episodes, the belief's spread after the first and the last episode, sessions that
  reach a stop, falls, the largest board tilt.

    python scripts/calibrate_subject.py                      # everything, ~6 min on 2 cores
    python scripts/calibrate_subject.py --only yield --subjects 8
    python scripts/calibrate_subject.py --only detours --steps 800 --episodes 8
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Callable

import numpy as np

import twin
from control.dwell import PLACE_RADIUS, dwell_peak, dwell_place, recalls
from learning.study.metrics import goal_specificity
from twin.humans import make_subject
from twin.policies import hold_ball_at, level_command
from twin.scene import BOARDS, load_model

DT = 0.05
Policy = Callable[[dict], np.ndarray]


def partner(name: str, board: str) -> Policy:
    if name == "level":
        return level_command
    if name == "mirror":
        return lambda observation: np.asarray(observation["human_action"])
    if name == "hold":
        return hold_ball_at(load_model(board)[1].p_board_ball_start[:2])
    raise ValueError(f"Unknown partner {name!r}; valid: level, mirror, hold.")


@dataclasses.dataclass(frozen=True)
class Episode:
    steps: int
    u: float  # Eq. 12 [m]
    spread: float  # the belief's spread after the episode [m]
    fell: bool
    stopped: bool
    first_in: int | None  # first step with the ball in the region
    yields: int  # the session's yields so far
    max_tilt: float  # largest |board angle| [deg]
    strain: np.ndarray  # (steps,) the subject's hand-board mismatch [deg]
    peak: np.ndarray  # the episode's dwell peak [m]
    goal: np.ndarray  # the subject's intended goal after the episode [m]
    effort: float  # Eq. 15 of the subject's commands
    reasserts: int  # the session's re-asserts after a yield so far


def session(
    board: str, partner_name: str, index: int, episodes: int, steps: int, until_stop: bool = False
) -> list[Episode]:
    """One session of subject ``index`` (seed 0) with the named partner; with
    ``until_stop`` it ends after the first episode the subject stops, as the experiment's."""
    subject = make_subject(index, board, 0)
    policy = partner(partner_name, board)
    env = twin.load(board, seed=0, human=subject, steps=steps)
    out = []
    for _ in range(episodes):
        ts, ball, tilt, strain, effort = env.reset(), [], 0.0, [], 0.0
        while not ts.last():
            ts = env.step(policy(ts.observation))
            effort += float(np.abs(subject.action).sum())
            ball.append(ts.observation["ball_position"].copy())
            strain.append(np.linalg.norm(subject.hand - ts.observation["board_angles"]))
            tilt = max(tilt, float(np.abs(ts.observation["board_angles"]).max()))
        ball = np.array(ball)
        inside = subject.region.contains(ball)
        out.append(
            Episode(
                len(ball), goal_specificity(ball), subject.goal_spread, bool(env.task.fell),
                subject.wants_to_stop, int(np.argmax(inside)) if inside.any() else None,
                subject.yields, np.rad2deg(tilt), np.rad2deg(strain),
                dwell_peak(ball), subject.intended_goal, effort, subject.reasserts,
            )
        )
        if until_stop and subject.wants_to_stop:
            break
    return out


def _detour_session(job: tuple[str, str, int, int, int]) -> dict:
    board, name, index, episodes, steps = job
    runs = session(board, name, index, episodes, steps, until_stop=True)
    subject = make_subject(index, board, 0)
    final = runs[-1].goal
    places = [dwell_place(e.peak, subject.places) for e in runs]
    return {
        "away": [bool(np.hypot(*(e.peak - final)) > PLACE_RADIUS) for e in runs],
        "recall": recalls(places), "places": places, "fell": sum(e.fell for e in runs),
        "stopped": runs[-1].stopped, "reached": all(e.first_in is not None for e in runs),
        "candidates": len(subject.places),
    }


def detours(n: int, episodes: int, steps: int, workers: int, boards: tuple[str, ...] = BOARDS) -> None:
    import multiprocessing

    jobs = [(b, name, i, episodes, steps) for b in boards for name in ("level", "mirror") for i in range(n)]
    with multiprocessing.Pool(workers) as pool:
        results = pool.map(_detour_session, jobs, chunksize=1)
    for b in BOARDS:
        for name in ("level", "mirror"):
            rows = [r for j, r in zip(jobs, results) if j[:2] == (b, name)]
            if not rows:
                continue
            away = [a for r in rows for a in r["away"]]
            print(
                f"detours {b:6s} {name:6s}: dwell peak > 5 cm from the final goal in "
                f"{sum(away)}/{len(away)} episodes ({100 * np.mean(away):.0f} %); recall in "
                f"{sum(r['recall'] for r in rows)}/{n} sessions; falls {sum(r['fell'] for r in rows)}; "
                f"stops {sum(r['stopped'] for r in rows)}/{n}; every episode reaches the region in "
                f"{sum(r['reached'] for r in rows)}/{n}; candidates {[r['candidates'] for r in rows]}; "
                f"dwell places {[r['places'] for r in rows]}",
                flush=True,
            )


def reach(n: int, steps: int) -> None:
    for board in BOARDS:
        for name in ("level", "mirror"):
            runs = [session(board, name, i, 1, steps)[0] for i in range(n)]
            times = [r.first_in * DT for r in runs if r.first_in is not None]
            print(
                f"reach {board:6s} {name:6s}: {len(times)}/{n} reach the region, median "
                f"{np.median(times):.1f} s, max {max(times):.1f} s; falls "
                f"{sum(r.fell for r in runs)}; yields {[r.yields for r in runs]}; "
                f"largest tilt median {np.median([r.max_tilt for r in runs]):.1f} deg",
                flush=True,
            )


def yields(n: int, steps: int) -> None:
    for board in BOARDS:
        runs = {name: [session(board, name, i, 1, steps)[0] for i in range(n)] for name in ("hold", "level", "mirror")}
        held = [r.yields for r in runs["hold"]]
        yielded = [i for i, y in enumerate(held) if y > 0]
        print(
            f"yield {board:6s}: re-asserts with the holder {[r.reasserts for r in runs['hold']]}, "
            f"{sum(runs['hold'][i].reasserts > 0 for i in yielded)}/{len(yielded)} of those that "
            f"yield; effort of those with the holder / level partner, median "
            f"{np.median([runs['hold'][i].effort for i in yielded]) if yielded else float('nan'):.0f} / "
            f"{np.median([runs['level'][i].effort for i in yielded]) if yielded else float('nan'):.0f}",
            flush=True,
        )
        print(
            f"yield {board:6s}: holder at the start {held}, {sum(y > 0 for y in held)}/{n} "
            f"subjects yield; with level {sum(r.yields for r in runs['level'])} yields, with "
            f"mirror {sum(r.yields for r in runs['mirror'])}",
            flush=True,
        )
        for name, episodes in runs.items():
            p50, p90, top = np.percentile(np.concatenate([r.strain for r in episodes]), [50, 90, 100])
            print(f"  hand-board mismatch with {name:6s}: median {p50:.1f}, 90 % {p90:.1f}, max {top:.1f} deg")


def sessions(n: int, episodes: int, steps: int) -> None:
    for board in BOARDS:
        for name in ("level", "mirror"):
            runs = [session(board, name, i, episodes, steps) for i in range(n)]
            ratio = [np.mean([e.u for e in r[:2]]) / np.mean([e.u for e in r[-2:]]) for r in runs]
            print(
                f"session {board:6s} {name:6s}: U first2/last2 median {np.median(ratio):.2f} "
                f"(min {min(ratio):.2f}, max {max(ratio):.2f}), > 1 for "
                f"{sum(x > 1 for x in ratio)}/{n}; spread {np.median([r[0].spread for r in runs]):.3f}"
                f" -> {np.median([r[-1].spread for r in runs]):.3f} m (medians); sessions with a "
                f"stop {sum(any(e.stopped for e in r) for r in runs)}/{n}; falls "
                f"{sum(e.fell for r in runs for e in r)}; largest tilt "
                f"{max(e.max_tilt for r in runs for e in r):.1f} deg",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("reach", "yield", "session", "detours"), action="append")
    parser.add_argument("--workers", type=int, default=2, help="processes for the detours part")
    parser.add_argument("--boards", nargs="+", choices=BOARDS, default=list(BOARDS), help="boards of the detours part")
    parser.add_argument("--subjects", type=int, default=15, help="population size (the paper's 15)")
    parser.add_argument("--episodes", type=int, default=6, help="episodes per session")
    parser.add_argument("--steps", type=int, default=400, help="steps per episode (0.05 s each)")
    args = parser.parse_args()
    parts = args.only or ["reach", "yield", "session", "detours"]
    start = time.perf_counter()
    if "reach" in parts:
        reach(args.subjects, args.steps)
    if "yield" in parts:
        yields(args.subjects, args.steps)
    if "session" in parts:
        sessions(args.subjects, args.episodes, args.steps)
    if "detours" in parts:
        detours(args.subjects, args.episodes, args.steps, args.workers, tuple(args.boards))
    print(f"took {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
