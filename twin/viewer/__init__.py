"""The twin seen remotely in a browser: meshcat, live (:class:`MeshcatViewer`) and in replay.

What a view shows and where is one :class:`ViewerOptions` (presets ``experimenter`` and
``participant``), built once by the CLI and passed whole. ``MeshcatViewer`` is a
:class:`twin.observers.StepObserver`: give it to the run loop and it draws the model once,
then streams body poses beside the loop; :func:`board_viewer` makes one for a board
environment. ``episode_animation`` turns a recording into a meshcat animation with a time
slider, and ``show_episode`` draws a recording with what its session knew
(:mod:`twin.viewer.replay`). A viewer is four parts, one concern each: the scene
(:mod:`twin.viewer.scene`), the overlays (:mod:`twin.viewer.painter`), the person's status
in the page (:mod:`twin.viewer.page_status`) and the connection's stream
(:mod:`twin.viewer.stream`). What is drawn where: docs/viewer.md.

The names load their modules when first used, so that the CLI can read the options'
choices without importing meshcat.
"""

import importlib

_LAZY = {
    "episode_animation": "twin.viewer.animation",
    "episode_poses": "twin.viewer.animation",
    "board_view": "twin.viewer.board",
    "board_viewer": "twin.viewer.board",
    "MeshcatConnection": "twin.viewer.connection",
    "check_zmq_url": "twin.viewer.connection",
    "ViewerError": "twin.viewer.errors",
    "PRESETS": "twin.viewer.options",
    "ViewerOptions": "twin.viewer.options",
    "preset": "twin.viewer.options",
    "load_reward_map": "twin.viewer.overlays",
    "Scene": "twin.viewer.scene",
    "SessionMarks": "twin.viewer.replay",
    "show_episode": "twin.viewer.replay",
    "MeshcatViewer": "twin.viewer.streamer",
    "StreamStats": "twin.viewer.stream",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'twin.viewer' has no attribute {name!r}")


__all__ = sorted(_LAZY)
