"""Ridge against a small MLP for the partner model, by held-out R^2 on the latest episode.

    python scripts/partner_model_choice.py SESSION_DIR [SESSION_DIR ...] [--json OUT]

For each session folder (``twin train --out``) and each k = 1..K of its training
episodes, fits on episodes 1..k-1 and the first 75 % of episode k and scores the last
25 % of episode k (:func:`learning.agent.partner_model.held_out_split`), with

* ``ridge``: :func:`learning.agent.partner_model.fit_series` (the model the sessions use);
* ``ridge_no_previous``: the same without the previous command among the features;
* ``mlp``: a 2 x 64 tanh network (torch, Adam, early stopping on the training series' tail).

Prints the median R^2 per axis of each, and the seconds each fit took.
"""

from __future__ import annotations

import argparse
import glob
import json
import statistics
import time

import numpy as np
import torch

from learning.agent.partner_model import FEATURE_KEYS, fit_series, held_out_split, r_squared
from twin.recording import read_episode

PREVIOUS = slice(6, 8)  # the previous command's columns in learning.agent.partner_model.features


def mlp_predictor(x_train: list[np.ndarray], y_train: list[np.ndarray], seed: int = 0, epochs: int = 400):
    torch.manual_seed(seed)
    x = np.concatenate(x_train)
    y = np.concatenate(y_train)
    mean, scale = x.mean(0), np.where(x.std(0) > 1e-9, x.std(0), 1.0)
    xt = torch.as_tensor((x - mean) / scale, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    cut = int(0.85 * len(xt))  # the tail stops the training early
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 64), torch.nn.Tanh(), torch.nn.Linear(64, 64), torch.nn.Tanh(),
        torch.nn.Linear(64, 2),
    )
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3, weight_decay=1e-4)
    best, best_state = np.inf, None
    for _ in range(epochs):
        optimizer.zero_grad()
        loss = torch.mean((net(xt[:cut]) - yt[:cut]) ** 2)
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            val = float(torch.mean((net(xt[cut:]) - yt[cut:]) ** 2))
        if val < best:
            best, best_state = val, {k: v.clone() for k, v in net.state_dict().items()}
    net.load_state_dict(best_state)

    def predict(x_new: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor((x_new - mean) / scale, dtype=torch.float32)).numpy()

    return predict


def _drop_previous(x: np.ndarray) -> np.ndarray:
    return np.delete(x, np.arange(x.shape[1])[PREVIOUS], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sessions", nargs="+")
    parser.add_argument("--json", help="write the per-split scores here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    assert sum(size for _, size in FEATURE_KEYS) == 11
    scores: dict[str, list[list[float]]] = {"ridge": [], "ridge_no_previous": [], "mlp": []}
    seconds: dict[str, list[float]] = {k: [] for k in scores}
    for folder in args.sessions:
        episodes = [read_episode(p) for p in sorted(glob.glob(f"{folder}/recordings/*.npz"))]
        for k in range(1, len(episodes) + 1):
            try:
                x_train, y_train, x_test, y_test = held_out_split(episodes[:k])
            except ValueError:
                continue
            t = time.perf_counter()
            model = fit_series(x_train, y_train)
            seconds["ridge"].append(time.perf_counter() - t)
            scores["ridge"].append(r_squared(y_test, model.predict(x_test)).tolist())
            t = time.perf_counter()
            model = fit_series([_drop_previous(x) for x in x_train], y_train)
            seconds["ridge_no_previous"].append(time.perf_counter() - t)
            scores["ridge_no_previous"].append(r_squared(y_test, model.predict(_drop_previous(x_test))).tolist())
            t = time.perf_counter()
            predict = mlp_predictor(x_train, y_train)
            seconds["mlp"].append(time.perf_counter() - t)
            scores["mlp"].append(r_squared(y_test, predict(x_test)).tolist())
    print(f"{len(scores['ridge'])} held-out splits")
    print("| model | median R^2 roll | median R^2 pitch | mean R^2 roll | mean R^2 pitch | fit [s] |")
    print("|---|---|---|---|---|---|")
    for name, rows in scores.items():
        a = np.asarray(rows)
        print(
            f"| {name} | {np.median(a[:, 0]):.3f} | {np.median(a[:, 1]):.3f} | {a[:, 0].mean():.3f} | "
            f"{a[:, 1].mean():.3f} | {statistics.median(seconds[name]):.3f} |"
        )
    wins = np.mean(np.asarray(scores["mlp"]).mean(1) > np.asarray(scores["ridge"]).mean(1))
    print(f"mlp better than ridge (mean of both axes) on {wins:.0%} of the splits")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"scores": scores, "seconds": seconds}, f)


if __name__ == "__main__":
    main()
