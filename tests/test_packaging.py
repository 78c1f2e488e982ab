"""A non-editable install finds its MJCF assets as package data, away from the repo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_non_editable_install_loads_both_boards_from_package_data(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(REPO)],
        check=True,
        capture_output=True,
    )
    assert (target / "assets" / "mjcf" / "open.xml").is_file()
    assert (target / "robots" / "mico" / "mico.xml").is_file()
    script = (
        "import twin, twin.scene, robots.mico;"
        "assert twin.__file__.startswith(%r), twin.__file__;"
        "[twin.load(b).reset() for b in twin.BOARDS];"
        "print(robots.mico.MICO_XML)" % str(target)
    )
    env = {**os.environ, "PYTHONPATH": str(target), "MUJOCO_GL": "egl"}
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, check=True, capture_output=True, text=True
    )
    assert out.stdout.strip().startswith(str(target))
