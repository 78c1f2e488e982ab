"""Teleoperation: a person takes the human's edge from a keyboard, a gamepad or the network.

Every input is a :class:`control.human.Human` (:class:`LiveHuman`) whose commands arrive
on a reader thread; the control loop takes the freshest one each step, and the hand holds
its pose when the input falls silent. The network format is in ``PROTOCOL.md``.
"""

from control.teleop.inputs import INPUT_FORMS, InputSpec, open_input, parse_input
from control.teleop.live import HOLD_AFTER, LiveHuman
from control.teleop.protocol import decode_command, encode_command

__all__ = [
    "HOLD_AFTER",
    "INPUT_FORMS",
    "InputSpec",
    "LiveHuman",
    "decode_command",
    "encode_command",
    "open_input",
    "parse_input",
]
