"""MuJoCo twin of a Kinova MICO and a person cooperating on a ball-on-board task.

``import twin`` registers the gymnasium environments ``twin/WalledBoard-v0`` and
``twin/OpenBoard-v0``.
"""

import os

# Headless by default: dm_control picks its OpenGL backend at import time.
os.environ.setdefault("MUJOCO_GL", "egl")

from twin.env import load  # noqa: E402
from twin.gym_env import ENV_IDS, BoardEnv, register  # noqa: E402
from twin.scene import BOARDS  # noqa: E402

register()

__all__ = ["BOARDS", "BoardEnv", "ENV_IDS", "load"]
