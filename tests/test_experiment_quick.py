"""``twin experiment --quick`` runs every board and method for real and writes Table II and the figures."""

from __future__ import annotations

import json

import matplotlib.image
import numpy as np
import pytest

from cli.main import main


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiment")
    assert main(["experiment", "--quick", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_quick_experiment_writes_table_ii_for_every_board_and_method(quick):
    results = json.loads((quick / "results.json").read_text())
    assert results["experiment_minutes"] > 0
    table = results["table"]
    assert set(table) == {"walled", "open"}
    for board, methods in table.items():
        assert set(methods) == {"evl", "bayes", "fixed"}
        for cell in methods.values():
            assert cell["subjects"] == 2
            for name in ("L", "delta", "sigma", "phi", "U"):
                mean, std = cell[name]
                assert np.isfinite(mean) and std >= 0
            assert 0 <= cell["delta"][0] <= 1 and 0 <= cell["phi"][0] <= 1
    assert len(results["sessions"]) == 12
    rows = [line for line in (quick / "table.md").read_text().splitlines() if line.startswith("| walled") or line.startswith("| open")]
    # Ours (6 rows), the per-subject counts for 3 method pairs per board, and the paper's (6).
    assert len(rows) == 18 and all(line.count("|") == rows[0].count("|") for line in rows[:6])
    assert sum("better than" in line for line in rows) == 6


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", ["goal_traces", "specificity", "validation"])
def test_the_quick_experiment_draws_the_papers_figures(quick, name):
    image = matplotlib.image.imread(quick / "figures" / f"{name}.png")
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    assert image[..., :3].std() > 0.01  # not a blank canvas


@pytest.mark.slow
def test_unknown_boards_and_methods_end_the_command_with_the_valid_names(tmp_path, capsys):
    assert main(["experiment", "--boards", "round", "--out", str(tmp_path)]) == 2
    assert "Valid boards: open, walled" in capsys.readouterr().err
    assert main(["experiment", "--methods", "evl", "greedy", "--out", str(tmp_path)]) == 2
    assert "Valid methods: bayes, evl, fixed" in capsys.readouterr().err
    assert main(["train", "--method", "greedy", "--out", str(tmp_path)]) == 2
    assert "Valid methods: bayes, evl, fixed" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["train", "experiment"])
@pytest.mark.slow
def test_a_policies_folder_without_the_policy_ends_the_command_with_what_it_expected(
    command, tmp_path, capsys
):
    assert main([command, "--policies", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "expected fixed_" in err and "found none" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["train", "experiment"])
def test_a_posterior_memory_beyond_the_memory_ends_the_command_with_the_valid_range(
    command, tmp_path, capsys
):
    assert main([command, "--posterior-memory", "60", "--out", str(tmp_path / "out")]) == 2
    assert "posterior_memory must be between 0 and memory (50)" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_help_texts_name_the_configurations_defaults(capsys):
    from learning.study.experiment import ExperimentConfig
    from learning.study.session import SessionConfig

    for command, default in (("experiment", ExperimentConfig()), ("train", SessionConfig("open", "evl", 0))):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert f"(default: {default.iterations})" in " ".join(capsys.readouterr().out.split())


def test_the_goal_error_is_the_distance_from_the_goal_position_to_the_intended_goal():
    from learning.study.experiment import goal_error

    assert goal_error({"mu_x": 0.1, "mu_y": 0.0, "intended_goal": [0.4, 0.4]}) == pytest.approx(0.5)
    assert np.isnan(goal_error({"mu_x": 0.1, "mu_y": 0.0, "intended_goal": None}))


def test_paired_wins_count_per_subject_which_method_did_better_on_each_metric():
    from learning.study.experiment import markdown_table, paired_wins, summarize

    def session(method, subject, U, delta):
        validation = {"U": U, "L": U / 10, "delta": delta, "sigma": 50.0, "phi": 0.5,
                      "mu_x": 0.0, "mu_y": 0.0, "fell": False}
        return {"config": {"board": "walled", "method": method, "subject": subject},
                "validation": validation, "iterations": [{"U": U, "fell": False}], "stopped": True}

    sessions = [
        session("evl", 0, U=10.0, delta=0.9), session("bayes", 0, U=20.0, delta=0.5),
        session("evl", 1, U=30.0, delta=0.4), session("bayes", 1, U=25.0, delta=0.6),
        session("evl", 2, U=12.0, delta=0.7),  # no bayes session for subject 2
    ]
    wins = paired_wins(sessions)["walled"]["evl>bayes"]
    assert wins["U"] == [1, 2] and wins["L"] == [1, 2]  # lower is better
    assert wins["delta"] == [1, 2]  # higher is better
    assert wins["sigma"] == [0, 2] and wins["phi"] == [0, 2]  # ties are no win
    assert "| walled | evl better than bayes | 1/2 | 1/2 | 1/2 | 0/2 | 0/2 |" in markdown_table(
        summarize(sessions)
    )


@pytest.mark.parametrize("command", ["train", "experiment"])
def test_no_goal_frame_switches_the_goal_frame_off_and_it_is_on_by_default(command):
    from cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args([command, "--out", "x"]).goal_frame is True
    assert parser.parse_args([command, "--out", "x", "--no-goal-frame"]).goal_frame is False


@pytest.mark.slow
def test_the_map_peaks_script_measures_every_evl_map_of_the_experiment(quick, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "map_peaks.py"
    spec = importlib.util.spec_from_file_location("map_peaks", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main([str(quick)]) == 0
    lines = dict(line.split(" ", 1) for line in capsys.readouterr().out.splitlines())
    assert set(lines) == {"walled", "open"}
    results = json.loads((quick / "results.json").read_text())
    for board, text in lines.items():
        row = json.loads(text)
        evl = [s for s in results["sessions"] if s["config"]["board"] == board and s["config"]["method"] == "evl"]
        assert row["subjects"] == 2 and row["maps"] == sum(len(s["iterations"]) for s in evl)
        assert 0.0 <= row["peaks_apart_median_cm"] <= row["evl_peak_to_goal_median_cm"] + row["posterior_peak_to_goal_median_cm"]
    with pytest.raises(SystemExit) as exit_:
        script.main([str(quick / "figures")])
    assert exit_.value.code == 2 and "no sessions/BOARD/evl/" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, posterior_memory",
    [([], 0), (["--posterior-memory", "all"], None), (["--posterior-memory", "3"], 3)],
)
def test_the_posterior_memory_of_the_command_line_reaches_the_experiment_and_the_participant_study(
    argv, posterior_memory
):
    from cli.commands.experiment import experiment_config
    from cli.commands.participant import participant_config
    from cli.main import build_parser

    parser = build_parser()
    experiment = experiment_config(parser.parse_args(["experiment", *argv, "--out", "x"]))
    participant = participant_config(
        parser.parse_args(["participant", "--id", "P07", "--board", "walled", "--input", "udp:9999", *argv, "--out", "x"])
    )
    assert experiment.posterior_memory == participant.posterior_memory == posterior_memory
    assert experiment.sessions()[0].posterior_memory == posterior_memory


@pytest.mark.parametrize("command", ["train", "experiment"])
def test_goal_step_takes_a_length_and_refuses_nan_zero_and_words(command, capsys):
    from cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args([command, "--out", "x"]).goal_step is None
    assert parser.parse_args([command, "--out", "x", "--goal-step", "0.05"]).goal_step == 0.05
    for bad in ("nan", "0", "-0.1", "far"):
        with pytest.raises(SystemExit):
            parser.parse_args([command, "--out", "x", "--goal-step", bad])
        assert "expected a finite number > 0" in capsys.readouterr().err


def test_a_goal_step_without_the_goal_frame_is_refused_with_what_to_drop():
    from learning.errors import InvalidParameterError
    from learning.study.config import SessionConfig

    assert SessionConfig("open", "evl", 0, goal_step=0.05).goal_step == 0.05
    with pytest.raises(InvalidParameterError, match="drop --no-goal-frame"):
        SessionConfig("open", "evl", 0, goal_step=0.05, goal_frame=False)
    with pytest.raises(InvalidParameterError, match="a length > 0"):
        SessionConfig("open", "evl", 0, goal_step=float("inf"))


def test_a_climb_from_the_ball_needs_a_goal_step_and_an_unknown_origin_lists_the_valid_ones(tmp_path, capsys):
    from learning.errors import InvalidParameterError, UnknownNameError
    from learning.study.config import SessionConfig

    assert SessionConfig("open", "evl", 0, goal_step=0.05, climb_from="ball").climb_from == "ball"
    with pytest.raises(InvalidParameterError, match=r"needs goal_step \(--goal-step M\)"):
        SessionConfig("open", "evl", 0, climb_from="ball")
    with pytest.raises(UnknownNameError, match="Valid climb origins: ball, goal"):
        SessionConfig("open", "evl", 0, goal_step=0.05, climb_from="peak")
    from cli.main import main

    assert main(["train", "--out", str(tmp_path / "x"), "--goal-step", "0.05", "--climb-from", "peak"]) == 2
    assert "Valid climb origins: ball, goal" in capsys.readouterr().err
