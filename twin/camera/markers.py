"""The ArUco markers on the boards: their images and where they sit in the board frame.

The board MJCF files are the one source of truth: each marker is a thin visual box on the
board body named ``aruco_<id>`` whose top face carries the texture :func:`marker_image` of
that id (written to ``assets/textures/`` by ``scripts/make_marker_textures.py``, which reads
the ids from the same MJCF). :func:`board_layout` reads the boxes back from the compiled
scene, so the tracker and the rendered board cannot disagree; a real board is printed with
the same layout.

MuJoCo maps a 2-D texture onto a box's top face with the image's top-left corner at the
face's (-x, +y) corner and the image's rows running toward -y (checked by rendering in
``tests/test_camera.py``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import mujoco
import numpy as np

from assets import ASSETS_DIR
from twin.camera.errors import CameraError
from twin.errors import AssetError

DICTIONARY_ID = cv2.aruco.DICT_4X4_50
DICTIONARY_NAME = "4x4_50"
GEOM_PREFIX = "aruco_"
MARKER_CELLS = 6  # 4 x 4 data cells and a one-cell black border
QUIET_CELLS = 1  # white cells around the black border on each side (the detector needs them)
CELL_PX = 16  # texture pixels per cell
TEXTURE_DIR: Path = ASSETS_DIR / "textures"

# Corners of a marker's black square in its geom's frame, in units of the square's half
# side, in ArUco's corner order: the marker image's top-left, top-right, bottom-right,
# bottom-left.
_UNIT_CORNERS = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])


def dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(DICTIONARY_ID)


def marker_image(marker_id: int) -> np.ndarray:
    """The texture of marker ``marker_id``: the marker and its white quiet zone (uint8, square)."""
    side = MARKER_CELLS * CELL_PX
    marker = cv2.aruco.generateImageMarker(dictionary(), int(marker_id), side, borderBits=1)
    pad = QUIET_CELLS * CELL_PX
    return cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def texture_path(marker_id: int) -> Path:
    return TEXTURE_DIR / f"aruco_{DICTIONARY_NAME}_{int(marker_id)}.png"


@dataclasses.dataclass(frozen=True, eq=False)  # arrays have no single truth value
class MarkerLayout:
    """Markers on one board.

    Attributes:
        ids: Marker ids, one per row of ``corners_board``.
        corners_board: (N, 4, 3) corners of each marker's black square in the board frame
            [m], in ArUco's corner order (image top-left, top-right, bottom-right,
            bottom-left).
    """

    ids: tuple[int, ...]
    corners_board: np.ndarray

    def __post_init__(self) -> None:
        corners = np.asarray(self.corners_board, dtype=float)
        if corners.shape != (len(self.ids), 4, 3):
            raise CameraError(
                f"corners_board must have shape ({len(self.ids)}, 4, 3) for {len(self.ids)} ids, "
                f"got {corners.shape}."
            )
        if len(set(self.ids)) != len(self.ids):
            raise CameraError(f"Marker ids must be unique, got {list(self.ids)}.")
        object.__setattr__(self, "corners_board", corners)

    @property
    def side(self) -> np.ndarray:
        """Side length of each marker's black square [m]."""
        return np.linalg.norm(self.corners_board[:, 1] - self.corners_board[:, 0], axis=1)


def layout_from_model(model: mujoco.MjModel, body: str = "board") -> MarkerLayout:
    """The markers on ``body``: its box geoms named ``aruco_<id>``.

    Raises:
        AssetError: if a marker geom is not a square box, or the body has no markers.
    """
    body_id = model.body(body).id
    ids, corners = [], []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith(GEOM_PREFIX) or model.geom_bodyid[g] != body_id:
            continue
        size = model.geom_size[g]
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or not np.isclose(size[0], size[1]):
            raise AssetError(f"Marker geom {name!r} must be a box with a square top, got size {size}.")
        half = size[0] * MARKER_CELLS / (MARKER_CELLS + 2 * QUIET_CELLS)
        R_board_geom = np.zeros(9)
        mujoco.mju_quat2Mat(R_board_geom, model.geom_quat[g])
        p_geom = np.column_stack([half * _UNIT_CORNERS, np.full(4, size[2])])
        corners.append(model.geom_pos[g] + p_geom @ R_board_geom.reshape(3, 3).T)
        ids.append(int(name[len(GEOM_PREFIX) :]))
    if not ids:
        raise AssetError(f"Body {body!r} carries no marker geoms named '{GEOM_PREFIX}<id>'.")
    return MarkerLayout(tuple(ids), np.array(corners))


def board_layout(board: str) -> MarkerLayout:
    """The markers of the twin's ``board`` (one of :data:`twin.scene.BOARDS`)."""
    from twin.scene import load_model

    model, _ = load_model(board)
    return layout_from_model(model)
