"""``twin compare`` pools experiment runs and compares two methods subject by subject."""

from __future__ import annotations

import json

import pytest

from cli.main import main
from learning.errors import InvalidParameterError
from learning.study.experiment import RESULTS_FORMAT
from learning.study.pooling import load_sessions, paired_differences


def _session(method, seed, subject, U, iterations=3, goal=(0.0, 0.0), fell=False, **options):
    validation = {"U": U, "L": None if U is None else U / 10, "delta": 0.5, "sigma": 50.0, "phi": 0.5,
                  "mu_x": 0.0, "mu_y": 0.0, "intended_goal": list(goal), "fell": fell}
    if fell:
        validation.update(U=None, L=None, delta=None, sigma=None, phi=None)
    trained = [{"U": 5.0 if U is None else U, "mu_x": 0.01 * k, "mu_y": 0.0, "fell": False} for k in range(iterations)]
    return {"config": {"board": "walled", "method": method, "seed": seed, "subject": subject, **options},
            "validation": validation, "iterations": trained, "stopped": True}


def _write(path, sessions):
    path.write_text(json.dumps({"format": RESULTS_FORMAT, "version": 1, "sessions": sessions}))
    return path


@pytest.fixture
def two_runs(tmp_path):
    # Seed 0: evl 10 vs bayes 14, 20 vs 22; seed 1 (the same subject index, another person): 30 vs 27.
    first = _write(tmp_path / "s0.json", [
        _session("evl", 0, 0, 10.0, iterations=2, goal=(0.3, 0.4)), _session("bayes", 0, 0, 14.0),
        _session("evl", 0, 1, 20.0), _session("bayes", 0, 1, 22.0),
        _session("fixed", 0, 0, 40.0),
    ])
    second = _write(tmp_path / "s1.json", [_session("evl", 1, 0, 30.0), _session("bayes", 1, 0, 27.0)])
    return [first, second]


def test_runs_of_different_seeds_pool_into_more_subjects_with_paired_differences(two_runs):
    rows = {r.metric: r for r in paired_differences(load_sessions(two_runs), "evl", "bayes")}
    u = rows["U"]
    # Differences -4, -2, +3: mean -1, sample variance (9 + 1 + 16) / 2 = 13, so SE sqrt(13 / 3).
    assert (u.subjects, u.a_better) == (3, 2)
    assert (u.mean_a, u.mean_b, u.difference) == pytest.approx((20.0, 21.0, -1.0))
    assert u.standard_error == pytest.approx(13**0.5 / 3**0.5)
    assert rows["iterations"].difference == pytest.approx(-1 / 3) and rows["iterations"].a_better == 1
    assert rows["goal_error"].mean_a == pytest.approx(0.5 / 3)
    assert rows["delta"].a_better == 0  # a tie is no win


@pytest.mark.slow
def test_compare_prints_the_table_and_the_same_run_twice_is_refused(two_runs, capsys):
    assert main(["compare", *map(str, two_runs)]) == 0
    assert "| walled | U | 20 | 21 | -1 ± 2.1 | 2/3 |" in capsys.readouterr().out
    assert main(["compare", str(two_runs[0]), str(two_runs[0])]) == 2
    assert "s0.json is given twice; give each results.json once" in capsys.readouterr().err
    copy = two_runs[0].with_name("copy.json")
    copy.write_bytes(two_runs[0].read_bytes())
    assert main(["compare", str(two_runs[0]), str(copy)]) == 2
    assert "pool runs of different seeds" in capsys.readouterr().err


def test_a_file_that_is_not_an_experiments_results_says_what_was_expected(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["compare", str(bad)]) == 2
    assert "is not the results.json of `twin experiment`" in capsys.readouterr().err
    with pytest.raises(InvalidParameterError, match="'sessions'"):
        load_sessions([_write(tmp_path / "empty.json", [{"validation": {}}])])


def test_methods_no_subject_ran_both_of_name_the_methods_there_are(two_runs):
    with pytest.raises(InvalidParameterError, match=r"\['bayes', 'evl', 'fixed'\]"):
        paired_differences(load_sessions(two_runs), "evl", "ppo")


def test_a_learner_variant_from_a_run_of_its_own_pools_against_the_main_runs(two_runs, tmp_path):
    from learning.study.pooling import session_label

    # The paper's methods (the latest episode's posterior) are the default; full memory is named.
    assert session_label({"method": "bayes", "posterior_memory": 0, "goal_frame": True}) == "bayes"
    assert session_label({"method": "bayes", "posterior_memory": None}) == "bayes[posterior_memory=None]"
    variant = _write(tmp_path / "variant.json", [
        _session("bayes", 0, 0, 30.0, posterior_memory=None), _session("bayes", 0, 1, 20.0, posterior_memory=None),
    ])
    rows = paired_differences(load_sessions([*two_runs, variant]), "evl", "bayes[posterior_memory=None]")
    u = next(r for r in rows if r.metric == "U")
    assert (u.subjects, u.difference, u.a_better) == (2, pytest.approx(-10.0), 1)


def test_a_fallen_validation_loses_its_pair_and_stays_out_of_the_mean_and_two_fallen_ones_count_for_neither(tmp_path):
    run = _write(tmp_path / "falls.json", [
        _session("evl", 0, 0, 10.0), _session("bayes", 0, 0, 14.0),             # evl better
        _session("evl", 0, 1, None, fell=True), _session("bayes", 0, 1, 30.0),  # evl fell: a loss
        _session("evl", 0, 2, None, fell=True), _session("bayes", 0, 2, None, fell=True),  # neither
        _session("evl", 0, 3, 12.0), _session("bayes", 0, 3, 11.0),             # bayes better
    ])
    rows = {r.metric: r for r in paired_differences(load_sessions([run]), "evl", "bayes")}
    u = rows["U"]
    assert (u.subjects, u.a_better, u.a_fell, u.b_fell, u.both_fell) == (3, 1, 1, 0, 1)
    assert (u.mean_a, u.mean_b, u.difference) == pytest.approx((11.0, 12.5, -1.5))
    assert 0 < u.sign_p <= 1
    assert rows["goal_error"].subjects == 3  # a fallen validation's goal error is failed too
    # The last training episodes did not fall: all four pairs count there.
    assert rows["U_last"].subjects == 4 and rows["U_last"].a_fell == 0
    assert rows["goal_jump"].difference == pytest.approx(0.0)


def test_the_sign_test_of_ten_wins_and_no_loss_is_two_halves_to_the_tenth():
    from learning.study.pooling import PairedDifference  # noqa: F401 (the row type)
    sessions = []
    for k in range(10):
        sessions += [_session("evl", 0, k, 1.0), _session("bayes", 0, k, 2.0)]
    u = {r.metric: r for r in paired_differences(sessions, "evl", "bayes")}["U"]
    assert u.sign_p == pytest.approx(2 * 0.5**10)


def test_a_sweep_of_an_ablation_pools_its_methods_under_their_variant_names(tmp_path):
    from learning.study.sweep import pool_seeds, pooled_markdown

    for seed in (0, 1):
        (tmp_path / f"seed_{seed}").mkdir()
        _write(tmp_path / f"seed_{seed}" / "results.json", [
            _session("evl", seed, 0, 10.0 + seed, posterior_memory=None),
            _session("bayes", seed, 0, 14.0, posterior_memory=None),
        ])
    pooled = pool_seeds(tmp_path, [0, 1], ["evl", "bayes"])
    assert pooled["labels"] == {"evl": "evl[posterior_memory=None]", "bayes": "bayes[posterior_memory=None]"}
    u = next(r for r in pooled["pairs"]["evl-bayes"] if r["metric"] == "U")
    assert (u["subjects"], u["a_better"], u["difference"]) == (2, 2, pytest.approx(-3.5))
    table = pooled_markdown(pooled)
    assert "## evl[posterior_memory=None] - bayes[posterior_memory=None]" in table
    assert "| walled | U | 10.5 | 14 | -3.5 ± 0.5 | 2/2 |" in table
