"""Bad input gets one clear message that says what was wrong and what is valid."""

from __future__ import annotations

import numpy as np
import pytest

import twin
import twin.scene
from cli.main import main
from control.human import Human, ScriptedHuman
from twin.errors import AssetError, InvalidActionError, TwinError


def test_an_unknown_board_raises_a_value_error_listing_the_boards():
    with pytest.raises(ValueError, match="Unknown board 'round'. Valid boards: open, walled"):
        twin.load("round")


@pytest.mark.parametrize(
    "action, message",
    [
        (np.array([np.nan, 0.0]), "must be finite"),
        (np.array([0.0, np.inf]), "must be finite"),
        (np.array([1.5, 0.0]), r"out of range; valid: values in \[-1, 1\]"),
        (np.zeros(3), r"shape \(2,\)"),
    ],
)
def test_a_bad_robot_action_is_rejected_with_what_is_valid(action, message):
    env = twin.load("open", seed=0)
    env.reset()
    with pytest.raises(InvalidActionError, match=message):
        env.step(action)


def test_a_human_returning_nan_is_rejected_too():
    env = twin.load("open", seed=0, human=ScriptedHuman(lambda t: np.array([np.nan, 0.0])))
    env.reset()
    with pytest.raises(InvalidActionError, match="human's action must be finite"):
        env.step(np.zeros(2))


def test_a_missing_mjcf_file_is_named(monkeypatch, tmp_path):
    monkeypatch.setattr(twin.scene, "MJCF_DIR", tmp_path)
    twin.scene._compiled.cache_clear()
    try:
        with pytest.raises(AssetError, match=r"walled\.xml' is missing"):
            twin.scene.load_model("walled")
    finally:
        twin.scene._compiled.cache_clear()


def test_a_malformed_mjcf_file_is_named_with_the_parser_message(monkeypatch, tmp_path):
    (tmp_path / "walled.xml").write_text("<mujoco><worldbody><body name='board'></worldbody>")
    monkeypatch.setattr(twin.scene, "MJCF_DIR", tmp_path)
    twin.scene._compiled.cache_clear()
    try:
        with pytest.raises(AssetError, match="does not parse"):
            twin.scene.load_model("walled")
    finally:
        twin.scene._compiled.cache_clear()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--board", "round"], "invalid choice: 'round' (choose from 'walled', 'open')"),
        (["run", "--steps", "-3"], "expected an integer in 1..200000, got -3"),
        (["run", "--episodes", "two"], "expected an integer in 1..100000, got 'two'"),
        (["fly"], "invalid choice: 'fly'"),
    ],
)
def test_a_bad_cli_argument_exits_2_with_one_clear_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1


def test_errors_of_the_twin_share_one_base_class():
    assert issubclass(AssetError, TwinError) and issubclass(InvalidActionError, TwinError)


def test_the_human_interface_needs_act():
    with pytest.raises(TypeError):
        Human()  # type: ignore[abstract]


@pytest.mark.slow
def test_an_unknown_robot_policy_names_the_valid_ones(capsys):
    assert main(["run", "--robot", "wizard", "--steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "Unknown robot policy 'wizard'" in err and "level" in err and "PATH.zip" in err
