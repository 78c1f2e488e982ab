"""The viewer of a board environment: its start view, its goal, its reward, its numbers.

:func:`board_viewer` is what ``twin run``, ``teleop``, ``train`` and ``experiment`` show:
a :class:`MeshcatViewer` looking at the board from the scene's ``perspective`` camera,
whose goal marker follows the human's intended goal, whose heads-up line and grip arrow
read the environment, and whose board shows the task's reward map where it has one.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.viewer.options import ViewerOptions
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


def board_viewer(env, options: ViewerOptions = ViewerOptions()) -> MeshcatViewer:
    """A viewer of ``env`` (a :func:`twin.load` environment) as ``options`` say (on the
    server at ``options.zmq_url``, or a local one).

    Raises:
        ViewerError: If the server cannot be started or reached.
    """
    task, model = env.task, env.physics.model.ptr
    viewer = MeshcatViewer(
        model, options, goal_source=lambda: task.human.intended_goal, **board_view(model, task.info),
    )
    viewer.watch(env)
    shown = reward_map_of(task.reward_fn)
    if shown is not None:
        viewer.set_reward_map(*shown)
    return viewer


class Viewers:
    """Several viewers of one run as one viewer: each call goes to every viewer that has
    that method (a live session's participant page and the experimenter's, which shows
    what the participant's leaves out)."""

    def __init__(self, *viewers: MeshcatViewer) -> None:
        self.viewers = viewers

    def __getattr__(self, name: str):
        targets = [getattr(v, name) for v in self.viewers if hasattr(v, name)]
        if not targets or not all(callable(t) for t in targets):
            raise AttributeError(name)

        def call(*args, **kwargs) -> None:
            for target in targets:
                target(*args, **kwargs)

        return call


def paired_viewer(env, options: ViewerOptions, other_options: ViewerOptions) -> Viewers:
    """A :class:`Viewers` of ``env``: a :func:`board_viewer` with ``options`` and one with
    ``other_options`` (each on the server its ``zmq_url`` names)."""
    return Viewers(board_viewer(env, options), board_viewer(env, other_options))
