"""Commands from a gamepad's left analog stick, read through Linux evdev.

The paper's subjects steered with a controller's analog input; here the left stick sets
the rate: push it up and the ball rolls away from you toward the robot (roll +), push it
left and the ball rolls to your left, +x (pitch +), as with the keyboard's arrows. The
buttons (:data:`control.teleop.gamepad_map.DEFAULT_MAP`): Start says ready (the next
episode may begin), South (A or cross) says the ball is where you want it, North (Y or
triangle) keeps an episode whose input was lost, West (X or square) discards the episode
in play and plays it again, Select (Back) ends the session. ``--gamepad-map FILE``
(:mod:`control.teleop.gamepad_map`) maps other buttons and axes. A stick held still sends
no events, so the input counts as live while the device is there; when it goes away
(unplugged) the hand holds.

Needs the optional extra: ``pip install 'mico-board-twin[gamepad]'`` (evdev, Linux only).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from control.errors import InputError
from control.teleop.gamepad_map import DEADZONE, DEFAULT_MAP, Axis, GamepadMap
from control.teleop.live import HOLD_AFTER, LiveHuman


def import_evdev() -> Any:
    """The evdev module, or an InputError saying how to install it."""
    try:
        import evdev
    except ImportError as exc:
        raise InputError(
            "Gamepad input needs the evdev package (Linux only): "
            "pip install 'mico-board-twin[gamepad]'."
        ) from exc
    return evdev


def normalise_axis(value: int, info: Any, deadzone: float = DEADZONE) -> float:
    """An absolute axis reading mapped to [-1, 1], with a dead zone around the centre.

    Args:
        value: Raw reading.
        info: The axis' ``evdev.AbsInfo`` (its ``min``, ``max`` and ``flat``).
        deadzone: Fraction of the half-range read as 0; the device's own ``flat`` counts
            if it is larger. Outside it the output rises linearly from 0 to 1.
    """
    half = (info.max - info.min) / 2.0
    if half <= 0:
        return 0.0
    n = float(np.clip((value - (info.max + info.min) / 2.0) / half, -1.0, 1.0))
    dead = max(deadzone, info.flat / half)
    if abs(n) <= dead:
        return 0.0
    return float(np.sign(n) * (abs(n) - dead) / (1.0 - dead))


class StickMap:
    """Follows the two axes of the rates through evdev events; gives the (roll, pitch) command.

    Args:
        roll_info: ``AbsInfo`` of the roll rate's axis (by default ``ABS_Y``, up negative
            as evdev reports it), current value included.
        pitch_info: ``AbsInfo`` of the pitch rate's axis (by default ``ABS_X``).
        deadzone: See :func:`normalise_axis`.
        roll, pitch: Which axis sets each rate, and its sign (:mod:`control.teleop.gamepad_map`).
    """

    def __init__(
        self, roll_info: Any, pitch_info: Any, deadzone: float = DEADZONE,
        roll: Axis = DEFAULT_MAP.roll, pitch: Axis = DEFAULT_MAP.pitch,
    ) -> None:  # fmt: skip
        if not 0.0 <= deadzone < 1.0:
            raise InputError(f"Stick dead zone must lie in [0, 1), got {deadzone!r}.")
        self._ev_abs = import_evdev().ecodes.EV_ABS
        self._axes = (roll, pitch)
        self._info = {roll.code: roll_info, pitch.code: pitch_info}
        self._value = {roll.code: roll_info.value, pitch.code: pitch_info.value}
        self.deadzone = deadzone

    def apply(self, event: Any) -> bool:
        """Takes one ``evdev.InputEvent``; True if it moved one of the rates' axes."""
        if event.type != self._ev_abs or event.code not in self._value:
            return False
        self._value[event.code] = event.value
        return True

    def command(self) -> np.ndarray:
        """(roll, pitch) rate in [-1, 1]: by default stick up rolls the ball away, stick left to +x."""
        return np.array([
            axis.sign * normalise_axis(self._value[axis.code], self._info[axis.code], self.deadzone)
            for axis in self._axes
        ])  # fmt: skip


def find_gamepads() -> list[str]:
    """Paths of the readable evdev devices that look like a gamepad or joystick."""
    evdev = import_evdev()
    e = evdev.ecodes
    found = []
    for path in evdev.list_devices():
        try:
            device = evdev.InputDevice(path)
        except OSError:
            continue
        with device:
            # absinfo=False: the axes as codes (with it they are (code, AbsInfo) pairs).
            caps = device.capabilities(absinfo=False)
        axes, keys = caps.get(e.EV_ABS, []), caps.get(e.EV_KEY, [])
        # Touchpads have X/Y axes too; joystick and gamepad buttons tell them apart.
        if e.ABS_X in axes and e.ABS_Y in axes and any(e.BTN_JOYSTICK <= k < e.BTN_DIGI for k in keys):
            found.append(path)
    return found


def _open(evdev: Any, path: str, mapping: GamepadMap) -> tuple[Any, StickMap]:
    """The evdev device at ``path`` and the map of the axes ``mapping`` names."""
    e = evdev.ecodes
    try:
        device = evdev.InputDevice(path)
    except OSError as exc:
        raise InputError(f"Cannot read the gamepad {path}: {exc}.") from exc
    axes = device.capabilities(absinfo=False).get(e.EV_ABS, [])
    missing = [a.name for a in (mapping.roll, mapping.pitch) if a.code not in axes]
    if missing:
        device.close()
        raise InputError(f"The device {path} ({device.name}) has no axis {' or '.join(missing)}; give a --gamepad-map naming axes it has.")
    try:
        return device, StickMap(
            device.absinfo(mapping.roll.code), device.absinfo(mapping.pitch.code), mapping.deadzone,
            mapping.roll, mapping.pitch,
        )  # fmt: skip
    except InputError:
        device.close()
        raise


class GamepadHuman(LiveHuman):
    """The left stick of an evdev gamepad sets the human's rate command.

    Args:
        device: Path of the evdev device (``/dev/input/eventN``); the first gamepad found
            by default.
        gamepad_map: Its buttons and axes (:mod:`control.teleop.gamepad_map`).
        hold_after: Time [s] without a sign of the device after which the hand holds.

    Raises:
        InputError: If evdev is missing, no gamepad is found, or the device cannot be read
            or lacks the map's axes.
    """

    def __init__(
        self, device: str | None = None, gamepad_map: GamepadMap = DEFAULT_MAP, hold_after: float = HOLD_AFTER
    ) -> None:
        evdev = import_evdev()
        if device is None:
            pads = find_gamepads()
            if not pads:
                raise InputError(
                    f"No gamepad found among {len(evdev.list_devices())} readable input devices. "
                    "Plug one in, check read access to /dev/input/event* (the 'input' group), "
                    "or name one as the input: gamepad:/dev/input/eventN."
                )
            device = pads[0]
        super().__init__(hold_after)
        try:
            self._device, self._map = _open(evdev, device, gamepad_map)
        except InputError:
            super().close()
            raise
        self._buttons = gamepad_map.button_codes()
        self._ev_key = evdev.ecodes.EV_KEY
        self.submit(self._map.command(), time.monotonic_ns())
        self.start_reader(self._device.fd, idle=True)

    @property
    def source(self) -> str:
        return f"gamepad {self._device.path} ({self._device.name})"

    def on_readable(self) -> None:
        now = time.monotonic_ns()
        moved = False
        try:
            events = list(self._device.read())
        except BlockingIOError:
            return  # woken without an event: nothing to read after all
        for event in events:
            moved = self._map.apply(event) or moved
            if event.type == self._ev_key and event.value == 1 and event.code in self._buttons:
                button = self._buttons[event.code]
                if button == "quit":
                    self.request_stop("Select pressed")
                else:
                    self.press(button)
        if moved:
            self.submit(self._map.command(), now)
        else:
            self.heartbeat(now)

    def on_idle(self, now_ns: int) -> None:
        self.heartbeat(now_ns)

    def close(self) -> None:
        super().close()
        self._device.close()
