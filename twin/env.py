"""``twin.load``: a dm_control environment for one board."""

from __future__ import annotations

import numpy as np
from dm_control.mujoco import wrapper
from dm_control.rl import control

from control.human import Human
from twin.errors import ParameterError
from twin.scene import load_model
from twin.task import CONTROL_TIMESTEP, EPISODE_STEPS, BoardPhysics, BoardTask, RewardFn


def load(
    board: str,
    *,
    seed: int | np.random.Generator | None = None,
    human: Human | None = None,
    reward: RewardFn | None = None,
    steps: int = EPISODE_STEPS,
    control_timestep: float = CONTROL_TIMESTEP,
    **task_kwargs,
) -> control.Environment:
    """The cooperation task on ``board`` as a dm_control environment.

    Args:
        board: ``"walled"`` (the paper's environment 1) or ``"open"`` (environment 2).
        seed: Seed or generator for the ball's start and the human.
        human: The partner on the human's edge; a level-holding human by default.
        reward: Maps the ball position in the board frame [m] to a reward.
        steps: Control steps per episode.
        control_timestep: [s].
        **task_kwargs: Passed to :class:`twin.task.BoardTask` (rate_limit, max_tilt).

    Raises:
        UnknownNameError: (a ValueError) if ``board`` is not a known board.
    """
    if not (isinstance(steps, (int, np.integer)) and steps > 0):
        raise ParameterError(f"steps must be a positive integer, got {steps!r}.")
    model, info = load_model(board)
    physics = BoardPhysics.from_model(wrapper.MjModel(model))
    physics.bind_board(info)
    task = BoardTask(
        info, human=human, reward=reward, random=seed, control_timestep=control_timestep, **task_kwargs
    )
    env = control.Environment(
        physics, task, time_limit=steps * control_timestep, control_timestep=control_timestep
    )
    # One mj_step call per control step (dm_control's legacy stepping splits each step).
    env.physics.legacy_step = False
    return env


def physics_steps_per_control_step(env: control.Environment) -> int:
    """How many ``mj_step`` one control step of ``env`` takes."""
    return int(round(env.control_timestep() / env.physics.model.opt.timestep))
