"""A gamepad map file: which buttons do what and which axes tilt the board, checked at start."""

from __future__ import annotations

import json
import re
from pathlib import Path

import evdev  # the 'gamepad' extra; the dev extra installs it for these tests
import pytest

from cli.commands.live_session import read_gamepad_map
from control.errors import InputError
from control.teleop.gamepad import StickMap
from control.teleop.gamepad_map import ACTIONS, BUTTON_CODES, DEFAULT_MAP, parse_gamepad_map
from test_bad_input_cli import assert_one_error_line, twin_cli

ROOT = Path(__file__).resolve().parents[1]
STICK = evdev.AbsInfo(value=0, min=-32768, max=32767, fuzz=16, flat=0, resolution=0)


def documented_map() -> dict:
    """The default map as docs/participants.md writes it out (its first ```json block)."""
    text = (ROOT / "docs" / "participants.md").read_text()
    return json.loads(re.search(r"```json\n(.*?)```", text, re.DOTALL).group(1))


def test_the_documented_map_is_the_default_one():
    assert parse_gamepad_map(documented_map()) == DEFAULT_MAP
    assert set(DEFAULT_MAP.buttons.values()) == set(ACTIONS), "every action has a default button"


def test_the_kernel_s_button_and_axis_codes_are_evdev_s():
    from control.teleop.gamepad_map import AXIS_CODES

    for name, code in [*BUTTON_CODES.items(), *AXIS_CODES.items()]:
        assert getattr(evdev.ecodes, name) == code, name


def test_a_map_file_swaps_the_axes_and_the_buttons(tmp_path):
    path = tmp_path / "pad.json"
    path.write_text(json.dumps({
        "buttons": {"BTN_A": "ready", "BTN_B": "rerecord", "BTN_MODE": "quit"},
        "axes": {"roll": "ABS_RY", "pitch": "-ABS_RX"}, "deadzone": 0.0,
    }))  # fmt: skip
    pad = read_gamepad_map(str(path))
    assert pad.button_codes() == {evdev.ecodes.BTN_A: "ready", evdev.ecodes.BTN_B: "rerecord", evdev.ecodes.BTN_MODE: "quit"}
    stick = StickMap(STICK, STICK, pad.deadzone, pad.roll, pad.pitch)
    e = evdev.ecodes
    assert not stick.apply(evdev.InputEvent(0, 0, e.EV_ABS, e.ABS_Y, -32768)), "the left stick no longer steers"
    assert stick.apply(evdev.InputEvent(0, 0, e.EV_ABS, e.ABS_RY, 32767))
    assert stick.apply(evdev.InputEvent(0, 0, e.EV_ABS, e.ABS_RX, -32768))
    assert stick.command() == pytest.approx([1.0, 1.0], abs=1e-4)  # right stick down: roll +, left: pitch +


def test_entries_left_out_keep_the_default_s(tmp_path):
    pad = parse_gamepad_map({"axes": {"pitch": "ABS_HAT0X"}})
    assert pad.buttons == DEFAULT_MAP.buttons and pad.roll == DEFAULT_MAP.roll and pad.pitch.name == "ABS_HAT0X"


@pytest.mark.parametrize(
    "content, phrases",
    [
        ('{"buttons": {"BTN_JUMP": "ready"}}', ["unknown button 'BTN_JUMP'", "valid buttons: BTN_TRIGGER", "BTN_START"]),
        ('{"buttons": {"BTN_A": "fire"}}', ["button BTN_A does 'fire'", "valid actions: ready, done, keep, rerecord, quit"]),
        ('{"axes": {"roll": "ABS_Q"}}', ["unknown axis 'ABS_Q' for roll", "valid axes: ABS_X, ABS_Y"]),
        ('{"axes": {"yaw": "ABS_X"}}', ["axes has 'yaw'", "roll and pitch"]),
        ('{"axes": {"roll": "ABS_X", "pitch": "-ABS_X"}}', ["roll and pitch both read ABS_X"]),
        ('{"deadzone": 1.5}', ["deadzone 1.5", "[0, 1)"]),
        ('{"button": {}}', ["unknown entry 'button'", "valid entries: buttons, axes, deadzone"]),
        ('["BTN_A"]', ["is a JSON list", "buttons, axes, deadzone"]),
        ('{"buttons": {"BTN_A": "ready",}', ["is not JSON", "The gamepad map"]),
    ],
)
def test_a_bad_map_ends_the_command_with_one_line_before_anything_is_written(content, phrases, tmp_path, capsys):
    path = tmp_path / "pad.json"
    path.write_text(content)
    out = tmp_path / "out"
    code, _, err = twin_cli(["train", "--human", "gamepad", "--gamepad-map", str(path), "--out", str(out)], capsys)
    assert_one_error_line(code, err, "train", f"Gamepad map '{path}'", *phrases)
    assert not out.exists()
    with pytest.raises(InputError):
        read_gamepad_map(str(path))


def test_a_map_for_an_input_without_a_gamepad_is_refused(tmp_path, capsys):
    path = tmp_path / "pad.json"
    path.write_text("{}")
    out = tmp_path / "out"
    argv = ["participant", "--id", "P01", "--input", "udp:127.0.0.1:0", "--gamepad-map", str(path), "--out", str(out)]
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "participant", "--gamepad-map is for a gamepad", "given input udp")
    assert not out.exists()
