"""``twin experiment --quick`` runs every board and method for real and writes Table II and the figures."""

from __future__ import annotations

import json

import matplotlib.image
import numpy as np
import pytest

from twin.cli import main


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiment")
    assert main(["experiment", "--quick", "--out", str(out)]) == 0
    return out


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
    # Ours (6 rows) and the paper's (6 rows).
    assert len(rows) == 12 and all(line.count("|") == rows[0].count("|") for line in rows[:6])


@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", ["goal_traces", "specificity", "validation"])
def test_the_quick_experiment_draws_the_papers_figures(quick, name):
    image = matplotlib.image.imread(quick / "figures" / f"{name}.png")
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    assert image[..., :3].std() > 0.01  # not a blank canvas


def test_unknown_boards_and_methods_end_the_command_with_the_valid_names(tmp_path, capsys):
    assert main(["experiment", "--boards", "round", "--out", str(tmp_path)]) == 2
    assert "Valid boards: open, walled" in capsys.readouterr().err
    assert main(["experiment", "--methods", "evl", "greedy", "--out", str(tmp_path)]) == 2
    assert "Valid methods: bayes, evl, fixed" in capsys.readouterr().err
    assert main(["train", "--method", "greedy", "--out", str(tmp_path)]) == 2
    assert "Valid methods: bayes, evl, fixed" in capsys.readouterr().err


def test_the_help_texts_name_the_configurations_defaults(capsys):
    from learning.experiment import ExperimentConfig
    from learning.session import SessionConfig

    for command, default in (("experiment", ExperimentConfig()), ("train", SessionConfig("open", "evl", 0))):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert f"(default: {default.iterations})" in " ".join(capsys.readouterr().out.split())


def test_the_goal_error_is_the_distance_from_the_goal_position_to_the_intended_goal():
    from learning.experiment import goal_error

    assert goal_error({"mu_x": 0.1, "mu_y": 0.0, "intended_goal": [0.4, 0.4]}) == pytest.approx(0.5)
    assert np.isnan(goal_error({"mu_x": 0.1, "mu_y": 0.0, "intended_goal": None}))
