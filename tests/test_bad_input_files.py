"""Nothing lost on a full disk, a second writer or a broken file; every input file bounded.

Each case runs the real ``twin`` command (``cli.main.main``, or a subprocess where a second
process is the point) and checks the one error line, the exit code, and that nothing
finished is lost or half written.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.test_bad_input_cli import assert_one_error_line, leftovers, twin_cli
from twin.errors import FolderInUseError
from twin.outputs import LOCK_NAME, lock_folder

REPO = Path(__file__).resolve().parents[1]


# --- A second writer of one folder ---------------------------------------------------------


@pytest.fixture
def held_folder(tmp_path):
    """A folder whose lock another live process holds: (folder, that process's pid)."""
    folder = tmp_path / "held"
    code = textwrap.dedent(
        f"""
        import sys, time
        from twin.outputs import lock_folder
        lock = lock_folder({str(folder)!r})
        print("held", flush=True)
        sys.stdin.read()  # until the test closes the pipe
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield folder, proc.pid
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)


@pytest.mark.parametrize(
    "argv, what",
    [
        (["train", "--iterations", "1", "--steps", "5", "--out"], "Session folder"),
        (["experiment", "--quick", "--subjects", "1", "--iterations", "1", "--out"], "Experiment folder"),
    ],
    ids=["train", "experiment"],
)
def test_a_second_writer_of_a_folder_is_refused_naming_the_owner(held_folder, argv, what, capsys):
    folder, pid = held_folder
    code, _, err = twin_cli([*argv, str(folder)], capsys)
    assert_one_error_line(code, err, argv[0], f"{what} '{folder}' is in use by process {pid}")
    assert [p.name for p in folder.iterdir()] == [LOCK_NAME]  # nothing of the second written


def test_the_lock_of_a_dead_owner_is_taken_over_and_names_the_new_one(tmp_path):
    (tmp_path / LOCK_NAME).write_text("4194999\n")  # a pid past Linux's pid_max: never alive
    with lock_folder(tmp_path) as lock:
        assert lock.path.read_text() == f"{os.getpid()}\n"
        # flock locks belong to an open file: a second open in this process is refused too.
        with pytest.raises(FolderInUseError, match=f"in use by process {os.getpid()}"):
            lock_folder(tmp_path)
    with lock_folder(tmp_path):  # released: free again
        pass


def test_an_experiment_that_cannot_start_leaves_no_folder_and_no_lock(tmp_path, capsys):
    out = tmp_path / "new"
    code, _, err = twin_cli(["experiment", "--quick", "--ray", "nowhere", "--out", str(out)], capsys)
    assert_one_error_line(code, err, "experiment", "Cannot reach Ray at 'nowhere'")
    assert not out.exists()


# --- A full disk -----------------------------------------------------------------------------


def twin_with_file_limit(limit: int, argv: list[str]) -> subprocess.CompletedProcess:
    """``twin ARGV`` in a process that may write no file past ``limit`` [bytes]
    (``RLIMIT_FSIZE``): every write beyond fails as on a full disk (Python ignores SIGXFSZ)."""

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-m", "cli.main", *argv], preexec_fn=limited, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=240,
    )


def test_a_full_disk_ends_twin_run_before_the_episode_with_one_line(tmp_path):
    result = twin_with_file_limit(100_000, ["run", "--record", str(tmp_path)])
    assert_one_error_line(result.returncode, result.stderr, "run", f"Recording folder '{tmp_path}' has no room for the next episode", "File too large")
    assert list(tmp_path.iterdir()) == []  # no half file, no reservation left


@pytest.mark.timeout(300)
def test_a_full_disk_in_twin_train_leaves_every_file_whole_or_absent(tmp_path):
    # The first reward map (about 64 kB) fits, the second (about 82 kB) does not.
    result = twin_with_file_limit(72_000, ["train", "--iterations", "1", "--steps", "5", "--out", str(tmp_path)])
    assert_one_error_line(result.returncode, result.stderr, "train", "map_0001.npz' could not be written: File too large")
    assert (tmp_path / "reward_maps" / "map_0000.npz").is_file()
    assert not (tmp_path / "reward_maps" / "map_0001.npz").exists()
    for path in tmp_path.rglob("*.npz"):
        with np.load(path) as data:
            assert all(data[k].size >= 0 for k in data.files)  # every member inflates
    assert leftovers(tmp_path) == []
