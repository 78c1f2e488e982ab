"""The teleoperation datagram: one human command in 16 bytes (see ``PROTOCOL.md``).

Little-endian: magic ``b"MBT1"`` (4 bytes), sequence number (uint32), roll rate
(float32), pitch rate (float32), both in [-1, 1]. This module needs nothing beyond the
standard library, so a sender on another machine can use it as is.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from control.errors import InputError

MAGIC = b"MBT1"
PACKET = struct.Struct("<4sIff")
PACKET_SIZE = PACKET.size  # 16 bytes
SEQUENCE_MODULUS = 1 << 32

# Why a datagram was dropped; the receiver counts each reason separately.
DROP_REASONS: tuple[str, ...] = ("size", "magic", "not_finite", "out_of_range", "stale")


class Command(NamedTuple):
    """One decoded datagram: sequence number and (roll, pitch) rate command in [-1, 1]."""

    seq: int
    roll: float
    pitch: float


class MalformedPacket(InputError):
    """A datagram that is not a valid command; ``reason`` is one of :data:`DROP_REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


def encode_command(seq: int, roll: float, pitch: float) -> bytes:
    """The datagram for one command.

    Args:
        seq: Sequence number; taken modulo 2**32, so a sender may count up forever.
        roll: Roll rate command in [-1, 1] (positive: the ball rolls toward the robot).
        pitch: Pitch rate command in [-1, 1] (positive: the ball rolls toward +x).

    Raises:
        InputError: (a ValueError) if a rate is not finite or outside [-1, 1].
    """
    for name, value in (("roll", roll), ("pitch", pitch)):
        if not (math.isfinite(value) and -1.0 <= value <= 1.0):
            raise InputError(f"{name} rate must be a finite number in [-1, 1], got {value!r}.")
    return PACKET.pack(MAGIC, seq % SEQUENCE_MODULUS, roll, pitch)


def decode_command(data: bytes) -> Command:
    """The command in one datagram.

    Raises:
        MalformedPacket: (an InputError) naming the first check the datagram failed.
    """
    if len(data) != PACKET_SIZE:
        raise MalformedPacket("size", f"A command datagram has {PACKET_SIZE} bytes, got {len(data)}.")
    magic, seq, roll, pitch = PACKET.unpack(data)
    if magic != MAGIC:
        raise MalformedPacket("magic", f"A command datagram starts with {MAGIC!r}, got {magic!r}.")
    if not (math.isfinite(roll) and math.isfinite(pitch)):
        raise MalformedPacket("not_finite", f"Rates must be finite, got roll {roll}, pitch {pitch}.")
    if not (-1.0 <= roll <= 1.0 and -1.0 <= pitch <= 1.0):
        raise MalformedPacket(
            "out_of_range", f"Rates must lie in [-1, 1], got roll {roll}, pitch {pitch}."
        )
    return Command(seq, roll, pitch)


def is_newer(seq: int, than: int) -> bool:
    """Whether sequence number ``seq`` comes after ``than``, across the 2**32 wrap-around.

    Serial-number arithmetic (RFC 1982): ``seq`` is newer if it lies less than half the
    sequence space ahead of ``than``.
    """
    ahead = (seq - than) % SEQUENCE_MODULUS
    return 0 < ahead < SEQUENCE_MODULUS // 2
