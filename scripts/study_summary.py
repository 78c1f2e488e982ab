"""A study against its targets (docs/rehearsal.md), pooled over experiment runs (seeds, variants).

    python scripts/study_summary.py RUN/results.json [RUN/results.json ...]

Groups the sessions of every ``twin experiment`` results file by board and learner label
(:func:`learning.study.pooling.session_label`, e.g. ``evl[goal_frame=False,rehearsal_steps=2048]``)
and prints, per group: sessions, mean final U, the median goal error of the validation,
U's last training episode over its first (median over sessions), training and validation
falls, the mean rehearsal time per session, and, per learner option set, for how many
subjects EVL's final U is below Bayes's (paired by board, seed and subject); then the
validation's other metrics (L, delta, sigma, phi), mean ± standard error per group.
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict

import numpy as np

from learning.study.experiment import goal_error
from learning.study.pooling import load_sessions, session_label


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+")
    args = parser.parse_args()
    sessions = load_sessions(args.results)
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for s in sessions:
        groups[(s["config"]["board"], session_label(s["config"]))].append(s)
    print("| board | learner | sessions | final U (mean ± se, episodes that did not fall) | goal error median [cm] | U last/first (median) | falls train / validation | rehearsal [s/session] |")
    print("|---|---|---|---|---|---|---|---|")
    for (board, label), rows in sorted(groups.items()):
        # The fall rule (docs/experiment.md): a fallen episode has no U; falls are counted.
        u = np.array([r["validation"]["U"] for r in rows if r["validation"]["U"] is not None])
        errors = np.array([goal_error(r["validation"]) for r in rows])
        ratios = [
            r["iterations"][-1]["U"] / r["iterations"][0]["U"] for r in rows
            if len(r["iterations"]) > 1 and None not in (r["iterations"][0]["U"], r["iterations"][-1]["U"])
        ]
        falls = sum(sum(bool(i["fell"]) for i in r["iterations"]) for r in rows)
        validation_falls = sum(bool(r["validation"]["fell"]) for r in rows)
        rehearsal = np.mean([sum(i.get("rehearsal_seconds", 0.0) for i in r["iterations"]) for r in rows])
        print(
            f"| {board} | {label} | {len(rows)} | {u.mean():.1f} ± {u.std(ddof=1) / np.sqrt(len(u)):.1f} | "
            f"{100 * np.nanmedian(errors):.1f} | {np.median(ratios):.2f} | {falls} / {validation_falls} | {rehearsal:.0f} |"
        )
    print()
    print("| board | options | EVL final U below Bayes's | EVL - Bayes final U (mean ± se) |")
    print("|---|---|---|---|")
    by_key: dict[tuple[str, str, str], dict[tuple, float]] = defaultdict(dict)
    for s in sessions:
        c = s["config"]
        options = re.sub(r"^\w+", "", session_label(c)) or "(defaults)"
        if s["validation"]["U"] is not None:  # twin compare applies the whole fall rule
            by_key[(c["board"], options, c["method"])][(c["seed"], c["subject"])] = s["validation"]["U"]
    for (board, options, method), evl in sorted(by_key.items()):
        if method != "evl" or (board, options, "bayes") not in by_key:
            continue
        bayes = by_key[(board, options, "bayes")]
        common = sorted(set(evl) & set(bayes))
        d = np.array([evl[k] - bayes[k] for k in common])
        print(
            f"| {board} | {options} | {int(np.sum(d < 0))}/{len(d)} | "
            f"{d.mean():+.2f} ± {d.std(ddof=1) / np.sqrt(len(d)):.2f} |"
        )
    print()
    print("| board | learner | sessions | " + " | ".join(METRICS) + " |")
    print("|---|---|---" + "|---" * len(METRICS) + "|")
    for (board, label), rows in sorted(groups.items()):
        cells = []
        for name in METRICS:
            x = np.array([np.nan if r["validation"][name] is None else r["validation"][name] for r in rows], float)
            x = x[np.isfinite(x)]
            cells.append(f"{x.mean():.3g} ± {x.std(ddof=1) / np.sqrt(len(x)):.2g}" if len(x) > 1 else "-")
        print(f"| {board} | {label} | {len(rows)} | " + " | ".join(cells) + " |")


METRICS = ("L", "delta", "sigma", "phi")  # the validation's, as in the paper's Table II


if __name__ == "__main__":
    main()
