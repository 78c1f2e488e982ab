"""MuJoCo twin of a Kinova MICO and a person cooperating on a ball-on-board task.

``import twin`` registers the gymnasium environments ``twin/WalledBoard-v0`` and
``twin/OpenBoard-v0`` and stays cheap: :func:`load`, :class:`BoardEnv` and :data:`BOARDS`
load the physics only when first used.
"""

import importlib

# Before MuJoCo is imported: it and dm_control pick their OpenGL backend at import time.
from twin.opengl import choose_backend

choose_backend()

from twin.registration import ENV_IDS, register  # noqa: E402

register()

_LAZY = {"load": "twin.env", "BoardEnv": "twin.gym_env", "BOARDS": "twin.scene"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'twin' has no attribute {name!r}")


__all__ = ["BOARDS", "BoardEnv", "ENV_IDS", "load"]
