"""A finiteness test for the small arrays the control loop checks every step."""

from __future__ import annotations

import math

import numpy as np


def all_finite(x: np.ndarray) -> bool:
    """True if every entry of ``x`` is finite (no NaN, no infinity).

    ``np.isfinite(x).all()`` for the loop's 6-vectors and 3x3 matrices, faster on them: no
    ufunc dispatch and no reduction's Python layers (the figures: docs/speed.md). Use NumPy
    for large arrays, where the list this builds would cost more.
    """
    return all(map(math.isfinite, x.ravel().tolist()))
