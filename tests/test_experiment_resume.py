"""A study survives its driver: killed or interrupted, the same command finishes it, and
its folder holds one configuration only."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli.main import main
from learning.study.experiment import ExperimentConfig
from learning.study.folder import claim_folder

ROOT = Path(__file__).resolve().parents[1]
# Three short sessions, one at a time: some finish before the kill, some are left to run.
SESSIONS = 3
STUDY = ["--quick", "--boards", "open", "--methods", "fixed", "--subjects", str(SESSIONS), "--iterations", "1"]


def start(args: list[str], out: Path) -> subprocess.Popen:
    """``twin experiment ARGS --out OUT`` in a process group of its own."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "cli.main", "experiment", *args, "--out", str(out)],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )


def wait_for(paths, process: subprocess.Popen, timeout: float = 120.0) -> list[Path]:
    """Waits (on the real study's clock, no fake would do) until ``paths()`` finds a file."""
    deadline = time.monotonic() + timeout
    while not (found := list(paths())):
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "the study wrote nothing in time"
        time.sleep(0.1)
    return found


def live_processes(group: int) -> list[int]:
    """Processes of process group ``group`` that are not zombies."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


def live_processes_after(group: int, timeout: float) -> list[int]:
    """:func:`live_processes` once they are gone, or after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while (pids := live_processes(group)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return pids


def sessions_json(out: Path) -> dict[str, tuple[int, bytes]]:
    return {
        str(p.relative_to(out)): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(out.glob("sessions/*/*/*/session.json"))
    }


def metrics(out: Path) -> list[dict]:
    results = json.loads((out / "results.json").read_text())
    return [{k: v for k, v in s.items() if k != "wall_seconds"} for s in results["sessions"]]


def test_the_engine_options_refuse_no_workers_before_any_session_runs():
    from learning.errors import InvalidParameterError
    from learning.study.experiment import EngineOptions

    with pytest.raises(InvalidParameterError, match="workers must be >= 1; got 0"):
        EngineOptions(workers=0)
    assert EngineOptions().workers is None  # the default: every core


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_study_killed_mid_run_finishes_on_the_same_command_without_rerunning_its_finished_sessions(tmp_path):
    out = tmp_path / "killed"
    study = start([*STUDY, "--workers", "1"], out)
    wait_for(lambda: out.glob("sessions/*/*/*/session.json"), study)
    study.send_signal(signal.SIGKILL)  # the driver only: its workers die with it
    study.wait(timeout=30)
    assert live_processes_after(study.pid, timeout=30) == []
    before = sessions_json(out)
    assert 1 <= len(before) < SESSIONS and not (out / "results.json").exists()

    assert main(["experiment", *STUDY, "--workers", "1", "--out", str(out)]) == 0
    after = sessions_json(out)
    assert len(after) == SESSIONS
    assert {name: after[name] for name in before} == before  # not rerun: same bytes, same mtime
    results = json.loads((out / "results.json").read_text())
    assert results["sessions_run"] == SESSIONS - len(before)

    whole = tmp_path / "whole"
    assert main(["experiment", *STUDY, "--workers", "1", "--out", str(whole)]) == 0
    assert (out / "table.md").read_text() == (whole / "table.md").read_text()
    assert metrics(out) == metrics(whole)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_ctrl_c_stops_a_pool_of_too_many_workers_at_once_and_leaves_the_folder_resumable(tmp_path):
    out = tmp_path / "interrupted"
    study = start([*STUDY, "--workers", "100000"], out)
    wait_for(lambda: out.glob("sessions/*/*/*/recordings/episode_0000.npz"), study)
    os.killpg(study.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole group
    assert study.wait(timeout=30) == 130
    err = study.stderr.read()
    assert f"twin experiment: 100000 workers capped at 2 ({SESSIONS} sessions to run, " in err or (
        os.cpu_count() != 2 and "workers capped at" in err
    )
    assert err.rstrip().endswith("twin experiment: interrupted")
    assert live_processes_after(study.pid, timeout=30) == []
    assert (out / "experiment.json").is_file() and not (out / "results.json").exists()
    assert len(sessions_json(out)) < SESSIONS  # stopped, not waited for
    assert not list(out.rglob("*.tmp"))


# A worker's session whose first write is cut by a SIGTERM, as the driver's stop sends it
# (tests/test_bad_input_files.py stops a real pool; here the signal lands mid-write for sure).
TERMINATED_WHILE_WRITING = """
import os, queue, signal, sys
from learning.study import processes
from learning.study.session import SessionConfig

fsync = os.fsync
def terminated_while_writing(fd):
    os.kill(os.getpid(), signal.SIGTERM)
    fsync(fd)
os.fsync = terminated_while_writing
processes._start_worker(queue.SimpleQueue(), os.getppid())
processes._run(SessionConfig("open", "fixed", 0, iterations=1, steps=10, validation_steps=10), sys.argv[1])
sys.exit("the session ran to its end")
"""


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_worker_terminated_while_it_writes_exits_and_leaves_no_temporary_file(tmp_path):
    folder = tmp_path / "subject_00"
    run = subprocess.run(
        [sys.executable, "-c", TERMINATED_WHILE_WRITING, str(folder)], cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=100,
    )
    assert run.returncode == 128 + signal.SIGTERM, run.stderr[-2000:]
    assert "Traceback" not in run.stderr
    assert folder.is_dir() and not (folder / "session.json").exists()  # unfinished: a resume redoes it
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.rglob(".*.npz*"))


@pytest.mark.slow
def test_a_folder_of_another_configuration_is_refused_with_every_differing_field(tmp_path, capsys):
    claim_folder(tmp_path, "experiment.json", ExperimentConfig.quick())
    assert main(["experiment", "--quick", "--subjects", "3", "--seed", "4", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "subjects: 3 here, 2 there" in err and "seed: 4 here, 0 there" in err
    assert list(tmp_path.iterdir()) == [tmp_path / "experiment.json"]


@pytest.mark.slow
def test_a_folder_of_other_files_or_of_a_sweep_is_refused_and_left_alone(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["experiment", "--quick", "--out", str(tmp_path)]) == 2
    assert "holds files but no experiment.json" in capsys.readouterr().err
    sweep = tmp_path / "sweep"
    assert main(["experiment", "--quick", "--seeds", "0", "1", "--ray", "nowhere", "--out", str(sweep)]) == 2
    assert "Cannot reach Ray at 'nowhere' (valid: local, auto, ray://HOST:10001" in capsys.readouterr().err
    assert not sweep.exists()  # an engine that is not up claims no folder
    claim_folder(sweep, "sweep.json", {"boards": ["open"]})
    assert main(["experiment", "--quick", "--out", str(sweep)]) == 2
    assert "holds a seed sweep (run it with --seeds)" in capsys.readouterr().err
    assert main(["experiment", "--quick", "--seeds", "2", "2", "--out", str(tmp_path / "s")]) == 2
    assert "distinct seeds" in capsys.readouterr().err


def test_workers_beyond_the_sessions_and_the_cores_are_capped_with_a_line_saying_so():
    from learning.study.experiment import cap_workers

    notes: list[str] = []
    assert cap_workers(100000, 12, 2, "cores", notes.append) == 2
    assert cap_workers(8, 3, 16, "cores", notes.append) == 3
    assert cap_workers(None, 90, 2, "cores", notes.append) == 2  # the default says nothing
    assert cap_workers(1, 90, 2, "cores", notes.append) == 1
    assert notes == [
        "100000 workers capped at 2 (12 sessions to run, 2 cores)",
        "8 workers capped at 3 (3 sessions to run, 16 cores)",
    ]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_resume_keeps_the_recordings_of_a_session_whose_session_json_is_broken(tmp_path, capsys):
    out = tmp_path / "broken"
    study = ["experiment", "--quick", "--boards", "open", "--methods", "fixed", "--subjects", "1",
             "--iterations", "1", "--out", str(out)]  # fmt: skip
    assert main(study) == 0
    session = out / "sessions" / "open" / "fixed" / "subject_00"
    before = {str(p.relative_to(session)): p.read_bytes() for p in session.rglob("*.npz")}
    assert "recordings/episode_0000.npz" in before and "validation/episode_0000.npz" in before
    (session / "session.json").write_text((session / "session.json").read_text()[:100])  # cut off
    capsys.readouterr()
    assert main(study) == 0
    assert f"kept the files of the unfinished session {session} in subject_00.unfinished-1" in capsys.readouterr().err
    aside = session.with_name("subject_00.unfinished-1")
    assert {str(p.relative_to(aside)): p.read_bytes() for p in aside.rglob("*.npz")} == before
    rerun = json.loads((session / "session.json").read_text())
    assert [row["recording"] for row in rerun["iterations"]] == ["recordings/episode_0000.npz"]
