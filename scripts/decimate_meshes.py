"""Decimates Kinova's MICO (m1n6s200) visual meshes into ``robots/mico/meshes/``.

The source is Kinova's kinova-ros ``kinova_description/meshes/`` (binary STL, metres,
each mesh in its link's frame), as kept in ``shared/assets/kinova-m1n6s200/`` with its
BSD-3-Clause license. A browser draws a few thousand triangles a link without effort;
the hand alone has 50,000. Each mesh is merged (duplicate vertices welded), decimated by
quadric edge collapse (fast-simplification, through trimesh) to :data:`FACES` triangles
and written as binary STL next to a copy of the license::

    pip install trimesh fast-simplification   # build-time only; the twin reads STL itself
    python scripts/decimate_meshes.py --source ../shared/assets/kinova-m1n6s200
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "robots" / "mico" / "meshes"

# Triangles per mesh after decimation; meshes already below their budget are kept whole.
FACES: dict[str, int] = {
    "base": 3000,
    "shoulder": 2500,
    "arm_mico": 3000,
    "forearm_mico": 2500,
    "wrist": 2000,
    "hand_2finger": 4000,
    "finger_proximal": 800,
    "finger_distal": 600,
    "ring_big": 452,
    "ring_small": 452,
}


def decimate(source: Path, faces: int):
    """The mesh at ``source`` with its vertices welded, decimated to at most ``faces`` triangles."""
    import trimesh

    mesh = trimesh.load(source, force="mesh")
    mesh.merge_vertices()
    if len(mesh.faces) > faces:
        mesh = mesh.simplify_quadric_decimation(face_count=faces)
    mesh.remove_unreferenced_vertices()
    return mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, required=True, help="folder of Kinova's .STL files and LICENSE")
    parser.add_argument("--out", type=Path, default=OUT, help=f"where the meshes go (default: {OUT})")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, faces in FACES.items():
        mesh = decimate(args.source / f"{name}.STL", faces)
        path = args.out / f"{name}.stl"
        mesh.export(path, file_type="stl")
        print(f"{path.name}: {len(mesh.faces)} triangles, {path.stat().st_size / 1024:.0f} kB")
    shutil.copyfile(args.source / "LICENSE", args.out / "LICENSE")


if __name__ == "__main__":
    main()
