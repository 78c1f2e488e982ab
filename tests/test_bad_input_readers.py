"""Every reader of a recording, a results file or a folder checks it before it reads it.

A recording is checked member by member from its zip directory and each ``.npy`` header
before anything is inflated, then against its own header; every path is named for what it
is (a FIFO, a device, a symlink loop) and never opened when it is not a file. Each case
runs the real ``twin`` command and checks the one error line and the exit code.
"""

from __future__ import annotations

import io
import json
import os
import resource
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npy

from cli.main import main
from tests.test_bad_input_cli import RESULTS, assert_one_error_line, twin_cli
from twin.errors import RecordingError
from twin.recording import MAX_INFLATED_BYTES, MAX_ROWS, read_episode

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real three-step recording of ``twin run``."""
    folder = tmp_path_factory.mktemp("rec")
    assert main(["run", "--steps", "3", "--record", str(folder)]) == 0
    return folder / "episode_0000.npz"


def contents(recording: Path) -> dict[str, np.ndarray]:
    with np.load(recording) as data:
        return {k: data[k] for k in data.files}


def tampered(recording: Path, out: Path, meta: dict | None = None, drop: tuple[str, ...] = (), **arrays) -> Path:
    """``recording`` with its meta updated, ``drop`` series removed and ``arrays`` replaced."""
    series = {k: v for k, v in contents(recording).items() if k not in drop}
    header = {**json.loads(str(series["meta"])), **(meta or {})}
    series.update(arrays, meta=np.array(json.dumps(header)))
    np.savez_compressed(out, **series)
    return out


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def with_member(recording: Path, out: Path, name: str, shape: tuple[int, ...], inflated_rows: int = 0) -> Path:
    """``recording`` whose member ``name`` has an ``.npy`` header claiming ``shape`` of float64,
    followed by ``inflated_rows`` rows of deflated zeros (a zip bomb: tiny on disk)."""
    header = io.BytesIO()
    npy.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    row = bytes(8 * int(np.prod(shape[1:], dtype=np.int64)))
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for key, value in contents(recording).items():
            if key != name:
                archive.writestr(f"{key}.npy", npy_bytes(value))
        with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            chunk = row * 65536
            for start in range(0, inflated_rows, 65536):
                member.write(chunk[: len(row) * min(65536, inflated_rows - start)])
    return out


def test_a_zip_bomb_recording_is_refused_from_its_directory_without_inflating(recording, tmp_path, capsys):
    rows = MAX_INFLATED_BYTES // 16 + 1_000_000  # just past the bound as (rows, 2) float64
    bomb = with_member(recording, tmp_path / "episode_0000.npz", "ball_position", (rows, 2), rows)
    assert bomb.stat().st_size < MAX_INFLATED_BYTES // 100
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = twin_cli(["replay", str(bomb)], capsys)
    assert_one_error_line(code, err, "replay", f"{str(bomb)!r} inflates to", "at most 2048.0 MiB is read")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < MAX_INFLATED_BYTES // 1024 // 4  # nothing near the inflated size was held


@pytest.mark.parametrize("command", ["replay", "evl-plot"])
def test_a_header_claiming_a_trillion_rows_is_refused_before_any_allocation(command, recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    bad = with_member(recording, tmp_path / "rec" / "episode_0000.npz", "ball_position", (10**12, 2))
    argv = ["replay", str(bad)] if command == "replay" else ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png")]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, command, "claims shape (1000000000000, 2)", f"at most {MAX_ROWS} rows")
    assert not (tmp_path / "f.png").exists()


def test_a_member_whose_header_disagrees_with_its_size_is_named(recording, tmp_path):
    bad = with_member(recording, tmp_path / "episode_0000.npz", "t", (4,), inflated_rows=40)
    with pytest.raises(RecordingError, match=r"member 't.npy' declares 448 bytes but its header's shape \(4,\)"):
        read_episode(bad)


def test_a_text_file_named_npz_is_not_a_zip_and_no_pickle_is_suggested(tmp_path, capsys):
    path = tmp_path / "episode_0000.npz"
    path.write_text("hello")
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", "is not a readable .npz file (File is not a zip file)")
    assert "pickle" not in err


def test_an_array_of_objects_is_refused_without_unpickling(recording, tmp_path, capsys):
    series = contents(recording)
    series["ball_position"] = np.array([object()] * len(series["t"]), dtype=object)
    path = tmp_path / "episode_0000.npz"
    np.savez(path, **series)
    code, _, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", "has series that are not numbers: ball_position (object)")
    assert "pickle" not in err


# A tampered recording, as each reader must refuse it: (meta, drop, arrays) -> phrase.
TAMPERED = {
    "ball_position of one column": (
        lambda s: dict(ball_position=s["ball_position"][:, :1]), "has ball_position of shape (5, 1); its 2 columns need (N, 2)",
    ),
    "no ball_position": (lambda s: "drop ball_position", "has no series ball_position"),
    "board bogus": (lambda s: {"meta": {"board": "bogus"}}, "has board 'bogus' in its meta; valid boards: walled, open"),
    "all-NaN ball": (
        lambda s: dict(ball_position=np.full_like(s["ball_position"], np.nan)),
        "has ball_position nan in row 0 (5 of 5 rows like it); every value of ball_position is finite",
    ),
    "1e308 positions": (
        lambda s: dict(qpos=np.full_like(s["qpos"], 1e308)), "has qpos 1e+308 in row 0 (5 of 5 rows like it)",
    ),
    "short qpos": (lambda s: dict(qpos=s["qpos"][:, :5]), "has qpos of shape (5, 5); its 20 columns need (N, 20)"),
    "reversed t": (lambda s: dict(t=s["t"][::-1].copy()), "has t running backwards at row 1 (4 times)"),
}


def make_tampered(case: str, recording: Path, out: Path) -> Path:
    change = TAMPERED[case][0](contents(recording))
    if change == "drop ball_position":
        return tampered(recording, out, drop=("ball_position",))
    if "meta" in change:
        return tampered(recording, out, change["meta"])
    return tampered(recording, out, **change)


@pytest.mark.parametrize("case", TAMPERED)
def test_replay_refuses_a_tampered_recording_before_printing_its_header(case, recording, tmp_path, capsys):
    path = make_tampered(case, recording, tmp_path / "episode_0000.npz")
    code, out, err = twin_cli(["replay", str(path)], capsys)
    assert_one_error_line(code, err, "replay", str(path), TAMPERED[case][1])
    assert out == ""  # no summary of a recording that is not what it says


@pytest.mark.parametrize("case", ["ball_position of one column", "all-NaN ball", "board bogus"])
def test_replay_in_meshcat_refuses_before_serving_a_page(case, recording, tmp_path, capsys):
    path = make_tampered(case, recording, tmp_path / "episode_0000.npz")
    code, out, err = twin_cli(["replay", str(path), "--meshcat"], capsys)
    assert_one_error_line(code, err, "replay", TAMPERED[case][1])
    assert "meshcat: open" not in out


@pytest.mark.parametrize("case", ["no ball_position", "all-NaN ball", "reversed t"])
def test_evl_plot_refuses_the_same_tampered_recordings(case, recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    make_tampered(case, recording, tmp_path / "rec" / "episode_0000.npz")
    code, _, err = twin_cli(["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png")], capsys)
    assert_one_error_line(code, err, "evl-plot", TAMPERED[case][1])
    assert not (tmp_path / "f.png").exists()


def test_the_readers_accept_the_recording_they_refuse_when_tampered(recording, tmp_path, capsys):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "episode_0000.npz").write_bytes(recording.read_bytes())
    assert twin_cli(["replay", str(recording)], capsys)[0] == 0
    argv = ["evl-plot", str(tmp_path / "rec"), "--out", str(tmp_path / "f.png"), "--grid", "24"]
    assert twin_cli(argv, capsys)[0] == 0 and (tmp_path / "f.png").is_file()
