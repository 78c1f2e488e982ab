"""Writes the ArUco marker textures of the boards to ``assets/textures/``.

The marker ids come from the board MJCF files (box geoms named ``aruco_<id>``), the images
from :func:`twin.camera.markers.marker_image`. Run after adding or renumbering a marker:
``python scripts/make_marker_textures.py``.
"""

from __future__ import annotations

import cv2
import mujoco

from assets import MJCF_DIR
from twin.camera.markers import GEOM_PREFIX, TEXTURE_DIR, marker_image, texture_path
from twin.scene import BOARDS


def marker_ids(board: str) -> list[int]:
    # Parsed, not compiled: compiling needs the textures this script writes.
    spec = mujoco.MjSpec.from_file(str(MJCF_DIR / f"{board}.xml"))
    return [int(g.name[len(GEOM_PREFIX) :]) for g in spec.geoms if g.name.startswith(GEOM_PREFIX)]


def main() -> None:
    TEXTURE_DIR.mkdir(parents=True, exist_ok=True)
    for board in BOARDS:
        for marker_id in marker_ids(board):
            path = texture_path(marker_id)
            cv2.imwrite(str(path), marker_image(marker_id))
            print(f"{board}: {path}")


if __name__ == "__main__":
    main()
