"""Configuration of the MICO over Kinova's USB command layer, built once and passed whole."""

from __future__ import annotations

import dataclasses
import os

from robots.mico.arm import ArmConfig
from robots.mico.errors import check_positive
from robots.mico.kinova.sdk import DEFAULT_LIBRARY


@dataclasses.dataclass(frozen=True)
class KinovaArmConfig(ArmConfig):
    """How :class:`~robots.mico.kinova.KinovaMico` reaches the arm (backend ``kinova``; not on
    CAN, no real-time I/O of its own).

    Attributes:
        library: Path of Kinova's ``USBCommandLayerUbuntu.so``, or a name on the loader's path.
        serial: Serial number of the arm to drive; None: the only MICO on USB.
        feedback_timeout: Longest time without a joint reading [s].
        control_dt: Time between two ``send_targets`` calls [s]; one step of the joint
            speed limits is allowed per call.
    """

    library: str | os.PathLike = DEFAULT_LIBRARY
    serial: str | None = None
    feedback_timeout: float = 0.1
    control_dt: float = 0.01

    def __post_init__(self) -> None:
        check_positive(feedback_timeout=self.feedback_timeout, control_dt=self.control_dt)
