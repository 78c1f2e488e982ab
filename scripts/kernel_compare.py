"""Kernel A vs kernel B of one seed of the default study: per board and method, the mean of
each validation metric over 15 subjects, the difference B - A, and that difference in units
of the standard error of the mean (SD / sqrt(n), the larger of the two)."""
import json, sys, math
runs = {name: json.load(open(path))["table"] for name, path in (a.split("=") for a in sys.argv[1:])}
names = list(runs)
base = names[0]
metrics = ["U", "L", "delta", "sigma", "phi", "goal_error"]
print("| board | method | metric | " + " | ".join(names) + " | largest |difference| / SE |")
print("|---|---|---|" + "---|" * len(names) + "---|")
worst = 0.0
for board in ("walled", "open"):
    for method in ("evl", "bayes", "fixed"):
        for m in metrics:
            vals = [runs[n][board][method][m] for n in names]
            n = runs[base][board][method]["subjects"]
            se = max(v[1] for v in vals) / math.sqrt(n)
            z = max(abs(v[0] - vals[0][0]) for v in vals) / se if se > 0 else 0.0
            worst = max(worst, z)
            print(f"| {board} | {method} | {m} | " + " | ".join(f"{v[0]:.4g}" for v in vals) + f" | {z:.2f} |")
print(f"\nlargest: {worst:.2f} standard errors")
