"""The twin seen remotely in a browser: meshcat, live (:class:`MeshcatViewer`) and in replay.

``MeshcatViewer`` is a :class:`twin.observers.StepObserver`: give it to the run loop and
it draws the model once, then streams body poses beside the loop; :func:`board_viewer`
makes one for a board environment. ``episode_animation`` turns a recording into a meshcat
animation with a time slider. What is drawn where: docs/viewer.md.
"""

from twin.viewer.animation import episode_animation, episode_poses
from twin.viewer.board import board_view, board_viewer
from twin.viewer.connection import MeshcatConnection, check_zmq_url
from twin.viewer.errors import ViewerError
from twin.viewer.overlays import load_reward_map
from twin.viewer.scene import Scene
from twin.viewer.streamer import MeshcatViewer, StreamStats

__all__ = [
    "MeshcatConnection",
    "MeshcatViewer",
    "Scene",
    "StreamStats",
    "ViewerError",
    "board_view",
    "board_viewer",
    "check_zmq_url",
    "episode_animation",
    "episode_poses",
    "load_reward_map",
]
