"""Rehearsal on the twin: a partner model fitted on what the robot saw, and PPO between episodes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cli.main import main
from learning.errors import InvalidParameterError, LearningError, PartnerFitError
from learning.agent.partner_model import fit_partner, fit_series, held_out_r2, held_out_split, r_squared
from learning.agent.ppo import PPOConfig, load_ppo
from learning.agent.rehearsal import Rehearsal
from learning.agent.reward_env import StartReward, eq10_range, unit_range
from learning.study.session import SessionConfig, pretrained_policy_path, run_session
from twin.gym_env import BoardEnv
from twin.recording import episode_paths, read_episode

TINY = PPOConfig(n_steps=64, batch_size=32)
# Recorded by `python tests/test_rehearsal.py` (only when the sessions are meant to change).
REFERENCE = Path(__file__).parent / "data" / "session_reference.json"
REFERENCE_CASES = ("open_evl", "walled_bayes", "open_fixed")
REFERENCE_KEYS = ("U", "L", "delta", "sigma", "phi", "mu_x", "mu_y")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two 300-step episodes of subject 1 on the open board with the fixed policy."""
    folder = tmp_path_factory.mktemp("fixed")
    config = SessionConfig("open", "fixed", 1, iterations=2, steps=300, validation_steps=50)
    run_session(config, folder)
    return [read_episode(p) for p in episode_paths(folder / "recordings")]


def _vector(policy) -> torch.Tensor:
    return torch.nn.utils.parameters_to_vector(policy.parameters()).detach().clone()


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_partner_model_predicts_held_out_commands_better_than_zero_or_the_mean(recorded):
    x_train, y_train, x_test, y_test = held_out_split(recorded)
    model = fit_series(x_train, y_train)
    prediction = model.predict(x_test)
    assert np.all(np.mean((y_test - prediction) ** 2, axis=0) < np.mean(y_test**2, axis=0))
    assert np.all(r_squared(y_test, prediction) > 0.0)
    assert held_out_r2(recorded) == pytest.approx(r_squared(y_test, prediction).tolist())


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_partner_model_is_a_human_that_drives_the_twin_deterministically(recorded):
    partner = fit_partner(recorded)
    runs = []
    for _ in range(2):
        env = BoardEnv("open", human=partner, steps=40)
        env.reset(seed=3)
        runs.append([env.step(np.zeros(2))[0] for _ in range(40)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))
    commands = np.array(runs[0])[:, 6:8]  # the partner's commands (twin.gym_env.OBS_KEYS)
    assert np.all(np.abs(commands) <= 1.0) and np.any(commands != 0.0)
    assert partner.intended_goal is None and not partner.wants_to_stop


def test_an_episode_too_short_to_fit_says_how_long_it_must_be(recorded):
    short = {k: recorded[0][k][:20] for k in ("ball_position", "ball_velocity", "board_angles",
                                               "human_action", "grip_force")}
    with pytest.raises(PartnerFitError, match="too few to fit a partner model; it needs at least 40"):
        fit_partner([short])
    with pytest.raises(PartnerFitError, match="too few to hold out"):
        held_out_split([*recorded, short])
    assert issubclass(PartnerFitError, LearningError)


def test_the_fit_takes_any_measured_series():
    random = np.random.default_rng(0)
    x = random.standard_normal((500, 5))  # e.g. grip torque and board motion on the hardware
    y = np.clip(x[:, :2] @ np.array([[0.3, 0.0], [0.0, -0.2]]) + 0.01 * random.standard_normal((500, 2)), -1, 1)
    model = fit_series([x[:400]], [y[:400]])
    assert np.all(r_squared(y[400:], model.predict(x[400:])) > 0.95)


def _rehearsal(recorded, seed: int) -> tuple[torch.Tensor, torch.Tensor, dict]:
    env = BoardEnv("open", steps=100)
    model = load_ppo(pretrained_policy_path("open"), env, TINY)
    before = _vector(model.policy)
    rehearse = Rehearsal(model, "open", 128, 100, (0.0, 0.0), seed, TINY)
    row = rehearse(recorded, StartReward((0.05, 0.0)), (0.0, 0.0))
    return before, _vector(model.policy), row


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_rehearsal_of_k_steps_changes_the_policy_and_repeats_for_a_seed(recorded):
    before, after, row = _rehearsal(recorded, seed=0)
    _, again, _ = _rehearsal(recorded, seed=0)
    _, other, _ = _rehearsal(recorded, seed=1)
    assert not torch.equal(before, after)
    assert torch.equal(after, again)
    assert not torch.equal(after, other)
    assert row["rehearsal_steps"] == 128 and row["rehearsal_seconds"] > 0
    assert len(row["partner_r2"]) == 2


def _within_the_kernels_spread(got: dict, expected: dict, steps: int) -> list[str]:
    """The keys where a session's metrics left the spread that BLAS kernels alone make.

    The reference was recorded on another CPU; OpenBLAS kernels round the IK's products
    differently, which moves U, L and sigma by up to 7e-4 relative over three episodes and the
    counted fractions (delta, phi) by a step or two (docs/reproducibility.md). The margins are
    several times that, and far below what a changed reward, learner or subject moves.
    """
    margins = {"U": ("rel", 5e-3), "L": ("rel", 5e-3), "sigma": ("rel", 5e-3),
               "mu_x": ("abs", 2e-4), "mu_y": ("abs", 2e-4),  # [m]
               "delta": ("abs", 3.5 / steps), "phi": ("abs", 3.5 / steps)}
    off = []
    for key, want in expected.items():
        if want is None or got[key] is None:  # a fallen episode's metric (the fall rule)
            if got[key] is not want:
                off.append(f"{key}: {got[key]!r} vs {want!r}")
            continue
        kind, margin = margins[key]
        scale = abs(want) if kind == "rel" else 1.0
        if not abs(got[key] - want) <= margin * scale:
            off.append(f"{key}: {got[key]!r} vs {want!r}")
    return off


def _reference_config(name: str) -> SessionConfig:
    board, method = name.split("_")
    return SessionConfig(board, method, 1, iterations=3, steps=300, validation_steps=300, rehearsal_steps=0)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("name", REFERENCE_CASES)
@pytest.mark.slow
def test_no_rehearsal_reproduces_the_sessions_of_the_base_commit_within_the_kernels_spread(name, tmp_path):
    reference = json.loads(REFERENCE.read_text())["sessions"][name]
    config = _reference_config(name)
    result = run_session(config, tmp_path)
    rows = [*zip(result.iterations, reference["iterations"], strict=True), (result.validation, reference["validation"])]
    assert [_within_the_kernels_spread(got, want, config.steps + 1) for got, want in rows] == [[]] * len(rows)


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_rehearsing_session_records_its_rehearsals_and_the_partner_fit(tmp_path):
    config = SessionConfig(
        "walled", "evl", 1, iterations=2, steps=200, validation_steps=50, ppo=TINY,
        rehearsal_steps=64, reward_shape="eq10",
    )
    run_session(config, tmp_path)
    saved = json.loads((tmp_path / "session.json").read_text())
    assert saved["config"]["rehearsal_steps"] == 64 and saved["config"]["reward_shape"] == "eq10"
    for row in saved["iterations"]:
        assert row["rehearsal_steps"] == 64
        assert row["rehearsal_seconds"] > 0
        assert len(row["partner_r2"]) == 2 and all(np.isfinite(row["partner_r2"]))


@pytest.mark.timeout(240)
def test_fixed_never_rehearses(tmp_path):
    config = SessionConfig("open", "fixed", 1, iterations=2, steps=100, validation_steps=50, rehearsal_steps=512)
    result = run_session(config, tmp_path)
    assert all("rehearsal_steps" not in row for row in result.iterations)
    from stable_baselines3 import PPO

    start = PPO.load(pretrained_policy_path("open"), device="cpu").policy
    end = PPO.load(tmp_path / "policy.zip", device="cpu").policy
    assert torch.equal(_vector(start), _vector(end))


@pytest.mark.parametrize("steps", [-1, 1.5, 200_001, True])
def test_a_bad_rehearsal_budget_names_the_valid_range(steps):
    with pytest.raises(InvalidParameterError, match=r"rehearsal_steps must be an integer from 0 \(off\) to 200000"):
        SessionConfig("open", "evl", 0, rehearsal_steps=steps)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--out", "X", "--rehearsal-steps", "-5"], "from 0 (off) to 200000; got -5"),
        (["train", "--out", "X", "--rehearsal-steps", "1e3"], "from 0 (off) to 200000; got '1e3'"),
        (["train", "--out", "X", "--rehearsal-steps", "999999"], "to 200000; got 999999"),
        (["experiment", "--out", "X", "--rehearsal-steps", "999999"], "to 200000; got 999999"),
        (["train", "--out", "X", "--reward-shape", "flat"], "Valid reward shapes: eq10, log"),
    ],
)
def test_bad_rehearsal_options_end_the_command_with_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)  # a package error: main prints it and returns 2
    except SystemExit as exit_info:  # an argument type: argparse exits
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1
    assert not (tmp_path / "X").exists()


def test_the_eq10_shape_is_the_map_rescaled_linearly_where_the_log_one_bends_it():
    from learning.evl.model import EvlModel
    from learning.evl.grid import StateGrid

    model = EvlModel(StateGrid((-0.2, 0.2), (-0.2, 0.2), (16, 16)), method="evl")
    t = np.linspace(0, 8, 160)
    reward = model.update(np.c_[0.05 + 0.01 * np.cos(t), 0.02 * np.sin(t)], 0.05)
    v = reward.values
    linear = eq10_range(reward).values
    assert linear.min() == 0.0 and linear.max() == 1.0
    assert np.allclose(linear, (v - v.min()) / (v.max() - v.min()))
    # The log rescale lifts the middle of the range; the linear one keeps Eq. 10's proportions.
    middle = (v > v.min() + 0.01 * np.ptp(v)) & (v < v.max() - 0.01 * np.ptp(v))
    assert np.all(unit_range(reward).values[middle] > linear[middle])


def _record_reference() -> None:
    """Writes REFERENCE anew from this tree's sessions."""
    import subprocess
    import tempfile

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    sessions = {}
    for name in REFERENCE_CASES:
        with tempfile.TemporaryDirectory() as out:
            result = run_session(_reference_config(name), out)
        rows = [{k: row[k] for k in REFERENCE_KEYS} for row in result.iterations]
        sessions[name] = {"iterations": rows, "validation": {k: result.validation[k] for k in REFERENCE_KEYS}}
    made_with = (
        "twin train --board BOARD --method METHOD --subject 1 --seed 0 --iterations 3 --steps 300 "
        f"at commit {commit} (python tests/test_rehearsal.py)"
    )
    REFERENCE.write_text(json.dumps({"made_with": made_with, "sessions": sessions}, indent=1) + "\n")
    print(f"wrote {REFERENCE}")


if __name__ == "__main__":
    _record_reference()
