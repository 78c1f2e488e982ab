"""Overlays: the reward map, the goals and the ball's trail on the board; the grip force.

The board's overlays live in the board body's frame, a little above its top surface (the
board frame's z = 0 plane), so they tilt with the board: the reward map, the human's
intended goal (green disc), the policy's goal (blue ring) and the ball's fading trail.
The robot's grip force is an arrow in the world frame from the robot's pivot, 1 cm per
newton up to 25 cm (25 N); the heads-up line gives its value.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np

from twin.viewer.errors import ViewerError
from twin.viewer.scene import R_Y_TO_Z, png_bytes

OVERLAY_HEIGHT = 0.002  # [m] above the board's top, clear of the 0.5 mm ArUco markers
REWARD_OPACITY = 1.0  # opaque: viridis blended with the tan board gave colours that are on no scale
REWARD_COLORMAP = "viridis"  # the live view's, the replays' and twin evl-plot's
REWARD_LABEL = "reward"  # under the colour bar, unless the caller says what the map is
GOAL_RADIUS = 0.025  # [m]
GOAL_HEIGHT = 0.004  # [m]
GOAL_COLOR = 0x1fd655
POLICY_GOAL_COLOR = 0x2a6fdb
POLICY_GOAL_RADIUS = 0.018  # [m], inside the intended goal's disc when the two agree
TRAIL_POINT_SIZE = 0.012  # [m]
TRAIL_NEW_RGB = np.array([1.0, 0.35, 0.1])  # the newest point; older ones fade to white
TRAIL_OLD_RGB = np.array([1.0, 1.0, 1.0])
FORCE_SCALE = 0.01  # [m/N]: arrow length per newton
FORCE_MAX_LENGTH = 0.25  # [m]: a larger force (25 N and up) stops here; the heads-up line has its value
FORCE_COLOR = 0xE8C21B
FORCE_SHAFT_RADIUS = 0.004  # [m]
FORCE_HEAD_LENGTH = 0.02  # [m]
FORCE_HEAD_RADIUS = 0.01  # [m]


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


def value_range(values: np.ndarray) -> tuple[float, float]:
    """(min, max) of a map's finite values, the range its colours and its bar span; (0, 1) if none."""
    finite = np.asarray(values, dtype=float)[np.isfinite(values)]
    return (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)


def reward_texture_png(values: np.ndarray, colormap: str = REWARD_COLORMAP) -> bytes:
    """The reward map ``values`` (nx, ny) as a PNG: x to the right, y up, low to high colours."""
    import matplotlib

    v = check_reward_values(values)
    lo, hi = value_range(v)
    normed = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    rgba = matplotlib.colormaps[colormap](normed, bytes=True)  # (nx, ny, 4)
    # Image row 0 is the top (largest y); column i is x cell i.
    return png_bytes(rgba.transpose(1, 0, 2)[::-1])


def draw_reward_map(vis: meshcat.Visualizer, values: np.ndarray, extent: np.ndarray) -> None:
    """Draws ``values`` (nx, ny) over ``extent`` [m] as a semi-transparent texture."""
    (x0, x1), (y0, y1) = check_extent(extent)
    texture = g.ImageTexture(g.PngImage(reward_texture_png(values)))
    material = g.MeshBasicMaterial(color=0xFFFFFF, map=texture, opacity=REWARD_OPACITY,
                                   transparent=REWARD_OPACITY < 1.0)
    vis.set_object(g.Box([x1 - x0, y1 - y0, 1e-4]), material)
    vis.set_transform(tf.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, OVERLAY_HEIGHT]))


def draw_goal_marker(vis: meshcat.Visualizer, color: int = GOAL_COLOR, radius: float = GOAL_RADIUS) -> None:
    """Draws a goal marker disc (shown or hidden with the node's ``visible`` property)."""
    vis.set_object(g.Cylinder(GOAL_HEIGHT, radius), g.MeshLambertMaterial(color=color, opacity=0.85))


def draw_policy_goal_marker(vis: meshcat.Visualizer) -> None:
    """The policy's goal: a smaller blue disc, drawn a little above the intended goal's."""
    draw_goal_marker(vis, POLICY_GOAL_COLOR, POLICY_GOAL_RADIUS)


def move_goal(vis: meshcat.Visualizer, p_board_goal: np.ndarray, lift: float = 0.0) -> None:
    """Puts a goal marker at ``p_board_goal`` (x, y) [m] in the board frame, ``lift`` [m] higher."""
    x, y = (float(c) for c in np.asarray(p_board_goal, dtype=float)[:2])
    vis.set_transform(tf.translation_matrix([x, y, OVERLAY_HEIGHT + GOAL_HEIGHT / 2 + lift]) @ R_Y_TO_Z)


def draw_trail(vis: meshcat.Visualizer, p_board_trail: np.ndarray) -> None:
    """The ball's recent positions (N, 2) [m] in the board frame, oldest first, as dots
    fading from white (oldest) to orange (newest)."""
    points = np.asarray(p_board_trail, dtype=float).reshape(-1, 2)
    position = np.c_[points, np.full(len(points), OVERLAY_HEIGHT)].T.astype(np.float32)
    age = np.linspace(0.0, 1.0, len(points))[:, None]  # 0 oldest, 1 newest
    color = (TRAIL_OLD_RGB + age * (TRAIL_NEW_RGB - TRAIL_OLD_RGB)).T.astype(np.float32)
    vis.set_object(g.Points(g.PointsGeometry(position, color), g.PointsMaterial(size=TRAIL_POINT_SIZE)))


def draw_force_arrow(vis: meshcat.Visualizer) -> None:
    """An arrow along its node's +z (a unit shaft and a head); :func:`force_arrow_transforms`
    places and sizes it."""
    material = g.MeshLambertMaterial(color=FORCE_COLOR)
    vis["shaft"].set_object(g.Cylinder(1.0, FORCE_SHAFT_RADIUS), material)
    vis["head"].set_object(g.Cylinder(FORCE_HEAD_LENGTH, radiusTop=0.0, radiusBottom=FORCE_HEAD_RADIUS), material)


def force_arrow_transforms(p_world_pivot: np.ndarray, f_world: np.ndarray) -> dict[str, np.ndarray]:
    """Transforms of the arrow's node, ``shaft`` and ``head`` for a force ``f_world`` [N]
    at ``p_world_pivot`` [m]: the whole arrow is ``FORCE_SCALE`` per newton long, at most
    :data:`FORCE_MAX_LENGTH` (a 140 N spike would otherwise run 1.4 m out of the view)."""
    f = np.asarray(f_world, dtype=float)
    magnitude = float(np.linalg.norm(f))
    shaft = max(min(FORCE_SCALE * magnitude, FORCE_MAX_LENGTH) - FORCE_HEAD_LENGTH, 1e-4)
    z = f / magnitude if magnitude > 1e-9 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T_world_arrow = np.eye(4)
    T_world_arrow[:3, :3] = np.c_[x, np.cross(z, x), z]
    T_world_arrow[:3, 3] = p_world_pivot
    stretch = np.diag([1.0, 1.0, shaft, 1.0])
    return {
        "": T_world_arrow,
        "shaft": tf.translation_matrix([0, 0, shaft / 2]) @ stretch @ R_Y_TO_Z,
        "head": tf.translation_matrix([0, 0, shaft + FORCE_HEAD_LENGTH / 2]) @ R_Y_TO_Z,
    }


def reward_at(values: np.ndarray, extent: np.ndarray, p_board: np.ndarray) -> float:
    """The map's reward at ``p_board`` (x, y) [m], bilinear between cell centres (clamped at the edges)."""
    (x0, x1), (y0, y1) = extent
    nx, ny = values.shape
    # Cell i's centre is at x0 + (i + 0.5) dx: fractional index i = (x - x0) / dx - 0.5.
    fx = np.clip((p_board[0] - x0) / (x1 - x0) * nx - 0.5, 0.0, nx - 1.0)
    fy = np.clip((p_board[1] - y0) / (y1 - y0) * ny - 0.5, 0.0, ny - 1.0)
    i, j = min(int(fx), nx - 2) if nx > 1 else 0, min(int(fy), ny - 2) if ny > 1 else 0
    a, b = fx - i, fy - j
    i1, j1 = min(i + 1, nx - 1), min(j + 1, ny - 1)
    return float(
        (1 - a) * (1 - b) * values[i, j] + a * (1 - b) * values[i1, j]
        + (1 - a) * b * values[i, j1] + a * b * values[i1, j1]
    )


def load_reward_map(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(values (nx, ny), extent [[x_min, x_max], [y_min, y_max]] [m]) of a saved reward map.

    The file is an ``.npz`` with ``values``, ``x_range`` and ``y_range``, as a session's
    ``reward_maps/map_NNNN.npz`` (:func:`learning.study.session.save_reward_map`).

    Raises:
        ViewerError: Naming what the file lacks.
    """
    import zipfile
    import zlib

    from twin.inputs import MiB, check_input_file, check_npz_members

    hint = "expected a session's reward_maps/map_NNNN.npz"
    check_input_file(path, "Reward map", 64 * MiB, hint, ViewerError)
    # A map of --grid 512 and its features inflate to a few tens of MiB.
    check_npz_members(
        path, "Reward map", max_members=64, max_inflated=256 * MiB, max_rows=4096, max_columns=4096,
        text_members={"method": 1024}, hint=hint, error=ViewerError,
    )
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("values", "x_range", "y_range") if k not in data.files]
            if missing:
                raise ViewerError(
                    f"Reward map {path!r} lacks {', '.join(missing)}; a reward map is an .npz with "
                    f"values (nx, ny), x_range and y_range, as a session's reward_maps/map_NNNN.npz."
                )
            values, extent = data["values"], np.array([data["x_range"], data["y_range"]])
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        if isinstance(exc, ViewerError):
            raise
        raise ViewerError(f"Reward map {path!r} cannot be read as an .npz ({exc}); {hint}.") from exc
    try:
        values, extent = check_reward_values(values), check_extent(extent)
    except (ViewerError, ValueError, TypeError) as exc:
        raise ViewerError(f"Reward map {path!r}: {exc}") from exc
    if not np.isfinite(values).any():
        raise ViewerError(f"Reward map {path!r} holds no finite value (all NaN or infinite); {hint}.")
    return values, extent
