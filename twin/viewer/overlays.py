"""Overlays drawn on the board: the current reward map and the human's intended goal.

Both live in the board body's frame, a little above its top surface (the board frame's
z = 0 plane), so they tilt with the board.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np

from twin.viewer.errors import ViewerError
from twin.viewer.scene import R_Y_TO_Z, png_bytes

OVERLAY_HEIGHT = 0.002  # [m] above the board's top, clear of the 0.5 mm ArUco markers
REWARD_OPACITY = 0.6
REWARD_COLORMAP = "viridis"
GOAL_RADIUS = 0.025  # [m]
GOAL_HEIGHT = 0.004  # [m]
GOAL_COLOR = 0x1fd655


def check_extent(extent: object) -> np.ndarray:
    """``[[x_min, x_max], [y_min, y_max]]`` [m] as a (2, 2) array; raises ValueError otherwise."""
    e = np.asarray(extent, dtype=float)
    if e.shape != (2, 2) or not np.all(np.isfinite(e)) or not np.all(e[:, 0] < e[:, 1]):
        raise ViewerError(
            f"extent must be [[x_min, x_max], [y_min, y_max]] [m] with min < max; got {extent!r}."
        )
    return e


def check_reward_values(values: object) -> np.ndarray:
    """A reward map's cell values as a float (nx, ny) array; raises ValueError otherwise."""
    v = np.array(values, dtype=float)
    if v.ndim != 2 or v.size == 0:
        raise ViewerError(f"values must be a non-empty (nx, ny) array; got shape {v.shape}.")
    return v


def reward_texture_png(values: np.ndarray, colormap: str = REWARD_COLORMAP) -> bytes:
    """The reward map ``values`` (nx, ny) as a PNG: x to the right, y up, low to high colours."""
    import matplotlib

    v = check_reward_values(values)
    finite = v[np.isfinite(v)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    normed = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    rgba = matplotlib.colormaps[colormap](normed, bytes=True)  # (nx, ny, 4)
    # Image row 0 is the top (largest y); column i is x cell i.
    return png_bytes(rgba.transpose(1, 0, 2)[::-1])


def draw_reward_map(vis: meshcat.Visualizer, values: np.ndarray, extent: np.ndarray) -> None:
    """Draws ``values`` (nx, ny) over ``extent`` [m] as a semi-transparent texture."""
    (x0, x1), (y0, y1) = check_extent(extent)
    texture = g.ImageTexture(g.PngImage(reward_texture_png(values)))
    material = g.MeshBasicMaterial(color=0xFFFFFF, map=texture, opacity=REWARD_OPACITY, transparent=True)
    vis.set_object(g.Box([x1 - x0, y1 - y0, 1e-4]), material)
    vis.set_transform(tf.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, OVERLAY_HEIGHT]))


def draw_goal_marker(vis: meshcat.Visualizer) -> None:
    """Draws the goal marker (shown or hidden with the node's ``visible`` property)."""
    vis.set_object(
        g.Cylinder(GOAL_HEIGHT, GOAL_RADIUS), g.MeshLambertMaterial(color=GOAL_COLOR, opacity=0.85)
    )


def move_goal(vis: meshcat.Visualizer, p_board_goal: np.ndarray) -> None:
    """Puts the goal marker at ``p_board_goal`` (x, y) [m] in the board frame."""
    x, y = (float(c) for c in np.asarray(p_board_goal, dtype=float)[:2])
    vis.set_transform(tf.translation_matrix([x, y, OVERLAY_HEIGHT + GOAL_HEIGHT / 2]) @ R_Y_TO_Z)
