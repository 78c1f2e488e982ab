"""A session of Algorithm 1 on the arm over CAN: :class:`~learning.study.session.Session`
driven over the hardware adapter (:class:`twin.hardware.arm_env.ArmBoardEnv`).

The session is the twin's, step for step: the same reward, PPO, goal frame, recordings
and ``session.json`` (``twin compare`` reads it). Only the environment differs: each
step moves the arm and measures it, the twin mirroring it. Between episodes, while the
learner works (the reward update, a rehearsal), the arm holds its last targets by its
own watchdog, its heartbeat and feedback kept by the CAN I/O process; the next episode
levels the board and waits for a ball at its start. The validation episode runs on the
arm too, ``validation_steps`` long.
"""

from __future__ import annotations

import os
from typing import Any, Callable

from learning.study.session import Session, SessionConfig, SessionResult
from twin.hardware.arm_env import ArmBoardEnv
from twin.hardware.run import HardwareConfig, hardware_rig


def run_arm_session(
    config: SessionConfig,
    hardware: HardwareConfig,
    out_dir: str | os.PathLike[str],
    on_episode: Callable[[dict[str, Any]], None] | None = None,
) -> SessionResult:
    """Opens the hardware run, runs one :class:`Session` on its arm (train, validate) and
    writes the session's outputs to ``out_dir``.

    Raises:
        InvalidParameterError: The session's sample time is not the arm's control period.
    """
    from learning.errors import InvalidParameterError

    if abs(config.ppo.control_timestep - hardware.control_timestep) > 1e-9:
        raise InvalidParameterError(
            f"the session's sample time ({config.ppo.control_timestep:g} s) must be the arm's "
            f"control period ({hardware.control_timestep:g} s)."
        )
    with hardware_rig(hardware) as rig:
        env = ArmBoardEnv(rig, config.steps, hardware.level_seconds)
        session = Session(config, out_dir, env=env, on_episode=on_episode)
        try:
            session.train()
            session.validate(ArmBoardEnv(rig, config.validation_steps, hardware.level_seconds, level_first=True))
        finally:
            session.close()
    return session.finish()
