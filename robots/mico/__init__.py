"""The Kinova MICO (m1n6s200): its MJCF model, joint facts and Python interface."""

from pathlib import Path

from robots.mico.arm import Arm, JointState
from robots.mico.errors import MicoError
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
# The arm alone on a floor, for MuJoCo's viewer (it includes mico.xml).
MICO_SCENE_XML: Path = Path(__file__).parent / "scene.xml"

# The backends load python-can and dm_control; import them only when asked for, so the
# model's facts stay cheap to import (the IK needs only those).
_BACKENDS = {"CanMico": "robots.mico.can_arm", "KinovaMico": "robots.mico.kinova", "SimMico": "robots.mico.sim"}


def __getattr__(name: str):
    if name in _BACKENDS:
        import importlib

        return getattr(importlib.import_module(_BACKENDS[name]), name)
    raise AttributeError(f"module 'robots.mico' has no attribute {name!r}")


__all__ = [
    "Arm",
    "CanMico",
    "EFFORT_LIMIT",
    "HOME",
    "JOINT_LOWER",
    "JOINT_NAMES",
    "JOINT_UPPER",
    "JointState",
    "KinovaMico",
    "MICO_XML",
    "MicoError",
    "SimMico",
    "VELOCITY_LIMIT",
    "clip_targets",
]
