"""Where a trajectory dwells, and whether a session returns to a place it left.

The measures the simulated subjects' detours and recalls are calibrated by
(docs/subject.md): an episode's *dwell peak* is the place of its trajectory with the most
of the episode's time within :data:`DWELL_RADIUS`; its *dwell place* is the subject's
candidate place nearest that peak, if one lies within :data:`PLACE_RADIUS`; a session
*recalls* a place when that place is the dwell place of an episode, another candidate is
the dwell place of a later one, and the first place is it again after that.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

DWELL_RADIUS = 0.02  # [m] "at" a place, for the dwell peak
PLACE_RADIUS = 0.05  # [m] a dwell peak this near a candidate place is at that place
_STRIDE = 4  # every 4th step (0.2 s) is plenty to find where a 40 s episode dwells


def dwell_peak(xy: np.ndarray, radius: float = DWELL_RADIUS) -> np.ndarray:
    """The position (2,) [m] of trajectory ``xy`` (N, 2) with the most steps within ``radius``."""
    p = np.asarray(xy, dtype=float)
    candidates = p[::_STRIDE]
    near = np.linalg.norm(candidates[:, None, :] - p[None, :, :], axis=-1) <= radius
    return candidates[int(np.argmax(near.sum(axis=1)))].copy()


def dwell_place(peak: np.ndarray, places: np.ndarray, radius: float = PLACE_RADIUS) -> int | None:
    """Index of the candidate place (K, 2) [m] nearest ``peak``, None if none is within ``radius``."""
    d = np.linalg.norm(np.asarray(places) - np.asarray(peak), axis=-1)
    i = int(np.argmin(d))
    return i if d[i] <= radius else None


def recalls(dwell_places: Sequence[int | None]) -> bool:
    """Whether a session's episode dwell places (None: at no candidate) hold a recall:
    a place, then another candidate, then the first place again."""
    seen: set[int] = set()
    current: int | None = None
    for place in dwell_places:
        if place is None:
            continue
        if place != current and place in seen:
            return True
        seen.add(place)
        current = place
    return False
