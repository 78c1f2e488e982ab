"""The CAN frames of robots/mico/PROTOCOL.md: encoding, decoding, rejection."""

from __future__ import annotations

import can
import pytest

from robots.mico import protocol as p
from robots.mico.errors import MicoError, ProtocolError

pytestmark = pytest.mark.timeout(10)

# One frame of every type, with values on the wire's grid.
EXAMPLES: list[p.Frame] = [
    p.GetPosition(None, 7),
    p.GetPosition(3, 255),
    p.JointStateReply(2, 167.58, -12.34, 3.21),
    p.JointStateReply(6, -4194.304, 327.67, -327.68),
    p.JointStateReply(1, 4194.303, -327.68, 327.67, saturated=True),
    p.StartServo(None, 1),
    p.StopServo(4, 2),
    p.PositionCommand(1, 275.29, 9),
    p.PositionCommand(5, -1234567.891, 0),
    p.PositionCommandReply(6, -75.82, 255, True),
    p.PositionCommandReply(2, 310.0, 3),
    p.ReportError(3, p.ErrorCode.OVERCURRENT | p.ErrorCode.ENCODER),
    p.ClearFault(None, 4),
    p.Nack(1, p.PositionCommand.COMMAND, 12, p.NackReason.SERVO_OFF),
    p.Nack(None, p.StartServo.COMMAND, 3, p.NackReason.NOT_SUPPORTED),
    p.Ack(4, p.StartServo.COMMAND, 2),
    p.Ack(None, p.ClearFault.COMMAND, 0),
    p.PcHeartbeat(65535),
    p.ArmHeartbeat(5, servo_on=True, holding=False, pc_lost=True, fault_mask=0b100100),
]


def test_examples_cover_every_frame_type() -> None:
    assert {type(frame) for frame in EXAMPLES} == set(p.FRAME_TYPES)


@pytest.mark.parametrize("frame", EXAMPLES, ids=lambda f: type(f).__name__)
def test_every_frame_type_round_trips(frame: p.Frame) -> None:
    message = p.encode(frame)
    assert message.is_extended_id
    assert len(message.data) == 8
    assert p.decode(message) == frame


def test_crc8_has_the_standard_check_value() -> None:
    assert p.crc8(b"123456789") == 0xF4


def test_ids_carry_command_source_and_destination() -> None:
    assert p.encode(p.PositionCommand(1, 0.0, 0)).arbitration_id == 0x00100010
    assert p.encode(p.JointStateReply(1, 0.0, 0.0, 0.0)).arbitration_id == 0x00021000
    assert p.encode(p.StopServo()).arbitration_id == 0x000400FF
    assert p.encode(p.ArmHeartbeat(0)).arbitration_id == 0x00700100


def test_stop_servo_wins_arbitration_over_position_commands() -> None:
    stop = p.encode(p.StopServo()).arbitration_id
    assert all(stop < p.encode(p.PositionCommand(j, 0.0, 0)).arbitration_id for j in range(1, 7))


def test_values_off_the_grid_round_to_the_nearest_count() -> None:
    frame = p.decode(p.encode(p.JointStateReply(1, 10.00049, 1.004, -0.006)))
    assert frame == p.JointStateReply(1, 10.0, 1.0, -0.01)


def test_unknown_id_is_rejected_listing_the_valid_commands() -> None:
    message = can.Message(arbitration_id=0x00550010, data=bytes(8), is_extended_id=True)
    valid = r"unknown arbitration id 0x00550010.*valid commands: .*0x10 PositionCommand"
    with pytest.raises(ProtocolError, match=valid):
        p.decode(message)


def test_a_reply_command_sent_towards_the_arm_is_unknown() -> None:
    message = p.encode(p.JointStateReply(1, 0.0, 0.0, 0.0))
    message.arbitration_id = p.arbitration_id(0x02, p.PC, 0x10)
    with pytest.raises(ProtocolError, match="unknown arbitration id"):
        p.decode(message)


def test_short_frame_is_rejected_with_its_length() -> None:
    message = can.Message(arbitration_id=0x00100010, data=b"\x01\x02\x03", is_extended_id=True)
    with pytest.raises(ProtocolError, match="frame 0x00100010 has 3 data bytes, needs 8"):
        p.decode(message)


def test_standard_ids_are_rejected() -> None:
    message = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
    with pytest.raises(ProtocolError, match="11-bit id"):
        p.decode(message)


def test_remote_and_error_frames_are_rejected() -> None:
    with pytest.raises(ProtocolError, match="remote frame"):
        p.decode(can.Message(arbitration_id=0x00010010, is_remote_frame=True, dlc=8))
    with pytest.raises(ProtocolError, match="error frame"):
        p.decode(can.Message(arbitration_id=0x00010010, is_error_frame=True))


def test_every_single_bit_flip_fails_the_crc() -> None:
    good = p.encode(p.JointStateReply(3, 57.41, 1.5, -2.25))
    for bit in range(64):
        message = p.encode(p.JointStateReply(3, 57.41, 1.5, -2.25))
        message.data[bit // 8] ^= 1 << (bit % 8)
        assert message.data != good.data
        with pytest.raises(ProtocolError, match="fails its CRC-8"):
            p.decode(message)


def test_a_frame_whose_id_changed_fails_the_crc() -> None:
    message = p.encode(p.PositionCommand(1, 100.0, 1))
    message.arbitration_id = p.arbitration_id(0x10, p.PC, 0x11)  # now to joint 2
    with pytest.raises(ProtocolError, match="CRC"):
        p.decode(message)


def test_addresses_the_frame_type_does_not_allow_are_rejected() -> None:
    # A position command to "all joints" carries one angle for six joints: not allowed.
    payload = p.PositionCommand(1, 100.0, 1).pack()
    frame_id = p.arbitration_id(0x10, p.PC, p.ALL_JOINTS)
    data = payload + bytes([p.crc8(frame_id.to_bytes(4, "big") + payload)])
    message = can.Message(arbitration_id=frame_id, data=data, is_extended_id=True)
    with pytest.raises(ProtocolError, match=r"destination address 0xff; valid: 0x10-0x15"):
        p.decode(message)


def test_frames_without_the_pc_at_one_end_are_rejected() -> None:
    message = can.Message(arbitration_id=0x00021011, data=bytes(8), is_extended_id=True)
    with pytest.raises(ProtocolError, match="one end is the PC"):
        p.decode(message)


@pytest.mark.parametrize(
    "field, value, edge",
    [
        ("position_deg", 4194.3036, 4194.303),
        ("position_deg", -1e9, -4194.304),
        ("position_deg", float("inf"), 4194.303),
        ("velocity_deg_s", 327.676, 327.67),
        ("velocity_deg_s", -float("inf"), -327.68),
        ("torque_nm", 3691.27, 327.67),
        ("torque_nm", -400.0, -327.68),
    ],
)
def test_readings_beyond_the_wire_saturate_and_say_so(field: str, value: float, edge: float) -> None:
    values = {"position_deg": 10.0, "velocity_deg_s": 1.0, "torque_nm": 2.0, field: value}
    decoded = p.decode(p.encode(p.JointStateReply(3, **values)))
    assert getattr(decoded, field) == edge
    assert decoded.saturated
    assert decoded == p.JointStateReply(3, **values).clamped()


def test_readings_at_the_edge_of_the_wire_are_not_saturated() -> None:
    decoded = p.decode(p.encode(p.JointStateReply(2, -4194.304, 327.67, -327.68)))
    assert not decoded.saturated


def test_a_nan_reading_is_refused() -> None:
    with pytest.raises(ProtocolError, match="torque_nm is NaN"):
        p.JointStateReply(1, 0.0, 0.0, float("nan"))


@pytest.mark.parametrize("position_deg", [float("nan"), float("inf"), 2147483.648])
def test_commands_that_do_not_fit_the_wire_are_refused_at_the_sender(position_deg: float) -> None:
    with pytest.raises(ProtocolError, match="position_deg"):
        p.PositionCommand(1, position_deg, 0)


def test_position_commands_cannot_carry_nan() -> None:
    with pytest.raises(ProtocolError, match="must be finite"):
        p.PositionCommand(1, float("nan"), 0)


@pytest.mark.parametrize("joint", [0, 7, None])
def test_joint_numbers_outside_1_to_6_are_refused(joint: int | None) -> None:
    with pytest.raises(ProtocolError, match="joint must be 1-6"):
        p.PositionCommand(joint, 0.0, 0)  # type: ignore[arg-type]


def test_protocol_errors_are_mico_errors_and_value_errors() -> None:
    with pytest.raises(MicoError):
        p.decode(can.Message(arbitration_id=0x1, data=bytes(8), is_extended_id=False))
    assert issubclass(ProtocolError, ValueError)
