"""Configuration of the MICO's CAN devices, built once where the run starts and passed whole.

In the manner of LeRobot's device configs: each device takes one frozen dataclass that
says everything about how it runs (:class:`CanArmConfig` for
:class:`~robots.mico.can_arm.CanMico`, :class:`EmulatorConfig` for
:class:`~robots.mico.emulator.ArmEmulator`, with its :class:`FaultPlan`); values are
checked when the config is made, before any bus opens.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from robots.mico import protocol as p
from robots.mico.arm import ArmConfig
from robots.mico.bus import bus_config
from robots.mico.errors import ConfigError, UnknownNameError, check_positive


@dataclasses.dataclass(frozen=True)
class CanArmConfig(ArmConfig):
    """How :class:`~robots.mico.can_arm.CanMico` reaches the arm (backend ``can``).

    Attributes:
        interface: python-can interface, e.g. ``"socketcan"``, ``"pcan"``, ``"virtual"``.
        channel: Channel on that interface, e.g. ``"can0"``.
        bitrate: Bus bitrate [bit/s].
        feedback_timeout: Longest time without a state from every joint [s].
        control_dt: Time between two ``send_targets`` calls [s]; one step of the joint
            speed limits is allowed per call.
        connect_timeout: Longest wait for the servos to start and the first state [s].
        heartbeat_period: Period of the PC heartbeat [s] (the gateway stops after 0.5 s).
        clear_faults: Clear latched actuator faults when connecting.
        realtime: Run the I/O (only it) at real-time priority, where allowed
            (root or CAP_SYS_NICE; :func:`~robots.mico.bus.make_this_thread_realtime`).
        bus_kwargs: Further arguments of ``can.Bus``.
    """

    interface: str
    channel: str
    bitrate: int = 1_000_000
    feedback_timeout: float = 0.05
    control_dt: float = 0.01
    connect_timeout: float = 1.0
    heartbeat_period: float = 0.1
    clear_faults: bool = False
    realtime: bool = False
    bus_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        check_positive(
            feedback_timeout=self.feedback_timeout,
            control_dt=self.control_dt,
            connect_timeout=self.connect_timeout,
            heartbeat_period=self.heartbeat_period,
        )

    @property
    def bus(self) -> dict[str, Any]:
        """The ``can.Bus`` keyword arguments of this arm's bus."""
        return bus_config(self.interface, self.channel, self.bitrate, **self.bus_kwargs)


FAULT_KEYS: tuple[str, ...] = ("drop", "delay", "corrupt", "actuator", "bus-gone", "stuck", "jump", "nan")
_YES, _NO = ("", "1", "true", "yes"), ("0", "false", "no")
# The longest injected delay [s]: a minute is far past every timeout of PROTOCOL.md.
MAX_FAULT_DELAY = 60.0
# A reading's default jump [deg]: far more than one 10 ms cycle of the 48 deg/s limit allows.
DEFAULT_JUMP_DEG = 30.0


def _joint_and_rest(value: str) -> tuple[int, str]:
    """``JOINT[:REST]`` as the joint number and the text after the colon ('' if none)."""
    joint, _, rest = value.partition(":")
    return int(joint), rest


@dataclasses.dataclass(frozen=True)
class FaultPlan:
    """Faults the emulator injects.

    Attributes:
        drop_rate: Probability in [0, 1] that a frame from a joint is lost.
        delay: Extra latency of every frame from a joint [s].
        corrupt_rate: Probability in [0, 1] that a frame from a joint has one bit flipped.
        actuator_fault: Joint number 1-6 that reports ``fault_code`` and stops the arm,
            or None. Cleared by a ClearFault frame.
        fault_code: :class:`~robots.mico.protocol.ErrorCode` bits of that fault.
        bus_gone: The gateway leaves the bus for good.
        stuck_joint: Joint number 1-6 whose readings freeze where they are when the fault
            begins (the joint itself still moves), or None.
        jump_joint: Joint number 1-6 whose position reading is off by ``jump_deg`` from
            the fault on, or None.
        jump_deg: The jump of ``jump_joint``'s reading [deg].
        nan_joint: Joint number 1-6 whose position reading is NaN (the gateway sends it as
            a saturated reading: the wire has no NaN), or None.
    """

    drop_rate: float = 0.0
    delay: float = 0.0
    corrupt_rate: float = 0.0
    actuator_fault: int | None = None
    fault_code: int = p.ErrorCode.OVERCURRENT
    bus_gone: bool = False
    stuck_joint: int | None = None
    jump_joint: int | None = None
    jump_deg: float = DEFAULT_JUMP_DEG
    nan_joint: int | None = None

    def __post_init__(self) -> None:
        for name in ("drop_rate", "corrupt_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}.")
        if not 0.0 <= self.delay <= MAX_FAULT_DELAY:
            raise ConfigError(f"delay must be a number in 0..{MAX_FAULT_DELAY:g} [s], got {self.delay}.")
        for name in ("actuator_fault", "stuck_joint", "jump_joint", "nan_joint"):
            joint = getattr(self, name)
            if joint is not None and joint not in range(1, 7):
                raise ConfigError(f"{name} must be a joint 1-6 or None, got {joint}.")
        if not (np.isfinite(self.jump_deg) and self.jump_deg != 0.0):
            raise ConfigError(f"jump_deg must be a finite nonzero angle [deg], got {self.jump_deg}.")
        known = sum(p.ErrorCode)
        if not (isinstance(self.fault_code, int) and 0 < self.fault_code and not self.fault_code & ~known):
            valid = ", ".join(f"{code.value:#06x} {code.name.lower()}" for code in p.ErrorCode)
            raise ConfigError(
                f"fault_code must be a nonzero combination of the error bits {valid} "
                f"(at most {known:#06x}), got {self.fault_code!r}."
            )

    @classmethod
    def parse(cls, specs: Sequence[str]) -> "FaultPlan":
        """Builds a plan from ``KEY=VALUE`` strings, as ``twin emulate-arm --fault`` takes.

        Keys: ``drop=RATE``, ``delay=SECONDS``, ``corrupt=RATE``, ``actuator=JOINT[:CODE]``,
        ``bus-gone``, ``stuck=JOINT``, ``jump=JOINT[:DEG]`` and ``nan=JOINT``.

        Raises:
            UnknownNameError: For a key not in :data:`FAULT_KEYS`.
            ConfigError: For a value that is not a number in its range.
        """
        fields: dict[str, Any] = {}
        seen: dict[str, str] = {}
        for spec in specs:
            key, _, value = spec.partition("=")
            if key in seen:  # the last would win silently
                raise ConfigError(f"Fault {key!r} is given twice ({seen[key]!r} and {spec!r}); give each fault once.")
            seen[key] = spec
            try:
                if key == "drop":
                    fields["drop_rate"] = float(value)
                elif key == "delay":
                    fields["delay"] = float(value)
                elif key == "corrupt":
                    fields["corrupt_rate"] = float(value)
                elif key == "actuator":
                    fields["actuator_fault"], code = _joint_and_rest(value)
                    if code:
                        fields["fault_code"] = int(code, 0)
                elif key == "bus-gone":
                    if value.lower() not in _YES + _NO:
                        raise ConfigError(
                            f"Fault {spec!r}: bus-gone takes no value or one of {', '.join(_YES[1:] + _NO)}."
                        )
                    fields["bus_gone"] = value.lower() in _YES
                elif key == "stuck":
                    fields["stuck_joint"] = int(value)
                elif key == "jump":
                    fields["jump_joint"], jump = _joint_and_rest(value)
                    if jump:
                        fields["jump_deg"] = float(jump)
                elif key == "nan":
                    fields["nan_joint"] = int(value)
                else:
                    raise UnknownNameError("fault", key, FAULT_KEYS)
            except ValueError as exc:
                if isinstance(exc, (UnknownNameError, ConfigError)):
                    raise
                raise ConfigError(f"Fault {spec!r}: {exc}.") from exc
        return cls(**fields)


@dataclasses.dataclass(frozen=True)
class EmulatorConfig:
    """How :class:`~robots.mico.emulator.ArmEmulator` plays the gateway and its actuators.

    Attributes:
        rate_hz: Rate of the state frames and the control loop [Hz].
        watchdog: Time without a position command after which the arm holds [s].
        pc_timeout: Time without a PC heartbeat after which the servos stop [s].
        step_physics: Step the physics in real time; False when something else does.
        faults: Faults to inject from the start.
        seed: Seed of the fault injection's random numbers.
        realtime: Run the loop's thread at real-time priority where allowed: it stands in
            for the gateway's own microcontroller, which a busy PC does not slow down.
    """

    rate_hz: float = 100.0
    watchdog: float = 0.1
    pc_timeout: float = 0.5
    step_physics: bool = True
    faults: FaultPlan = dataclasses.field(default_factory=lambda: FaultPlan())
    seed: int | None = None
    realtime: bool = False

    def __post_init__(self) -> None:
        check_positive(rate_hz=self.rate_hz, watchdog=self.watchdog, pc_timeout=self.pc_timeout)
