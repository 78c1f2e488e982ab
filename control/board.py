"""What a holder knows of the board: the facts of one board scene and the command contract.

Both holders, the robot's policy and the human, send the same kind of command: (roll,
pitch) rates normalised to [-1, 1], one every :data:`CONTROL_TIMESTEP`; 1 means
:data:`RATE_LIMIT`, and the commanded angles are clipped at +-:data:`MAX_TILT`. The twin
(``twin/task.py``) integrates them; the simulated subjects and the policies plan with the
same numbers, so they live here, once.
"""

from __future__ import annotations

import dataclasses

import numpy as np

CONTROL_TIMESTEP = 0.05  # [s], the paper's sample time (Table I).
RATE_LIMIT = float(np.deg2rad(20.0))  # [rad/s] tilt rate at |command| = 1.
MAX_TILT = float(np.deg2rad(15.0))  # [rad] largest commanded tilt on either axis.


@dataclasses.dataclass(frozen=True)
class BoardInfo:
    """Facts of one compiled board scene.

    Attributes:
        name: Board name, one of ``twin.scene.BOARDS``.
        p_world_board: Board origin at zero angles [m] (world frame).
        p_board_robot_grip: Robot pivot in the board frame [m].
        R_board_robot_grip: Orientation of the robot grip frame in the board frame.
        p_board_human_grip: Human pivot in the board frame [m].
        p_board_ball_start: Ball start (the pivots' midpoint) in the board frame [m].
        ball_extent: [[x_min, x_max], [y_min, y_max]] reachable by the ball's centre [m].
        plate_extent: [[x_min, x_max], [y_min, y_max]] of the plate [m].
        ball_radius: [m].
    """

    name: str
    p_world_board: np.ndarray
    p_board_robot_grip: np.ndarray
    R_board_robot_grip: np.ndarray
    p_board_human_grip: np.ndarray
    p_board_ball_start: np.ndarray
    ball_extent: np.ndarray
    plate_extent: np.ndarray
    ball_radius: float

    @property
    def p_board_pivot_mid(self) -> np.ndarray:
        return 0.5 * (self.p_board_robot_grip + self.p_board_human_grip)
