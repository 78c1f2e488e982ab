"""The viewer of a board environment: its start view, its goal, its reward, its numbers.

:func:`board_viewer` is what ``twin run``, ``teleop``, ``train`` and ``experiment`` show:
a :class:`MeshcatViewer` looking at the board from the scene's ``perspective`` camera,
whose goal marker follows the human's intended goal, whose heads-up line and grip arrow
read the environment, and whose board shows the task's reward map where it has one.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.viewer.streamer import MeshcatViewer

# The scene camera the viewer starts from (assets/mjcf/room.xml), aimed at the board.
VIEW_CAMERA = "perspective"


def board_view(model: mujoco.MjModel, info) -> dict:
    """The viewer's start view of a board scene: from :data:`VIEW_CAMERA` (where the
    scene has it) towards the board; keyword arguments of the viewer's scene."""
    has_camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, VIEW_CAMERA) >= 0
    return {"camera": VIEW_CAMERA if has_camera else None, "target": info.p_world_board}


def reward_map_of(reward) -> tuple[np.ndarray, np.ndarray] | None:
    """(values (nx, ny), extent [m]) of a reward with ``values`` and a ``grid``
    (``x_range``, ``y_range``), such as :class:`learning.evl.reward.RewardMap`; else None."""
    if hasattr(reward, "values") and hasattr(reward, "grid"):
        return np.asarray(reward.values), np.array([reward.grid.x_range, reward.grid.y_range])
    return None


def board_viewer(env, zmq_url: str | None = None, **options) -> MeshcatViewer:
    """A viewer of ``env`` (a :func:`twin.load` environment) on the server at ``zmq_url``
    (None: a local one); ``options`` are :class:`MeshcatViewer`'s switches.

    Raises:
        ViewerError: If the server cannot be started or reached.
    """
    task, model = env.task, env.physics.model.ptr
    viewer = MeshcatViewer(
        model, zmq_url=zmq_url, goal_source=lambda: task.human.intended_goal,
        **board_view(model, task.info), **options,
    )
    viewer.watch(env)
    shown = reward_map_of(task.reward_fn)
    if shown is not None:
        viewer.set_reward_map(*shown)
    return viewer
