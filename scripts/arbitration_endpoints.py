"""The endpoints of the arbitration study's declaration (docs/experiment.md), per board and
method, and the paired contrasts of its decision rules.

    python scripts/arbitration_endpoints.py CONFIDENCE_SWEEP OFF_SWEEP 0 1 2 3 4 5 [--off-label LABEL]
        [--label LABEL] [--bounds SWEEP]

CONFIDENCE_SWEEP/seed_S/results.json: evl and bayes with --arbitration confidence, fixed and
oracle (a sweep still running: its finished session folders); OFF_SWEEP/seed_S/results.json:
evl and bayes (and fixed, if run) without arbitration. Goal errors in cm; a fallen episode
has none. The paired EVL-Bayes contrasts cover the declared endpoints 1 and 2 and the
validation U; the confidence each episode was played with is summarised per episode.
An ablation with arbitration on is read as the first sweep against the study as the second
(``--label`` and ``--off-label`` name them), with ``--bounds`` the study's sweep, whose fixed
and oracle give the gap.
"""
import json, sys, math
import numpy as np
from scipy.stats import binomtest

args = sys.argv[1:]

def option(name, default):
    if name not in args:
        return default
    i = args.index(name)
    value = args[i + 1]
    del args[i:i + 2]
    return value

off_label = option("--off-label", "off")
conf_label = option("--label", "confidence")
bounds_dir = option("--bounds", None)
conf_dir, off_dir, seeds = args[0], args[1], [int(s) for s in args[2:]]
bounds_dir = bounds_dir or conf_dir

def sessions(path):
    import glob, os
    if os.path.exists(path):
        rows = json.load(open(path))["sessions"]
    else:
        rows = [json.load(open(p)) for p in sorted(glob.glob(os.path.dirname(path) + "/sessions/*/*/subject_??/session.json"))]
    out = {}
    for s in rows:
        c = s["config"]
        out[(c["board"], c["method"], c["subject"])] = s
    return out

def err(ep):
    if ep is None or ep.get("fell") or ep.get("mu_x") is None:
        return None
    return math.hypot(ep["mu_x"] - ep["intended_goal"][0], ep["mu_y"] - ep["intended_goal"][1])

def last_training(s):
    return s["iterations"][-1] if s["iterations"] else None

def sign_test(d):
    """The standard error of the mean of ``d``, how many are below zero, how many differ from
    zero, and the two-sided sign test's p over those."""
    se = d.std(ddof=1) / math.sqrt(d.size)
    neg = int((d < 0).sum()); nz = int((d != 0).sum())
    return se, neg, nz, binomtest(neg, nz).pvalue if nz else float("nan")

def summary(rows):
    a = np.array([r for r in rows if r is not None], float)
    return f"median {np.median(a)*100:.1f} cm, mean {a.mean()*100:.1f} cm (n={a.size}, fell {sum(r is None for r in rows)})" if a.size else "none"

C, O, B = {}, {}, {}
for s in seeds:
    C[s] = sessions(f"{conf_dir}/seed_{s}/results.json")
    O[s] = sessions(f"{off_dir}/seed_{s}/results.json")
    B[s] = sessions(f"{bounds_dir}/seed_{s}/results.json")

for board in ("walled", "open"):
    print(f"\n## {board} (seeds {seeds})")
    u_fixed = [B[s][k]["validation"].get("U") for s in seeds for k in B[s] if k[0] == board and k[1] == "fixed"]
    u_oracle = [B[s][k]["validation"].get("U") for s in seeds for k in B[s] if k[0] == board and k[1] == "oracle"]
    uf = np.mean([u for u in u_fixed if u is not None]); uo = np.mean([u for u in u_oracle if u is not None])
    print(f"U fixed mean {uf:.2f} (fell {sum(u is None for u in u_fixed)}), U oracle mean {uo:.2f} (fell {sum(u is None for u in u_oracle)})")
    for label, R, methods in ((conf_label, C, ("evl", "bayes", "fixed", "oracle")), (off_label, O, ("evl", "bayes", "fixed"))):
        for m in methods:
            keys = [(s, k) for s in seeds for k in R[s] if k[0] == board and k[1] == m]
            if not keys:
                continue
            ve = [err(R[s][k]["validation"]) for s, k in keys]
            lt = [last_training(R[s][k]) for s, k in keys]
            le = [err(e) for e in lt]
            within = sum(1 for e in le if e is not None and e <= 0.05)
            u_last = [e.get("U") if e else None for e in lt]
            uv = [R[s][k]["validation"].get("U") for s, k in keys]
            gap = (uf - np.mean([uf if u is None else u for u in uv])) / (uf - uo) if uf > uo else float("nan")
            lengths = [len(R[s][k]["iterations"]) for s, k in keys]
            short = sum(1 for n in lengths if n <= 3)
            fell = sum(bool(e.get("fell")) for s, k in keys for e in R[s][k]["iterations"]) + sum(bool(R[s][k]["validation"].get("fell")) for s, k in keys)
            ul = np.array([u for u in u_last if u is not None], float)
            print(f"- {label:17s} {m:6s}: validation goal error {summary(ve)}; last training within 5 cm {within}/{len(keys)}; "
                  f"U_last mean {ul.mean() if ul.size else float('nan'):.2f}; gap closed {gap*100:.0f} %; falls {fell}; "
                  f"episodes mean {np.mean(lengths):.1f}, sessions of <= 3 episodes {short}")
    for m in ("evl", "bayes"):
        d = []
        for s in seeds:
            for k in C[s]:
                if k[0] == board and k[1] == m and k in O[s]:
                    a, b = err(C[s][k]["validation"]), err(O[s][k]["validation"])
                    if a is not None and b is not None:
                        d.append(a - b)
        d = np.array(d)
        if d.size:
            se, neg, nz, p = sign_test(d)
            print(f"  paired ({conf_label} - {off_label}) {m} validation goal error: mean {d.mean()*100:+.2f} cm, SE {se*100:.2f} cm, {neg}/{nz} lower, sign test p {p:.3g} (n={d.size})")
        # Validation U, a fallen validation counted as Fixed's mean U (as the gap counts it).
        u = lambda r: uf if r["validation"].get("U") is None else r["validation"]["U"]
        d = np.array([u(C[s][k]) - u(O[s][k]) for s in seeds for k in C[s] if k[0] == board and k[1] == m and k in O[s]])
        if d.size > 1:
            se, neg, nz, p = sign_test(d)
            print(f"  paired ({conf_label} - {off_label}) {m} validation U: mean {d.mean():+.2f} m, SE {se:.2f} m, {neg}/{nz} lower, sign test p {p:.3g} (n={d.size})")
    endpoints = (
        ("validation goal error [cm]", lambda r: err(r["validation"]), 100.0),
        ("last-training U [m]", lambda r: (last_training(r) or {}).get("U"), 1.0),
        ("validation U [m]", lambda r: r["validation"].get("U"), 1.0),
    )
    for name, value, scale in endpoints:
        d = []
        for s in seeds:
            for k in C[s]:
                kb = (board, "bayes", k[2])
                if k[0] == board and k[1] == "evl" and kb in C[s]:
                    a, b = value(C[s][k]), value(C[s][kb])
                    if a is not None and b is not None:
                        d.append(a - b)
        d = np.array(d)
        if d.size > 1:
            se, neg, nz, p = sign_test(d)
            print(f"  paired (evl - bayes) with {conf_label}, {name}: mean {d.mean()*scale:+.2f}, SE {se*scale:.2f}, "
                  f"evl lower {neg}/{nz} (equal {d.size - nz}), sign test p {p:.3g}")
    for m in ("evl", "bayes"):
        rows = [C[s][k] for s in seeds for k in C[s] if k[0] == board and k[1] == m]
        longest = max((len(r["iterations"]) for r in rows), default=0)
        medians = []
        for i in range(longest):
            c = [r["iterations"][i].get("confidence") for r in rows if len(r["iterations"]) > i]
            c = [x for x in c if x is not None]
            medians.append(f"{np.median(c):.2f}" if c else "-")
        v = [r["validation"].get("confidence") for r in rows if r["validation"].get("confidence") is not None]
        if v:
            print(f"  {m} confidence played with, median by episode: {' '.join(medians)}; validation {np.median(v):.2f}")
