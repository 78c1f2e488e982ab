"""Which gamepad button does what, and which axes tilt the board: a JSON mapping.

Gamepads name their buttons differently (a pad's top button reports ``BTN_NORTH`` on one
driver and ``BTN_WEST`` on another), so ``--gamepad-map FILE`` maps them, as gym-hil's
``controller_config.json`` does. The default map, written out::

    {
      "buttons": {"BTN_START": "ready", "BTN_SOUTH": "done", "BTN_NORTH": "keep",
                  "BTN_WEST": "rerecord", "BTN_SELECT": "quit"},
      "axes": {"roll": "-ABS_Y", "pitch": "-ABS_X"},
      "deadzone": 0.08
    }

``buttons`` maps evdev key names (:data:`BUTTON_CODES`) to an action (:data:`ACTIONS`) and
replaces the default's buttons as a whole; ``axes`` names the absolute axis
(:data:`AXIS_CODES`) whose push sets the roll and the pitch rate, a leading ``-`` inverting
it (evdev reports a stick pushed up or left as negative); ``deadzone`` is the share of an
axis' half-range read as centred. An entry left out keeps the default's. The names are the
kernel's (``linux/input-event-codes.h``), so the map is checked without the device or evdev.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from control.errors import InputError
from control.teleop.live import BUTTONS

ACTIONS: tuple[str, ...] = (*BUTTONS, "quit")
# The joystick and gamepad keys of linux/input-event-codes.h (a kernel ABI), aliases included.
BUTTON_CODES: dict[str, int] = {
    "BTN_TRIGGER": 0x120, "BTN_THUMB": 0x121, "BTN_THUMB2": 0x122, "BTN_TOP": 0x123,
    "BTN_TOP2": 0x124, "BTN_PINKIE": 0x125, "BTN_BASE": 0x126, "BTN_BASE2": 0x127,
    "BTN_BASE3": 0x128, "BTN_BASE4": 0x129, "BTN_BASE5": 0x12A, "BTN_BASE6": 0x12B,
    "BTN_DEAD": 0x12F, "BTN_SOUTH": 0x130, "BTN_A": 0x130, "BTN_EAST": 0x131, "BTN_B": 0x131,
    "BTN_C": 0x132, "BTN_NORTH": 0x133, "BTN_X": 0x133, "BTN_WEST": 0x134, "BTN_Y": 0x134,
    "BTN_Z": 0x135, "BTN_TL": 0x136, "BTN_TR": 0x137, "BTN_TL2": 0x138, "BTN_TR2": 0x139,
    "BTN_SELECT": 0x13A, "BTN_START": 0x13B, "BTN_MODE": 0x13C, "BTN_THUMBL": 0x13D,
    "BTN_THUMBR": 0x13E, "BTN_DPAD_UP": 0x220, "BTN_DPAD_DOWN": 0x221, "BTN_DPAD_LEFT": 0x222,
    "BTN_DPAD_RIGHT": 0x223,
}  # fmt: skip
AXIS_CODES: dict[str, int] = {
    "ABS_X": 0x00, "ABS_Y": 0x01, "ABS_Z": 0x02, "ABS_RX": 0x03, "ABS_RY": 0x04, "ABS_RZ": 0x05,
    "ABS_THROTTLE": 0x06, "ABS_RUDDER": 0x07, "ABS_WHEEL": 0x08, "ABS_GAS": 0x09, "ABS_BRAKE": 0x0A,
    "ABS_HAT0X": 0x10, "ABS_HAT0Y": 0x11, "ABS_HAT1X": 0x12, "ABS_HAT1Y": 0x13,
}  # fmt: skip
ENTRIES: tuple[str, ...] = ("buttons", "axes", "deadzone")
DEADZONE = 0.08  # share of an axis' half-range read as centred (stick drift)
RATES: tuple[str, ...] = ("roll", "pitch")


@dataclasses.dataclass(frozen=True)
class Axis:
    """One rate's axis: its evdev name and sign (-1: pushed toward negative readings is +)."""

    name: str
    sign: float

    @property
    def code(self) -> int:
        return AXIS_CODES[self.name]


@dataclasses.dataclass(frozen=True)
class GamepadMap:
    """What a gamepad's buttons do and which axes set the (roll, pitch) rate command.

    Attributes:
        buttons: evdev key name -> action (:data:`ACTIONS`).
        roll, pitch: The axis of each rate.
        deadzone: Share of an axis' half-range read as centred, in [0, 1).
    """

    buttons: Mapping[str, str]
    roll: Axis
    pitch: Axis
    deadzone: float

    def button_codes(self) -> dict[int, str]:
        """evdev key code -> action."""
        return {BUTTON_CODES[name]: action for name, action in self.buttons.items()}


DEFAULT_MAP = GamepadMap(
    buttons={"BTN_START": "ready", "BTN_SOUTH": "done", "BTN_NORTH": "keep", "BTN_WEST": "rerecord", "BTN_SELECT": "quit"},
    roll=Axis("ABS_Y", -1.0), pitch=Axis("ABS_X", -1.0), deadzone=DEADZONE,
)  # fmt: skip


def _axis(text: Any, rate: str, where: str) -> Axis:
    name = text[1:] if isinstance(text, str) and text.startswith("-") else text
    if not isinstance(name, str) or name not in AXIS_CODES:
        raise InputError(f"{where}: unknown axis {text!r} for {rate}; valid axes: {', '.join(AXIS_CODES)} (a leading - inverts one).")
    return Axis(name, -1.0 if text.startswith("-") else 1.0)


def parse_gamepad_map(data: Any, source: str = "Gamepad map") -> GamepadMap:
    """The map a JSON value (a file's, read by the caller) describes; see the module docstring.

    Raises:
        InputError: (one line) naming the first unknown entry, button, action or axis and
            listing the valid ones.
    """
    where = source
    if not isinstance(data, dict):
        raise InputError(f"{where} is a JSON {type(data).__name__}; expected an object with entries {', '.join(ENTRIES)}.")
    unknown = [k for k in data if k not in ENTRIES]
    if unknown:
        raise InputError(f"{where}: unknown entry {unknown[0]!r}; valid entries: {', '.join(ENTRIES)}.")
    buttons = data.get("buttons", DEFAULT_MAP.buttons)
    if not isinstance(buttons, dict):
        raise InputError(f"{where}: buttons is a JSON {type(buttons).__name__}; expected an object of button name -> action.")
    for name, action in buttons.items():
        if name not in BUTTON_CODES:
            raise InputError(f"{where}: unknown button {name!r}; valid buttons: {', '.join(BUTTON_CODES)}.")
        if action not in ACTIONS:
            raise InputError(f"{where}: button {name} does {action!r}; valid actions: {', '.join(ACTIONS)}.")
    axes = data.get("axes", {})
    if not isinstance(axes, dict) or any(k not in RATES for k in axes):
        odd = next((k for k in axes if k not in RATES), None) if isinstance(axes, dict) else type(axes).__name__
        raise InputError(f"{where}: axes has {odd!r}; expected an object with {' and '.join(RATES)}, each an axis name such as \"-ABS_Y\".")
    roll = _axis(axes["roll"], "roll", where) if "roll" in axes else DEFAULT_MAP.roll
    pitch = _axis(axes["pitch"], "pitch", where) if "pitch" in axes else DEFAULT_MAP.pitch
    if roll.name == pitch.name:
        raise InputError(f"{where}: roll and pitch both read {roll.name}; give each its own axis.")
    deadzone = data.get("deadzone", DEFAULT_MAP.deadzone)
    if isinstance(deadzone, bool) or not isinstance(deadzone, (int, float)) or not 0.0 <= deadzone < 1.0:
        raise InputError(f"{where}: deadzone {deadzone!r}; expected a number in [0, 1).")
    return GamepadMap(dict(buttons), roll, pitch, float(deadzone))
