"""The gymnasium ids of the two boards, registered without building anything.

The entry points are strings, so registering imports neither dm_control nor a scene;
gymnasium imports :class:`twin.gym_env.BoardEnv` at the first ``gym.make``.
"""

from __future__ import annotations

import gymnasium as gym

ENV_IDS: dict[str, str] = {"walled": "twin/WalledBoard-v0", "open": "twin/OpenBoard-v0"}


def register() -> None:
    """Registers the two boards with gymnasium (idempotent)."""
    for board, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="twin.gym_env:BoardEnv", kwargs={"board": board})
