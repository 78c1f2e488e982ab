"""What a session prints and which folders it takes: a fallen or unseen episode has no U, a
folder of another command is refused, every bound and flag is named once and rightly."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli.commands.live_session import live_summary
from learning.errors import BallUnseenError, InvalidParameterError
from learning.study.experiment import markdown_table
from learning.study.live import LiveResult
from learning.study.metrics import episode_text, metric_text
from learning.study.participants import check_participant_id
from learning.study.session import MAX_UNSEEN_EPISODES, Session, SessionConfig
from test_bad_input_cli import assert_one_error_line, twin_cli
from twin.gym_env import BoardEnv

ROOT = Path(__file__).resolve().parents[1]
MEASURED = {"U": 1.25, "L": 0.3, "delta": 0.5, "sigma": 12.0, "phi": 0.7, "fell": False}
FELL = {"U": None, "L": None, "delta": None, "sigma": None, "phi": None, "fell": True}


def test_a_fallen_episode_prints_fell_where_a_measured_one_prints_its_figures():
    assert episode_text(MEASURED) == "U 1.2 m, L 0.30 m, delta 0.50, sigma 12.0, phi 0.70"
    assert metric_text(MEASURED) == "1.2"
    assert episode_text(FELL) == "fell" and metric_text(FELL) == "fell"
    assert episode_text({**FELL, "fell": False, "ball_unseen": True}) == "ball unseen"


def test_a_live_session_whose_validation_fell_ends_with_its_line():
    record = {"iterations": [MEASURED], "discarded": [], "stopped": False, "validation": FELL, "waits_s": [0.5]}
    line = live_summary(LiveResult(True, False, record, Path("out")))
    assert "validation: fell" in line and "wrote out" in line


def test_the_experiment_table_says_fell_where_every_subject_s_episode_fell():
    nan = (math.nan, math.nan)
    cell = {
        "subjects": 2, "U_last": (3.0, 0.5), "last_fell": 0, "U": nan, "validation_fell": 2,
        "goal_error": nan, "L": nan, "delta": nan, "sigma": nan, "phi": nan,
        "iterations": (3.0, 0.0), "stopped": 0,
    }  # fmt: skip
    table = markdown_table({"table": {"open": {"evl": cell}}}, paper=False)
    row = next(line for line in table.splitlines() if line.startswith("| open | evl"))
    assert "nan" not in row and row.count("fell") == 6 and "3.0 ± 0.5" in row


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_default_train_survives_a_fallen_episode_and_says_fell(tmp_path, capsys):
    # Subject 2 lets the ball fall off the open board within 300 steps under the pretrained policy.
    out = tmp_path / "s"
    argv = ["train", "--method", "fixed", "--subject", "2", "--iterations", "1", "--steps", "300", "--out", str(out)]
    code, stdout, stderr = twin_cli(argv, capsys)
    assert code == 0, stderr
    session = json.loads((out / "session.json").read_text())
    assert session["iterations"][0]["fell"] and session["iterations"][0]["U"] is None
    assert "U=fell" in stderr  # the progress bar
    if session["validation"]["fell"]:
        assert "validation: fell" in stdout
    assert (out / "policy.zip").is_file()


def _experiment(tmp_path: Path) -> Path:
    study = tmp_path / "study"
    subject = study / "sessions" / "walled" / "evl" / "subject_07"
    subject.mkdir(parents=True)
    (study / "experiment.json").write_text(json.dumps({"config": {"subjects": 8}}))
    (subject / "session.json").write_text(json.dumps({"config": {"subject": 7}, "iterations": [], "validation": {}}))
    return study


@pytest.mark.parametrize("where", ["", "sessions/walled/evl/subject_07"])
def test_train_refuses_a_folder_in_an_experiment_and_leaves_it_as_it_was(where, tmp_path, capsys):
    study = _experiment(tmp_path)
    before = {p: p.read_bytes() for p in study.rglob("*") if p.is_file()}
    code, _, err = twin_cli(["train", "--board", "walled", "--subject", "7", "--out", str(study / where)], capsys)
    assert_one_error_line(code, err, "train", "is in the study at", "experiment.json", "twin experiment")
    assert {p: p.read_bytes() for p in study.rglob("*") if p.is_file()} == before


@pytest.mark.slow
def test_train_refuses_another_configuration_s_session_and_a_live_one(tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    config = {"board": "walled", "method": "evl", "subject": 7}
    (other / "session.json").write_text(json.dumps({"config": config, "iterations": [], "validation": {}}))
    code, _, err = twin_cli(["train", "--out", str(other)], capsys)
    assert_one_error_line(code, err, "train", "another configuration", "board: \"open\" here, \"walled\" there")
    live = tmp_path / "live"
    live.mkdir()
    (live / "progress.json").write_text("{}")
    code, _, err = twin_cli(["train", "--out", str(live)], capsys)
    assert_one_error_line(code, err, "train", "holds a live session (twin train --human)")


def test_a_participant_study_s_session_is_refused_to_a_live_train_as_well(tmp_path, capsys):
    study = tmp_path / "people"
    (study / "sessions").mkdir(parents=True)
    (study / "study.json").write_text(json.dumps({"config": {}}))
    code, _, err = twin_cli(["train", "--human", "udp:0", "--out", str(study / "sessions")], capsys)
    assert_one_error_line(code, err, "train", "study.json", "twin participant")


@pytest.mark.parametrize("steps", ["300000", "2000000000", "many"])
def test_rehearsal_steps_out_of_range_states_one_bound(steps, tmp_path, capsys):
    code, _, err = twin_cli(["train", "--rehearsal-steps", steps, "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and "0 (off) to 200000" in err and "1000000000" not in err
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_train_s_keyboard_input_without_a_terminal_names_no_other_command_s_flag(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "cli.main", "train", "--human", "keyboard", "--out", str(tmp_path / "s")],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, cwd=ROOT, timeout=60,
    )  # fmt: skip
    assert_one_error_line(run.returncode, run.stderr, "train", "needs a terminal", "udp:PORT")
    assert "--input" not in run.stderr and not (tmp_path / "s").exists()


@pytest.mark.parametrize("text", ["P٠٧", "P０７", "S１"])
def test_a_pseudonym_with_digits_other_than_ascii_is_refused(text):
    with pytest.raises(InvalidParameterError, match="pseudonym"):
        check_participant_id(text)


class BlindCameraEnv(BoardEnv):
    """The twin, recorded as the arm's environment records a camera that never sees the
    ball (``ball_seen`` 0 each step, as :mod:`twin.hardware.episode` writes it)."""

    recorded_series = {"ball_seen": "1"}

    def measured(self):
        return {"ball_seen": 0.0}


@pytest.mark.timeout(120)
@pytest.mark.parametrize("method", ["fixed", "evl"])
@pytest.mark.slow
def test_a_session_whose_camera_never_sees_the_ball_has_no_u_and_stops_with_one_line(method, tmp_path):
    config = SessionConfig("walled", method, 1, iterations=10, steps=20, validation_steps=20)
    session = Session(config, tmp_path, env=BlindCameraEnv("walled", steps=20))
    try:
        with pytest.raises(BallUnseenError, match=f"no step of the last {MAX_UNSEEN_EPISODES} episodes"):
            session.train()
    finally:
        session.close()
    rows = session.iterations
    assert len(rows) == MAX_UNSEEN_EPISODES
    assert all(row["ball_unseen"] and row["U"] is None and episode_text(row) == "ball unseen" for row in rows)
    maps = sorted((tmp_path / "reward_maps").glob("map_*.npz"))
    if method == "evl":  # nothing learned from an unseen ball: every map is the prior
        assert len(maps) == MAX_UNSEEN_EPISODES  # map_0000, then one per episode before the stop
        first = np.load(maps[0])["values"]
        assert all(np.array_equal(np.load(m)["values"], first) for m in maps[1:])
    assert len(list((tmp_path / "recordings").glob("*.npz"))) == MAX_UNSEEN_EPISODES  # kept
