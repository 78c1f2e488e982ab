"""Board angles and the poses of the holding points.

Frames: ``world`` (z up, robot base at the origin), ``board`` (origin at the centre of the
board's top surface, x along the board, y from the robot's edge to the human's edge, z
normal to the surface). At zero angles the board frame is the world frame shifted.

Board angles are (roll, pitch) [rad]: the board's orientation is
``R_world_board = Rx(roll) @ Ry(pitch)``. Both holders turn the board about the midpoint of
the two pivots, so a command is the pose that each pivot would have on a board at those
angles.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np


def board_rotation(roll: float, pitch: float) -> np.ndarray:
    """``R_world_board`` for board angles (roll, pitch) [rad]."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    return np.array(
        [
            [cp, 0.0, sp],
            [sr * sp, cr, -sr * cp],
            [-cr * sp, sr, cr * cp],
        ]
    )


def board_angles(R_world_board: np.ndarray) -> np.ndarray:
    """(roll, pitch) [rad] of a board orientation (its yaw is ignored)."""
    # min/max rather than np.clip on one number: the same value, a tenth of the time.
    pitch = np.arcsin(min(max(R_world_board[0, 2], -1.0), 1.0))
    roll = np.arctan2(R_world_board[2, 1], R_world_board[1, 1])
    return np.array([roll, pitch])


@dataclasses.dataclass(frozen=True)
class BoardGeometry:
    """Where the board sits and where it is held.

    Attributes:
        p_world_board: Board origin at zero angles, in the world frame [m].
        p_board_pivot_mid: Midpoint of the two pivots in the board frame [m]; the board
            turns about it.
    """

    p_world_board: np.ndarray
    p_board_pivot_mid: np.ndarray

    @functools.cached_property
    def p_world_pivot_mid(self) -> np.ndarray:
        """The pivots' midpoint in the world frame [m]: the fixed centre the board turns about."""
        return self.p_world_board + self.p_board_pivot_mid

    def T_world_board(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Board pose (position [m], rotation) for board angles (roll, pitch) [rad]."""
        R = board_rotation(float(angles[0]), float(angles[1]))
        return self.p_world_pivot_mid - R @ self.p_board_pivot_mid, R

    def T_world_frame(
        self, angles: np.ndarray, p_board_frame: np.ndarray, R_board_frame: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pose in the world of a frame fixed to the board, for board angles [rad]."""
        p_wb, R_wb = self.T_world_board(angles)
        return p_wb + R_wb @ p_board_frame, R_wb @ R_board_frame
