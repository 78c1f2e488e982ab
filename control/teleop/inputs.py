"""The teleoperation inputs by name: ``keyboard``, ``gamepad[:DEVICE]``, ``udp:[HOST:]PORT``."""

from __future__ import annotations

import dataclasses

from control.errors import InputError
from control.teleop.gamepad_map import DEFAULT_MAP, GamepadMap
from control.teleop.live import LiveHuman

INPUT_FORMS: tuple[str, ...] = ("keyboard", "gamepad", "gamepad:DEVICE", "udp:PORT", "udp:HOST:PORT")
# `udp:PORT` listens on this machine only: anyone who can reach the port steers the
# human's edge, so opening it to the network takes an explicit `udp:0.0.0.0:PORT`.
LOOPBACK = "127.0.0.1"


@dataclasses.dataclass(frozen=True)
class InputSpec:
    """A parsed ``--input`` value.

    Attributes:
        kind: ``"keyboard"``, ``"gamepad"`` or ``"udp"``.
        device: The gamepad's evdev path, or None for the first gamepad found.
        host: Address the UDP input listens on (default: this machine only).
        port: UDP port (0: any free port).
    """

    kind: str
    device: str | None = None
    host: str = LOOPBACK
    port: int = 0


def parse_input(text: str) -> InputSpec:
    """Parses an input name; see :data:`INPUT_FORMS`.

    Raises:
        InputError: (a ValueError) listing the valid forms.
    """
    kind, _, rest = text.partition(":")
    if kind == "keyboard" and not rest:
        return InputSpec("keyboard")
    if kind == "gamepad":
        return InputSpec("gamepad", device=rest or None)
    if kind == "udp" and rest:
        host, _, port = rest.rpartition(":")
        if port.isdigit() and int(port) <= 65535:
            return InputSpec("udp", host=host.strip("[]") or LOOPBACK, port=int(port))
    raise InputError(
        f"Unknown input {text!r}. Valid inputs: {', '.join(INPUT_FORMS)} "
        "(PORT in 0..65535, 0 for any free port)."
    )


def open_input(spec: InputSpec | str, gamepad_map: GamepadMap | None = None) -> LiveHuman:
    """Opens the input (a gamepad with ``gamepad_map``'s buttons and axes, default
    :data:`control.teleop.gamepad_map.DEFAULT_MAP`); close it with :meth:`LiveHuman.close`
    (it may own the terminal)."""
    spec = parse_input(spec) if isinstance(spec, str) else spec
    if spec.kind == "keyboard":
        from control.teleop.keyboard import KeyboardHuman

        return KeyboardHuman()
    if spec.kind == "gamepad":
        from control.teleop.gamepad import GamepadHuman

        return GamepadHuman(spec.device, gamepad_map or DEFAULT_MAP)
    from control.teleop.udp import UdpHuman

    return UdpHuman(spec.port, host=spec.host)
