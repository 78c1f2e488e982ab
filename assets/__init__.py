"""The project's data files (MJCF scenes, textures, pretrained policies), shipped as package data."""

from __future__ import annotations

from pathlib import Path

ASSETS_DIR: Path = Path(__file__).parent
MJCF_DIR: Path = ASSETS_DIR / "mjcf"
