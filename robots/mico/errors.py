"""Exceptions raised by the MICO backends, the CAN protocol and the emulator.

Every error of ``robots.mico`` derives from :class:`MicoError`. Each also derives from
the built-in exception a caller would expect (``ValueError`` for a bad argument or frame,
``TimeoutError`` for missing feedback, ``ConnectionError`` for a bus that is not there), so
``except ConnectionError`` works without knowing this package.
"""

from __future__ import annotations

import numpy as np

from robots.errors import ProjectError
from robots.errors import ParameterError, UnknownNameError  # noqa: F401 (re-exported: shared)
from robots.finite import all_finite


class MicoError(ProjectError):
    """Base class for errors raised by the MICO backends."""


class ConfigError(MicoError, ParameterError):
    """A constructor or command-line argument outside its valid range."""


class InvalidTargetError(MicoError, ValueError):
    """Joint targets that are NaN, infinite or of the wrong shape; nothing was sent."""


class ProtocolError(MicoError, ValueError):
    """A CAN frame that is not a valid frame of ``robots/mico/PROTOCOL.md``.

    Attributes:
        reason: Why the frame was rejected.
    """

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class CommandRejected(MicoError):
    """The arm answered a command with NACK."""


class ActuatorFault(MicoError):
    """A joint reported an error (frame 0x30) or a fault bit in the arm's heartbeat."""


class NotConnectedError(MicoError, RuntimeError):
    """A call that needs a connected arm, made before ``connect()`` or after ``disconnect()``."""


class ArmStopped(MicoError, RuntimeError):
    """``send_targets`` after ``stop()``: the arm holds until it is connected again."""


class FeedbackTimeout(MicoError, TimeoutError):
    """No complete joint state within the feedback timeout; the arm was stopped."""


class LinkTooSlow(MicoError, TimeoutError):
    """The arm's answers come back later than the bound: each frame arrives, but old (a
    steady delay the feedback gaps do not show); the arm was stopped."""


def connection_hint(interface: str, channel: str, bitrate: int) -> str:
    """What to check when the bus on ``interface`` fails; the wiring only for real buses."""
    if interface == "virtual":
        return (
            "python-can's virtual bus reaches only this process: is the arm emulator running "
            "in it (twin run --emulate-arm)? For two processes use --can-interface udp_multicast."
        )
    if interface == "udp_multicast":
        return (
            f"is the emulator running on the same group and port (twin emulate-arm "
            f"--can-interface udp_multicast --can-channel {channel})?"
        )
    setup = f"ip link set {channel} up type can bitrate {bitrate}), " if interface == "socketcan" else ""
    return (
        f"check that the interface is up ({setup or 'its driver is loaded), '}the gateway is "
        "powered and the CAN wiring/termination (120 Ohm at both ends)."
    )


class CanConnectionError(MicoError, ConnectionError):
    """The CAN bus could not be opened or failed while in use.

    Attributes:
        interface: python-can interface name.
        channel: Channel on that interface.
        bitrate: Bus bitrate [bit/s].
    """

    def __init__(self, what: str, interface: str, channel: str, bitrate: int) -> None:
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        super().__init__(
            f"{what} on interface={interface!r} channel={channel!r} bitrate={bitrate}: "
            + connection_hint(interface, channel, bitrate)
        )


class EmulatorStopped(MicoError, RuntimeError):
    """The arm emulator in this process stopped with an error; the message names it."""


class ReadingSaturated(MicoError, RuntimeError):
    """A joint's position reading was clamped to the wire's range: where the joint is, is
    unknown, so no target can be checked against it; the arm was stopped."""


class NoSafeTarget(MicoError, RuntimeError):
    """The measured position is so far outside a joint's range that no target is both in
    the range and one speed step from it; nothing was sent and the arm was stopped."""


class UntrustedReading(MicoError, RuntimeError):
    """A joint reading that cannot be true: not finite, outside the joint's range after
    normalising, or a jump farther than the joint's speed allows in the time since the last
    one. It never reaches the arm as a command; the arm was stopped.

    Attributes:
        joint: Name of the joint, e.g. ``"joint_4"``.
        value: The reading [rad] (after normalising).
    """

    def __init__(self, message: str, joint: str = "", value: float = float("nan")) -> None:
        self.joint = joint
        self.value = value
        super().__init__(message)


class TrackingError(MicoError, RuntimeError):
    """The measured motion disagreed with the commanded one beyond a bound for longer than
    a time (a frozen reading, a joint held back, a firmware speed cap); the arm was stopped.

    Attributes:
        joint: Name of the joint, e.g. ``"joint_4"``.
    """

    def __init__(self, message: str, joint: str = "") -> None:
        self.joint = joint
        super().__init__(message)


class IOProcessLost(MicoError, RuntimeError):
    """The CAN I/O process of :class:`~robots.mico.can_arm.CanMico` died or stopped
    answering; the run stopped the arm from its own process (or the gateway's watchdog did)."""


class GatewayLost(FeedbackTimeout, CanConnectionError):
    """Nothing at all heard from the gateway, not even its heartbeat: the link is down."""


def check_positive(**values: float) -> None:
    """Raises :class:`ConfigError` naming the first of ``values`` that is not > 0."""
    for name, value in values.items():
        if not value > 0:
            raise ConfigError(f"{name} must be > 0, got {value}.")


def check_targets(q_target: np.ndarray) -> np.ndarray:
    """Returns the joint targets as a float array, or raises before anything is sent.

    Args:
        q_target: Joint targets [rad], shape (6,).

    Returns:
        A float copy of ``q_target``.

    Raises:
        InvalidTargetError: If the shape is not (6,) or a target is NaN or infinite.
    """
    try:
        q = np.array(q_target, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidTargetError(
            f"Joint targets must be 6 numbers [rad], got {q_target!r}."
        ) from exc
    if q.shape != (6,):
        raise InvalidTargetError(f"Joint targets must have shape (6,), got {q.shape}.")
    if not all_finite(q):
        raise InvalidTargetError(f"Joint targets must be finite, got {q.tolist()}.")
    return q
