"""The Kinova MICO (m1n6s200): its MJCF model, joint facts and Python interface."""

from pathlib import Path

from robots.mico.arm import Arm, JointState
from robots.mico.limits import (
    EFFORT_LIMIT,
    HOME,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    VELOCITY_LIMIT,
    clip_targets,
)

MICO_XML: Path = Path(__file__).parent / "mico.xml"

__all__ = [
    "Arm",
    "EFFORT_LIMIT",
    "HOME",
    "JOINT_LOWER",
    "JOINT_NAMES",
    "JOINT_UPPER",
    "JointState",
    "MICO_XML",
    "VELOCITY_LIMIT",
    "clip_targets",
]
