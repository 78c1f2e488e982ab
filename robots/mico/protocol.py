"""The CAN frames between a PC and the MICO's CAN gateway (``PROTOCOL.md``).

Each frame type is a frozen dataclass in the arm's own units (deg, deg/s, Nm, like the
actuators' RS-485 messages); :func:`encode` turns one into a ``can.Message`` and
:func:`decode` turns a ``can.Message`` back into one, raising :class:`ProtocolError` with
the reason when the frame is not valid.

A frame has a 29-bit id ``command << 16 | source << 8 | destination`` and 8 data bytes:
7 payload bytes (little-endian) and a CRC-8 over the id and the payload.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import struct
from typing import ClassVar

import can

from robots.mico.errors import ProtocolError

# Addresses. PC and joints are the actuators' RS-485 addresses; gateway and "all joints"
# are this protocol's own.
PC = 0x00
GATEWAY = 0x01
JOINT_ADDRESSES: tuple[int, ...] = tuple(range(0x10, 0x16))
ALL_JOINTS = 0xFF

DATA_LENGTH = 8
PAYLOAD_LENGTH = 7

# Scaling of the wire integers: counts per unit (position 0.001 deg, velocity 0.01 deg/s,
# torque 0.01 Nm). Decoding divides by these, so values on the grid round-trip exactly.
POSITION_PER_DEG = 1000
VELOCITY_PER_DEG_S = 100
TORQUE_PER_NM = 100
# The state frame's position is int23; bit 23 of its 3 bytes is the saturation flag.
POSITION_BITS = 23
POSITION_MASK = (1 << POSITION_BITS) - 1


class NackReason(enum.IntEnum):
    """Why the arm refused a command (byte 2 of a NACK)."""

    SERVO_OFF = 1
    FAULTED = 2
    NOT_SUPPORTED = 3


class ErrorCode(enum.IntFlag):
    """Error bits a joint reports in frame 0x30."""

    OVERCURRENT = 0x0001
    OVERTEMPERATURE = 0x0002
    FOLLOWING_ERROR = 0x0004
    ENCODER = 0x0008
    RS485_TIMEOUT = 0x0010


def crc8(data: bytes) -> int:
    """CRC-8 with polynomial 0x07, initial value 0, no reflection (check value 0xF4).

    Args:
        data: Bytes to check.

    Returns:
        The CRC in [0, 255].
    """
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _scaled(name: str, value: float, per_unit: int, bits: int) -> int:
    """Rounds ``value * per_unit`` to a signed integer of ``bits`` bits, or raises."""
    if not math.isfinite(value):
        raise ProtocolError(f"{name} must be finite, got {value}.")
    count = int(round(value * per_unit))
    limit = 2 ** (bits - 1)
    if not -limit <= count < limit:
        raise ProtocolError(
            f"{name} {value} is outside the int{bits} range of the wire "
            f"(+-{(limit - 1) / per_unit:g} at {per_unit} counts per unit)."
        )
    return count


def _saturated(name: str, value: float, per_unit: int, bits: int) -> tuple[int, bool]:
    """Rounds a reading to a signed integer of ``bits`` bits, clamped to the wire's range.

    A real sensor reports a saturated value, not an error: beyond the range (infinities
    included) the reading is the range's end and the second value is True.

    Raises:
        ProtocolError: If ``value`` is NaN (there is no value to saturate to).
    """
    if math.isnan(value):
        raise ProtocolError(f"{name} is NaN; a reading must be a number.")
    limit = 2 ** (bits - 1)
    scaled = value * per_unit
    if -limit <= scaled < limit - 0.5:
        return int(round(scaled)), False
    return (limit - 1 if scaled > 0 else -limit), True


def _check_uint(name: str, value: int, bits: int = 8) -> None:
    if not 0 <= value < 1 << bits:
        raise ProtocolError(f"{name} must be in 0-{(1 << bits) - 1}, got {value}.")


@dataclasses.dataclass(frozen=True)
class Frame:
    """Base of every frame type.

    A frame travels between the PC and one arm-side address: a joint, all joints, or the
    gateway. ``TO_ARM`` frames go PC -> arm, the others arm -> PC.
    """

    COMMAND: ClassVar[int]
    TO_ARM: ClassVar[bool]
    # Address an arm-side ``joint=None`` stands for (ALL_JOINTS or GATEWAY); None if a
    # joint number is required.
    NONE_ADDRESS: ClassVar[int | None] = None

    @property
    def arm_address(self) -> int:
        """Address of the arm-side end of the frame."""
        joint = getattr(self, "joint")
        if joint is None:
            assert self.NONE_ADDRESS is not None
            return self.NONE_ADDRESS
        return JOINT_ADDRESSES[joint - 1]

    def __post_init__(self) -> None:
        if hasattr(self, "joint"):
            joint = getattr(self, "joint")
            valid = "1-6" if self.NONE_ADDRESS is None else "1-6 or None"
            if (joint is None and self.NONE_ADDRESS is None) or (
                joint is not None and joint not in range(1, 7)
            ):
                raise ProtocolError(f"{type(self).__name__}: joint must be {valid}, got {joint!r}.")
        self.pack()  # raises ProtocolError if a field does not fit the wire

    def pack(self) -> bytes:
        """Returns the 7 payload bytes."""
        raise NotImplementedError

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        """Builds the frame from its arm-side joint and its 7 payload bytes."""
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class _Request(Frame):
    """A PC -> joint request that carries only a sequence number.

    Attributes:
        joint: Joint number 1-6, or None for all joints.
        seq: Sequence number 0-255, echoed in the ACK / NACK.
    """

    joint: int | None = None
    seq: int = 0
    TO_ARM: ClassVar[bool] = True
    NONE_ADDRESS: ClassVar[int | None] = ALL_JOINTS

    def pack(self) -> bytes:
        _check_uint("seq", self.seq)
        return struct.pack("<B6x", self.seq)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        return cls(joint, payload[0])


class GetPosition(_Request):
    """0x01: asks a joint (or all) for an immediate :class:`JointStateReply`."""

    COMMAND: ClassVar[int] = 0x01


class StartServo(_Request):
    """0x03: the joint starts following position commands; answered by ACK or NACK."""

    COMMAND: ClassVar[int] = 0x03


class StopServo(_Request):
    """0x04: the joint holds where it is and ignores position commands; answered by ACK."""

    COMMAND: ClassVar[int] = 0x04


class ClearFault(_Request):
    """0x33: clears a latched actuator fault; answered by ACK."""

    COMMAND: ClassVar[int] = 0x33


@dataclasses.dataclass(frozen=True)
class JointStateReply(Frame):
    """0x02: a joint's measured state, streamed at 100 Hz and sent on :class:`GetPosition`.

    Readings saturate: a value beyond its field's range is sent as the range's end, with
    ``saturated`` set (bit 23 of bytes 0-2). Decoding gives the clamped values.

    Attributes:
        joint: Joint number 1-6.
        position_deg: Joint angle [deg], int23 in 0.001 deg (+-4194.303 deg, unwrapped).
        velocity_deg_s: Joint velocity [deg/s], int16 in 0.01 deg/s.
        torque_nm: Joint torque [Nm], int16 in 0.01 Nm.
        saturated: A reading was beyond its field's range and was clamped to it. Set by
            the encoder whatever was given; given True it stays True.
    """

    joint: int
    position_deg: float
    velocity_deg_s: float
    torque_nm: float
    saturated: bool = False
    COMMAND: ClassVar[int] = 0x02
    TO_ARM: ClassVar[bool] = False

    def _counts(self) -> tuple[int, int, int, bool]:
        position, p_sat = _saturated("position_deg", self.position_deg, POSITION_PER_DEG, POSITION_BITS)
        velocity, v_sat = _saturated("velocity_deg_s", self.velocity_deg_s, VELOCITY_PER_DEG_S, 16)
        torque, t_sat = _saturated("torque_nm", self.torque_nm, TORQUE_PER_NM, 16)
        return position, velocity, torque, self.saturated or p_sat or v_sat or t_sat

    def clamped(self) -> "JointStateReply":
        """The frame as the receiver decodes it: readings clamped, ``saturated`` set."""
        position, velocity, torque, saturated = self._counts()
        return JointStateReply(
            self.joint, position / POSITION_PER_DEG, velocity / VELOCITY_PER_DEG_S,
            torque / TORQUE_PER_NM, saturated,
        )

    def pack(self) -> bytes:
        position, velocity, torque, saturated = self._counts()
        word = (position & POSITION_MASK) | int(saturated) << POSITION_BITS
        return word.to_bytes(3, "little") + struct.pack("<hh", velocity, torque)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        word = int.from_bytes(payload[:3], "little")
        position = word & POSITION_MASK
        if position >> (POSITION_BITS - 1):
            position -= 1 << POSITION_BITS
        velocity, torque = struct.unpack("<hh", payload[3:7])
        return cls(
            joint,
            position / POSITION_PER_DEG,
            velocity / VELOCITY_PER_DEG_S,
            torque / TORQUE_PER_NM,
            bool(word >> POSITION_BITS & 1),
        )


@dataclasses.dataclass(frozen=True)
class _PositionFrame(Frame):
    """A joint position [deg] as int32 in 0.001 deg, a sequence number and a flag byte."""

    joint: int
    position_deg: float
    seq: int

    def _flags(self) -> int:
        return 0

    def pack(self) -> bytes:
        _check_uint("seq", self.seq)
        position = _scaled("position_deg", self.position_deg, POSITION_PER_DEG, 32)
        return struct.pack("<iBBx", position, self.seq, self._flags())


@dataclasses.dataclass(frozen=True)
class PositionCommand(_PositionFrame):
    """0x10: the target angle of one joint; answered by 0x11 or NACK.

    Attributes:
        joint: Joint number 1-6.
        position_deg: Target angle [deg], int32 in 0.001 deg.
        seq: Sequence number 0-255 of this command cycle, echoed in the reply.
    """

    COMMAND: ClassVar[int] = 0x10
    TO_ARM: ClassVar[bool] = True

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        position, seq, _ = struct.unpack("<iBBx", payload)
        return cls(joint, position / POSITION_PER_DEG, seq)


@dataclasses.dataclass(frozen=True)
class PositionCommandReply(_PositionFrame):
    """0x11: the target a joint accepted from a :class:`PositionCommand`.

    Attributes:
        joint: Joint number 1-6.
        position_deg: Accepted target [deg] after the arm's own range clipping.
        seq: The command's sequence number.
        clipped: True if the arm had to clip the target into the joint's range.
    """

    clipped: bool = False
    COMMAND: ClassVar[int] = 0x11
    TO_ARM: ClassVar[bool] = False

    def _flags(self) -> int:
        return int(self.clipped)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        position, seq, flags = struct.unpack("<iBBx", payload)
        return cls(joint, position / POSITION_PER_DEG, seq, bool(flags & 1))


@dataclasses.dataclass(frozen=True)
class ReportError(Frame):
    """0x30: a joint reports a fault; it and the arm stop servoing until cleared.

    Attributes:
        joint: Joint number 1-6.
        code: :class:`ErrorCode` bits, uint16.
    """

    joint: int
    code: int
    COMMAND: ClassVar[int] = 0x30
    TO_ARM: ClassVar[bool] = False

    def pack(self) -> bytes:
        _check_uint("code", self.code, 16)
        return struct.pack("<H5x", self.code)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        return cls(joint, struct.unpack("<H5x", payload)[0])


@dataclasses.dataclass(frozen=True)
class Ack(Frame):
    """0x3F: a command was carried out.

    Attributes:
        joint: Joint number 1-6 that answers, or None for the gateway.
        command: Command id that is acknowledged.
        seq: That command's sequence number.
    """

    joint: int | None
    command: int
    seq: int
    COMMAND: ClassVar[int] = 0x3F
    TO_ARM: ClassVar[bool] = False
    NONE_ADDRESS: ClassVar[int | None] = GATEWAY

    def pack(self) -> bytes:
        _check_uint("command", self.command)
        _check_uint("seq", self.seq)
        return struct.pack("<BB5x", self.command, self.seq)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        return cls(joint, *struct.unpack("<BB5x", payload))


@dataclasses.dataclass(frozen=True)
class Nack(Frame):
    """0x3E: a command was refused.

    Attributes:
        joint: Joint number 1-6 that answers, or None for the gateway.
        command: Command id that is refused.
        seq: That command's sequence number.
        reason: A :class:`NackReason`.
    """

    joint: int | None
    command: int
    seq: int
    reason: int
    COMMAND: ClassVar[int] = 0x3E
    TO_ARM: ClassVar[bool] = False
    NONE_ADDRESS: ClassVar[int | None] = GATEWAY

    def pack(self) -> bytes:
        for name in ("command", "seq", "reason"):
            _check_uint(name, getattr(self, name))
        return struct.pack("<BBB4x", self.command, self.seq, self.reason)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        return cls(joint, *struct.unpack("<BBB4x", payload))


@dataclasses.dataclass(frozen=True)
class _Heartbeat(Frame):
    """0x70 between the PC and the gateway; ``counter`` is a wrapping uint16."""

    counter: int
    COMMAND: ClassVar[int] = 0x70
    NONE_ADDRESS: ClassVar[int | None] = GATEWAY

    @property
    def arm_address(self) -> int:
        return GATEWAY


class PcHeartbeat(_Heartbeat):
    """0x70 PC -> gateway, 10 Hz: the PC is alive; 0.5 s without one stops the servos.

    Attributes:
        counter: Increments by one per heartbeat, uint16 wrapping.
    """

    TO_ARM: ClassVar[bool] = True

    def pack(self) -> bytes:
        _check_uint("counter", self.counter, 16)
        return struct.pack("<H5x", self.counter)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        return cls(struct.unpack("<H5x", payload)[0])


@dataclasses.dataclass(frozen=True)
class ArmHeartbeat(_Heartbeat):
    """0x70 gateway -> PC, 100 Hz, after the cycle's six :class:`JointStateReply` frames.

    Attributes:
        counter: Cycle counter, uint16 wrapping.
        servo_on: The joints follow position commands.
        holding: The 100 ms command watchdog has fired; the arm holds its position.
        pc_lost: The PC's heartbeat is missing; the servos were stopped.
        fault_mask: Bit i set: joint i + 1 has a latched fault.
    """

    servo_on: bool = False
    holding: bool = False
    pc_lost: bool = False
    fault_mask: int = 0
    TO_ARM: ClassVar[bool] = False

    def pack(self) -> bytes:
        _check_uint("counter", self.counter, 16)
        _check_uint("fault_mask", self.fault_mask, 6)
        status = int(self.servo_on) | int(self.holding) << 1 | int(self.pc_lost) << 2
        return struct.pack("<HBB3x", self.counter, status, self.fault_mask)

    @classmethod
    def unpack(cls, joint: int | None, payload: bytes) -> "Frame":
        counter, status, mask = struct.unpack("<HBB3x", payload)
        return cls(counter, bool(status & 1), bool(status & 2), bool(status & 4), mask)


FRAME_TYPES: tuple[type[Frame], ...] = (
    GetPosition,
    JointStateReply,
    StartServo,
    StopServo,
    PositionCommand,
    PositionCommandReply,
    ReportError,
    ClearFault,
    Nack,
    Ack,
    PcHeartbeat,
    ArmHeartbeat,
)
# (command id, PC -> arm?) -> frame type.
_TYPES = {(t.COMMAND, t.TO_ARM): t for t in FRAME_TYPES}
_VALID_COMMANDS = ", ".join(
    f"{command:#04x} {name}"
    for command, name in sorted({(t.COMMAND, t.__name__) for t in FRAME_TYPES})
)


def arbitration_id(command: int, source: int, destination: int) -> int:
    """Returns the 29-bit CAN id ``command << 16 | source << 8 | destination``."""
    return command << 16 | source << 8 | destination


def encode(frame: Frame) -> can.Message:
    """Encodes a frame as an extended-id CAN message with 8 data bytes.

    Args:
        frame: Any frame of :data:`FRAME_TYPES`.

    Returns:
        The message to send.
    """
    if frame.TO_ARM:
        source, destination = PC, frame.arm_address
    else:
        source, destination = frame.arm_address, PC
    frame_id = arbitration_id(frame.COMMAND, source, destination)
    payload = frame.pack()
    data = payload + bytes([crc8(frame_id.to_bytes(4, "big") + payload)])
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=True)


def _joint_of(frame_type: type[Frame], address: int, frame_id: int) -> int | None:
    """Maps the arm-side address of a frame to a joint number, None, or raises."""
    heartbeat = issubclass(frame_type, _Heartbeat)
    if address in JOINT_ADDRESSES and not heartbeat:
        return JOINT_ADDRESSES.index(address) + 1
    if address == frame_type.NONE_ADDRESS:
        return None
    valid = [] if heartbeat else ["0x10-0x15 (joints 1-6)"]
    if frame_type.NONE_ADDRESS == ALL_JOINTS:
        valid.append("0xff (all joints)")
    elif frame_type.NONE_ADDRESS == GATEWAY:
        valid.append("0x01 (gateway)")
    side = "destination" if frame_type.TO_ARM else "source"
    raise ProtocolError(
        f"frame {frame_id:#010x} ({frame_type.__name__}) has {side} address {address:#04x}; "
        f"valid: {', '.join(valid)}."
    )


def decode(message: can.Message) -> Frame:
    """Decodes a CAN message into its frame.

    Args:
        message: A received message.

    Returns:
        The frame.

    Raises:
        ProtocolError: If the message is an error or remote frame, has an 11-bit id, an
            unknown id, not 8 data bytes, a wrong CRC, or an address the frame type does
            not allow. The message says which.
    """
    frame_id = message.arbitration_id
    if message.is_error_frame:
        raise ProtocolError(f"error frame {frame_id:#x} on the bus.")
    if message.is_remote_frame:
        raise ProtocolError(f"remote frame {frame_id:#x}; this protocol uses no remote frames.")
    if not message.is_extended_id:
        raise ProtocolError(
            f"frame {frame_id:#05x} has an 11-bit id; this protocol uses 29-bit ids."
        )
    command, source, destination = frame_id >> 16, (frame_id >> 8) & 0xFF, frame_id & 0xFF
    if source == PC:
        frame_type = _TYPES.get((command, True))
    elif destination == PC:
        frame_type = _TYPES.get((command, False))
    else:
        raise ProtocolError(
            f"frame {frame_id:#010x} goes from {source:#04x} to {destination:#04x}; "
            f"valid: one end is the PC {PC:#04x}."
        )
    if frame_type is None:
        raise ProtocolError(
            f"unknown arbitration id {frame_id:#010x} (command {command:#x}, "
            f"{'PC -> arm' if source == PC else 'arm -> PC'}); valid commands: {_VALID_COMMANDS}."
        )
    data = bytes(message.data)
    if len(data) != DATA_LENGTH:
        raise ProtocolError(
            f"frame {frame_id:#010x} has {len(data)} data bytes, needs {DATA_LENGTH}."
        )
    payload, crc = data[:PAYLOAD_LENGTH], data[PAYLOAD_LENGTH]
    expected = crc8(frame_id.to_bytes(4, "big") + payload)
    if crc != expected:
        raise ProtocolError(
            f"frame {frame_id:#010x} fails its CRC-8: got {crc:#04x}, computed {expected:#04x}."
        )
    joint = _joint_of(frame_type, destination if frame_type.TO_ARM else source, frame_id)
    return frame_type.unpack(joint, payload)
