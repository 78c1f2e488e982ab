"""Ray runs the same study as the process pool, to the digit; a seed sweep pools its seeds."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from cli.main import main

ROOT = Path(__file__).resolve().parents[1]
# Two short sessions: one that learns (evl), one that does not (fixed).
STUDY = ["--quick", "--boards", "open", "--methods", "fixed", "evl", "--subjects", "1", "--iterations", "1"]


def metrics(out: Path) -> dict:
    """results.json without its timing: the table, the paired wins, every session."""
    results = json.loads((out / "results.json").read_text())
    sessions = [{k: v for k, v in s.items() if k != "wall_seconds"} for s in results["sessions"]]
    return {"table": results["table"], "paired_wins": results["paired_wins"], "sessions": sessions}


@pytest.fixture
def ray_temp(monkeypatch):
    # Ray's sockets live under its temp folder, whose path must stay short (AF_UNIX).
    folder = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    monkeypatch.setenv("RAY_TMPDIR", folder)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def pooled(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pool")
    assert main(["experiment", *STUDY, "--workers", "2", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_ray_local_gives_the_process_pools_results_to_the_digit(pooled, ray_temp, tmp_path):
    assert main(["experiment", *STUDY, "--ray", "local", "--workers", "2", "--out", str(tmp_path)]) == 0
    assert metrics(tmp_path) == metrics(pooled)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["engine"] == "ray:local" and results["workers"] == 2
    # The driver wrote the files the tasks returned, as the session had written them.
    for name in ("policy.zip", "recordings/episode_0000.npz", "validation/episode_0000.npz"):
        folder = Path("sessions/open/evl/subject_00")
        assert (tmp_path / folder / name).stat().st_size > 0


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_study_joins_a_running_ray_cluster_at_its_address(pooled, ray_temp, tmp_path):
    import ray

    context = ray.init(num_cpus=2, include_dashboard=False)
    try:
        address = context.address_info["gcs_address"]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        done = subprocess.run(
            [sys.executable, "-m", "cli.main", "experiment", *STUDY, "--ray", address,
             "--workers", "100", "--out", str(tmp_path)],
            env=env, capture_output=True, text=True, timeout=240,
        )
    finally:
        ray.shutdown()
    assert done.returncode == 0, done.stderr
    assert "100 workers capped at 2 (2 sessions to run, 2 CPUs in the Ray cluster)" in done.stderr
    assert metrics(tmp_path) == metrics(pooled)


def test_ray_missing_is_one_line_naming_the_extra_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main(["experiment", *STUDY, "--ray", "local", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "twin experiment: error: --ray needs Ray, an optional extra: pip install 'mico-board-twin[cluster]'"
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_seed_sweep_runs_every_seed_and_pools_twin_compares_tables(tmp_path, capsys):
    assert main(["experiment", *STUDY, "--seeds", "0", "1", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    seeds = [json.loads((tmp_path / f"seed_{s}" / "results.json").read_text()) for s in (0, 1)]
    assert [r["config"]["seed"] for r in seeds] == [0, 1]
    assert {s["config"]["seed"] for r in seeds for s in r["sessions"]} == {0, 1}
    pooled = json.loads((tmp_path / "pooled.json").read_text())
    assert pooled["seeds"] == [0, 1] and list(pooled["pairs"]) == ["evl-fixed"]
    # Every subject is judged or, where both episodes fell, left out (the fall rule); goal_jump
    # needs two training episodes, so with one it is left out for every subject.
    judged = [row for row in pooled["pairs"]["evl-fixed"] if row["metric"] != "goal_jump"]
    assert judged and all(row["subjects"] + row["both_fell"] == 2 for row in judged)
    files = [str(tmp_path / f"seed_{s}" / "results.json") for s in (0, 1)]
    assert main(["compare", *files, "--methods", "evl", "fixed"]) == 0
    assert capsys.readouterr().out in (tmp_path / "pooled.md").read_text()
    # Resumed with one seed more: the first two are kept, the third runs.
    before = (tmp_path / "seed_0" / "sessions/open/evl/subject_00/session.json").stat().st_mtime_ns
    assert main(["experiment", *STUDY, "--seeds", "0", "1", "2", "--out", str(tmp_path)]) == 0
    assert "resuming: 4 of 6 sessions finished in an earlier run, 2 to run" in capsys.readouterr().err
    assert (tmp_path / "seed_0" / "sessions/open/evl/subject_00/session.json").stat().st_mtime_ns == before
    pooled = json.loads((tmp_path / "pooled.json").read_text())
    assert all(row["subjects"] + row["both_fell"] == 3 for row in pooled["pairs"]["evl-fixed"] if row["metric"] != "goal_jump")
