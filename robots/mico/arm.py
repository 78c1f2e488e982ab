"""The arm interface that the simulated MICO and the real one share.

The run loop knows only :class:`Arm`: connect, read the joint state, send joint
targets (getting back what was actually sent after clipping), stop, disconnect.
"""

from __future__ import annotations

import abc
import dataclasses
from types import TracebackType
from typing import Any, ClassVar

import numpy as np


@dataclasses.dataclass(frozen=True)
class JointState:
    """One reading of the arm's joints.

    Attributes:
        position: Joint angles [rad], shape (6,).
        velocity: Joint velocities [rad/s], shape (6,).
        torque: Joint torques [Nm], shape (6,).
        timestamp: Time of the reading [s] (simulated time for the twin, monotonic
            clock for hardware).
        current: Motor currents [A], shape (6,); None for an arm that does not report
            them (the twin has no motor model, the CAN frames no room for it).
    """

    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    timestamp: float
    current: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class LinkReport:
    """What the link to a real arm saw (an arm behind a wire; the twin's has none).

    Attributes:
        feedback_gaps: Time between two state readings of a joint, as the PC took them in [s].
        saturated_readings: State readings clamped to the wire's range.
    """

    feedback_gaps: np.ndarray
    saturated_readings: int


class ArmConfig:
    """What every real arm's config says beside its own fields: each backend's config is a
    frozen dataclass deriving from this one, registered by name in
    :mod:`robots.mico.arm_configs`.

    Attributes:
        control_dt: Time between two ``send_targets`` calls [s]; the run's control period.
        realtime: The arm's I/O asks for real-time priority (where allowed).
        bus: ``can.Bus`` keyword arguments of the arm's CAN bus, or None for an arm not on
            CAN: only there can the emulator (``twin emulate-arm``) stand in for it.
    """

    control_dt: float
    realtime: bool = False
    bus: dict[str, Any] | None = None


class Arm(abc.ABC):
    """A MICO arm, simulated or real.

    Attributes:
        backend: How the arm is reached, as the CLI's ``--backend`` names it (``sim``,
            ``can``, ``kinova``); recordings carry it.
        is_realtime: The arm's I/O got real-time priority (an arm with I/O of its own may).
    """

    backend: ClassVar[str]
    is_realtime: bool = False

    def link_report(self) -> LinkReport | None:
        """What the link to the arm saw so far; None for an arm without one."""
        return None

    def recording_meta(self) -> dict[str, str]:
        """What a recording keeps about the arm: its backend, and what the arm reported of
        itself once connected (a real arm's firmware)."""
        return {"backend": self.backend}

    @abc.abstractmethod
    def connect(self) -> None:
        """Opens the connection; idempotent."""

    @abc.abstractmethod
    def read_state(self) -> JointState:
        """Returns the latest joint state."""

    @abc.abstractmethod
    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Commands joint positions [rad]; returns the targets sent after clipping."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Holds the arm where it is; safe to call from any state."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Stops the arm and closes the connection; idempotent."""

    def __enter__(self) -> "Arm":
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.disconnect()
