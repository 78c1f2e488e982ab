"""A session of Algorithm 1 on the arm over CAN: :class:`~learning.study.session.Session`
driven over the hardware adapter (:class:`twin.hardware.arm_env.ArmBoardEnv`).

The session is the twin's, step for step: the same reward, PPO, goal frame, recordings
and ``session.json`` (``twin compare`` reads it). Only the environment differs: each
step moves the arm and measures it, the twin mirroring it. Between episodes, while the
learner works (the reward update, a rehearsal), the arm holds its last targets by its
own watchdog, its heartbeat and feedback kept by the CAN I/O process; the next episode
levels the board and waits for a ball at its start. The validation episode runs on the
arm too, ``validation_steps`` long.

A live session (:class:`learning.study.live.LiveSession`) runs on the arm through
:func:`live_on_arm`: the person's hand holds the board's edge, their input gives only
its buttons.
"""

from __future__ import annotations

import contextlib
import os
from typing import Any, Callable, Iterator

from control.human import Human
from learning.study.live import LiveOptions
from learning.study.session import Session, SessionConfig, SessionResult
from twin.hardware.arm_env import ArmBoardEnv
from twin.hardware.episode import Rig, no_wait
from twin.hardware.run import HardwareConfig, hardware_rig

# The ready prompt's addition on the real setup, where the person places each ball.
PLACE_BALL = "place the ball on its start mark first"


def check_sample_time(config: SessionConfig, hardware: HardwareConfig) -> None:
    """Raises InvalidParameterError unless the session's sample time is the arm's control period."""
    from learning.errors import InvalidParameterError

    if abs(config.ppo.control_timestep - hardware.control_timestep) > 1e-9:
        raise InvalidParameterError(
            f"the session's sample time ({config.ppo.control_timestep:g} s) must be the arm's "
            f"control period ({hardware.control_timestep:g} s)."
        )


def arm_envs(rig: Rig, level_seconds: float) -> Callable[[int, Human | None, bool], ArmBoardEnv]:
    """A session's environments on the rig's arm: ``(steps, partner, validation)`` to an
    :class:`ArmBoardEnv`; the validation's levels the board before its one episode
    [``level_seconds``: s]."""
    return lambda steps, partner, validation: ArmBoardEnv(
        rig, steps, level_seconds, level_first=validation, partner=partner
    )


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
    check_sample_time(config, hardware)
    with hardware_rig(hardware) as rig:
        make_env = arm_envs(rig, hardware.level_seconds)
        session = Session(
            config, out_dir, env=make_env(config.steps, None, False), on_episode=on_episode,
            meta={"backend": rig.arm.backend},
        )
        try:
            session.train()
            session.validate(make_env(config.validation_steps, None, True))
        finally:
            session.close()
    return session.finish()


@contextlib.contextmanager
def live_on_arm(config: SessionConfig, hardware: HardwareConfig) -> Iterator[LiveOptions]:
    """Opens the hardware run for a live session; yields the session's options on it
    (:class:`~learning.study.live.LiveOptions`, the person's side left to the caller).

    Its environments are the arm's, which paces itself (no pacer of the session's); the
    recordings name the arm's backend. On the real setup the person's ready press says
    the ball is placed (the prompt says to place it); a stand-in world's ball is waited
    for at its start.

    Raises:
        InvalidParameterError: The session's sample time is not the arm's control period.
    """
    check_sample_time(config, hardware)
    # The session's own ready press says the ball is placed: the rig waits for nothing more.
    with hardware_rig(hardware, person_ready=no_wait) as rig:
        yield LiveOptions(
            make_env=arm_envs(rig, hardware.level_seconds), pace=False, meta={"backend": rig.arm.backend},
            ready_note=PLACE_BALL if rig.world is None else "",
        )
