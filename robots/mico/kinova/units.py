"""Kinova's units and joint convention for the MICO, and robots.mico's.

The SDK speaks degrees and degrees per second. Its MICO joint angle is the joint angle of
Kinova's own description of the arm (kinova-ros publishes ``angle * pi / 180``, no sign, no
offset) and so the angle of ``mico.xml`` and :mod:`robots.mico.limits`; the offsets that
Kinova's DH table adds (``-q1``, ``q2 - pi/2``, ...) belong to its DH frames, not to the API
angle. The conversion is written as a sign and an offset per joint all the same, so that it
is one place to change, and the tests check it against the model's kinematics.

Velocities: the firmware reports joint velocities at half their value (kinova-ros doubles
them), and kinova-ros takes a doubled value above 180 as a negative one wrapped by 360; the
MICO's joints (at most 48 deg/s) never come near that, but a reading that did is read the
same way here.
"""

from __future__ import annotations

import numpy as np

# q_robots [rad] = SIGN * radians(q_kinova [deg]) + OFFSET [rad].
SIGN = np.ones(6)
OFFSET = np.zeros(6)
# GetAngularVelocity's reading times this is the joint velocity [deg/s].
VELOCITY_READING_SCALE = 2.0


def angles_from_kinova(deg: np.ndarray) -> np.ndarray:
    """Joint angles [rad] of robots.mico from Kinova's [deg]."""
    return SIGN * np.deg2rad(np.asarray(deg, dtype=float)) + OFFSET


def angles_to_kinova(rad: np.ndarray) -> np.ndarray:
    """Kinova's joint angles [deg] from robots.mico's [rad]."""
    return np.rad2deg((np.asarray(rad, dtype=float) - OFFSET) * SIGN)


def velocities_from_kinova(reading_deg_s: np.ndarray) -> np.ndarray:
    """Joint velocities [rad/s] from GetAngularVelocity's reading."""
    v = np.asarray(reading_deg_s, dtype=float) * VELOCITY_READING_SCALE
    v = np.where(v > 180.0, v - 360.0, v)
    return SIGN * np.deg2rad(v)


def velocities_to_kinova(rad_s: np.ndarray) -> np.ndarray:
    """An angular-velocity command [deg/s] from joint velocities [rad/s]."""
    return np.rad2deg(np.asarray(rad_s, dtype=float) * SIGN)
