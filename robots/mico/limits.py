"""Joint facts of the Kinova MICO (m1n6s200) and the clipping every backend shares.

Numbers from ``robots/mico/FACTS.md`` (kinova-ros m1n6s200 description and
Kinova's published limits). Angles are the Kinova API angles in [rad].
"""

from __future__ import annotations

import numpy as np

from robots.finite import all_finite
from robots.mico.errors import ConfigError, InvalidTargetError

JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))

# Joints 2 and 3 are revolute (50-310 deg, 35-325 deg); 1, 4, 5, 6 are continuous.
JOINT_LOWER = np.array([-np.inf, np.deg2rad(50.0), np.deg2rad(35.0), -np.inf, -np.inf, -np.inf])
JOINT_UPPER = np.array([np.inf, np.deg2rad(310.0), np.deg2rad(325.0), np.inf, np.inf, np.inf])
# Half-width of the position actuators' ctrlrange on the continuous joints [rad]: +-2
# turns about zero, far beyond any board task (the joints themselves stay unlimited).
CONTINUOUS_SPAN = 4.0 * np.pi

# Max joint velocity [rad/s]: 36 deg/s on the large actuators, 48 deg/s on the small ones.
VELOCITY_LIMIT = np.array([0.628, 0.628, 0.628, 0.838, 0.838, 0.838])
# Max joint acceleration [rad/s^2]: 200 deg/s^2 on every joint. The one published figure is
# the base's, about 200 deg/s^2 (Jaco2 firmware, FACTS.md); none is published for the small
# actuators, so they get the same bound rather than a guessed higher one.
ACCELERATION_LIMIT = np.full(6, np.deg2rad(200.0))
# Effort limits [Nm].
EFFORT_LIMIT = np.array([40.0, 80.0, 40.0, 20.0, 20.0, 20.0])

# Kinova's home pose [deg], as listed in the facts.
HOME_DEG = np.array([275.29, 167.58, 57.41, 240.83, 82.84, 75.82])
HOME = np.deg2rad(HOME_DEG)


def clip_targets(
    q_target: np.ndarray,
    q_current: np.ndarray,
    dt: float,
    lower: np.ndarray = JOINT_LOWER,
    upper: np.ndarray = JOINT_UPPER,
    velocity_limit: np.ndarray = VELOCITY_LIMIT,
) -> np.ndarray:
    """Clips joint targets into the joint ranges and to one step of the speed limits.

    Args:
        q_target: Desired joint positions [rad], shape (6,).
        q_current: Current joint positions [rad], shape (6,).
        dt: Time until the next target [s].
        lower: Lower joint limits [rad].
        upper: Upper joint limits [rad].
        velocity_limit: Joint speed limits [rad/s].

    Returns:
        The target actually allowed [rad].

    Raises:
        ValueError: If any target or the current state is NaN or infinite, or dt <= 0.
    """
    q_target = np.asarray(q_target, dtype=float)
    q_current = np.asarray(q_current, dtype=float)
    if q_target.shape != (6,) or q_current.shape != (6,):
        raise InvalidTargetError(
            f"Joint vectors must have shape (6,), got {q_target.shape} and {q_current.shape}."
        )
    if not all_finite(q_target):
        raise InvalidTargetError(f"Joint targets must be finite, got {q_target.tolist()}.")
    if not all_finite(q_current):
        raise InvalidTargetError(f"Current joint positions must be finite, got {q_current.tolist()}.")
    if not dt > 0:
        raise ConfigError(f"dt must be > 0 [s], got {dt}.")
    step = velocity_limit * dt
    # ndarray.clip is np.clip (the same ufunc) without np.clip's dispatch layers: this runs
    # every control step.
    return q_target.clip(q_current - step, q_current + step).clip(lower, upper)
