"""Prints the twin's physical sanity figures that docs/model.md quotes.

Run: ``python scripts/physics_facts.py``.
"""

from __future__ import annotations

import numpy as np

from twin.physics_checks import rolling_acceleration, tilt_after_one_second


def main() -> None:
    for tilt in (3.0, 6.0, 10.0):
        a, expected = rolling_acceleration(tilt)
        print(
            f"tilt {tilt:4.1f} deg: ball acceleration {a:.3f} m/s^2, "
            f"(5/7) g sin(theta) {expected:.3f} m/s^2, ratio {a / expected:.3f}"
        )
    for board, angles in (("walled", (10.0, 0.0)), ("walled", (0.0, 10.0)), ("open", (7.0, -6.0))):
        measured = np.round(tilt_after_one_second(board, angles), 3)
        print(f"{board}: commanded {angles} deg, measured after 1 s {measured} deg")


if __name__ == "__main__":
    main()
