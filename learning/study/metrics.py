"""The paper's evaluation metrics (Eq. 11-16) of one recorded episode.

Goal specification: the goal position ``(mu_x, mu_y)`` (Eq. 11) and the goal
specificity ``U`` (Eq. 12). Task performance: the trajectory length ``L`` (Eq. 13) and
the density ratio ``delta`` (Eq. 14). Cooperation: the human effort ``sigma`` (Eq. 15)
and the agreement ratio ``phi`` (Eq. 16). Readings of the paper's equations:

* Eq. 12 prints ``(y_t - mu_x)``; the text calls ``U`` the divergence between the
  trajectory and the goal position, so it is ``(y_t - mu_y)`` here. ``U`` is a sum over
  the ``Gamma`` steps, in [m] (metre-steps), like the paper's.
* Eq. 14 leaves ``rho_max`` open. Here it is the board's size: half the diagonal of the
  region the ball's centre can reach (a recording's ``board_extent``), 0.32 m on the
  walled board and 0.33 m on the open one. So the 5 % radius is a fixed length per
  board (about 1.6 cm, a little more than the ball's radius) and the ratios of
  different methods are comparable; a trajectory-dependent ``rho_max`` would reward a
  wide trajectory with a wide radius.
* Eq. 15's ``a_h`` is the human's rotation command. Ours is a tilt-rate command in
  [-1, 1] per axis; ``sigma`` sums ``|a_roll| + |a_pitch|`` over the steps. With the
  twin's rate limit (20 deg/s) and sample time (0.05 s) one unit is 1 deg of commanded
  rotation, so ``sigma`` is the human's total commanded rotation in [deg].
* Eq. 16 counts "actions": each axis's command of each step is one action, so
  ``phi = #{(t, axis) : a_h * a_r > 0} / (2 Gamma)``. A zero command agrees with
  nothing, as in the paper's ``a_h * a_r <= 0`` case.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from learning.errors import InvalidParameterError, InvalidTrajectoryError
from learning.evl.grid import as_states

DENSITY_RADIUS_FRACTION = 0.05  # Eq. 14's 5 % of rho_max.
METRIC_NAMES: tuple[str, ...] = ("mu_x", "mu_y", "U", "L", "delta", "sigma", "phi")


def _positions(xy: object) -> np.ndarray:
    return as_states(xy, "ball trajectory")


def _actions(a: object, name: str) -> np.ndarray:
    """Checks a recorded command series: finite floats of shape (N, 2) with N >= 1."""
    array = np.asarray(a, dtype=float)
    finite = bool(np.isfinite(array).all())
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] == 0 or not finite:
        raise InvalidTrajectoryError(
            f"The {name} must be a non-empty (N, 2) series of finite (roll, pitch) rate "
            f"commands; got shape {array.shape}" + ("" if finite else " with NaN or inf") + "."
        )
    return array


def goal_position(xy: np.ndarray) -> tuple[float, float]:
    """Eq. 11: the mean ball position ``(mu_x, mu_y)`` [m] of a trajectory (N, 2) [m]."""
    mu = _positions(xy).mean(axis=0)
    return float(mu[0]), float(mu[1])


def goal_specificity(xy: np.ndarray) -> float:
    """Eq. 12 (with ``mu_y``): the summed distance [m] of the ball from its mean position."""
    p = _positions(xy)
    return float(np.linalg.norm(p - p.mean(axis=0), axis=1).sum())


def trajectory_length(xy: np.ndarray) -> float:
    """Eq. 13: the length [m] of the ball's path, summed over successive steps."""
    p = _positions(xy)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def board_rho_max(board_extent: Sequence[Sequence[float]]) -> float:
    """Eq. 14's ``rho_max`` [m]: half the diagonal of ``[[x_min, x_max], [y_min, y_max]]``."""
    extent = np.asarray(board_extent, dtype=float)
    if extent.shape != (2, 2) or not np.all(np.isfinite(extent)) or np.any(extent[:, 1] <= extent[:, 0]):
        raise InvalidParameterError(
            f"A board extent must be finite [[x_min, x_max], [y_min, y_max]] [m] with "
            f"min < max; got {board_extent!r}."
        )
    return float(0.5 * np.hypot(*(extent[:, 1] - extent[:, 0])))


def density_ratio(xy: np.ndarray, rho_max: float) -> float:
    """Eq. 14: the fraction of steps the ball is within 5 % of ``rho_max`` of its mean.

    Args:
        xy: Ball trajectory (N, 2) [m].
        rho_max: Reference distance [m]; :func:`board_rho_max` of the board.
    """
    if not (np.isfinite(rho_max) and rho_max > 0):
        raise InvalidParameterError(f"rho_max must be finite and > 0 [m]; got {rho_max!r}.")
    p = _positions(xy)
    rho = np.linalg.norm(p - p.mean(axis=0), axis=1)
    return float(np.mean(rho < DENSITY_RADIUS_FRACTION * rho_max))


def human_effort(human_action: np.ndarray) -> float:
    """Eq. 15: ``sum_t |a_roll| + |a_pitch|`` of the human's commands [deg of rotation]."""
    return float(np.abs(_actions(human_action, "human action")).sum())


def agreement(human_action: np.ndarray, robot_action: np.ndarray) -> float:
    """Eq. 16: the fraction of per-axis commands where human and robot push the same way."""
    h = _actions(human_action, "human action")
    r = _actions(robot_action, "robot action")
    if h.shape != r.shape:
        raise InvalidTrajectoryError(
            f"The human and robot actions must cover the same steps; got {h.shape[0]} and "
            f"{r.shape[0]} steps."
        )
    return float(np.mean(h * r > 0))


def episode_metrics(episode: Any, rho_max: float | None = None) -> dict[str, float]:
    """All of Eq. 11-16 for one recorded episode (a :class:`twin.recording.Episode`).

    Args:
        episode: Has ``episode["ball_position"]``, ``["human_action"]``, ``["action"]``
            and ``episode.meta["board_extent"]``.
        rho_max: Eq. 14's reference distance [m]; default :func:`board_rho_max` of the
            recording's ``board_extent``.

    Returns:
        ``{"mu_x", "mu_y", "U", "L", "delta", "sigma", "phi"}``, see :data:`METRIC_NAMES`.
    """
    meta: Mapping[str, Any] = getattr(episode, "meta", {})
    if rho_max is None:
        if "board_extent" not in meta:
            raise InvalidParameterError(
                "The episode has no 'board_extent' meta entry to take rho_max from; pass rho_max [m]."
            )
        rho_max = board_rho_max(meta["board_extent"])
    xy = episode["ball_position"]
    mu_x, mu_y = goal_position(xy)
    return {
        "mu_x": mu_x,
        "mu_y": mu_y,
        "U": goal_specificity(xy),
        "L": trajectory_length(xy),
        "delta": density_ratio(xy, rho_max),
        "sigma": human_effort(episode["human_action"]),
        "phi": agreement(episode["human_action"], episode["action"]),
    }


# The fall rule (docs/experiment.md, declared before the runs): these metrics of an
# episode in which the ball fell are failed, never the sums over the steps that ran
# (those shrink with an early fall, so a fall would score well).
FAILED_IF_FELL: tuple[str, ...] = ("U", "L", "delta", "sigma", "phi")


def with_fall_rule(metrics: Mapping[str, float], fell: bool) -> dict[str, Any]:
    """``metrics`` (of :func:`episode_metrics`) under the fall rule: for a fallen episode
    each of :data:`FAILED_IF_FELL` is None (failed), and the values over the steps that ran
    are kept under ``"ran"`` for the record; the goal position ``mu`` stays."""
    out: dict[str, Any] = dict(metrics)
    if fell:
        out["ran"] = {name: metrics[name] for name in FAILED_IF_FELL}
        out.update({name: None for name in FAILED_IF_FELL})
    return out


def metric_text(row: Mapping[str, Any], name: str = "U", digits: int = 1) -> str:
    """An episode's metric as printed: ``"fell"`` (or ``"ball unseen"``) for one the fall rule
    failed (None), else its value."""
    value = row.get(name)
    if value is None:
        return "ball unseen" if row.get("ball_unseen") else "fell"
    return f"{value:.{digits}f}"


def episode_text(row: Mapping[str, Any]) -> str:
    """An episode's figures as one phrase (``"U 1.2 m, L 0.30 m, ..."``), or ``"fell"`` (or
    ``"ball unseen"``): such an episode has none (the fall rule)."""
    if any(row.get(name) is None for name in FAILED_IF_FELL):
        return metric_text(row)
    return (
        f"U {row['U']:.1f} m, L {row['L']:.2f} m, delta {row['delta']:.2f}, "
        f"sigma {row['sigma']:.1f}, phi {row['phi']:.2f}"
    )


def goal_jump(iterations: Sequence[Mapping[str, Any]]) -> float:
    """The goal's mean jump [m] between successive training episodes of a session: the
    distance between their goal positions (Eq. 11), averaged; NaN for one episode."""
    mu = np.array([[row["mu_x"], row["mu_y"]] for row in iterations], dtype=float)
    if len(mu) < 2:
        return float("nan")
    return float(np.linalg.norm(np.diff(mu, axis=0), axis=1).mean())


def gap_closed(u: Sequence[float | None], u_fixed: float, u_oracle: float) -> float:
    """A method's share of the gap between the bounds it closed in U (Eq. 12):
    ``(U_fixed - U) / (U_fixed - U_oracle)`` with ``U`` the mean of ``u`` (its subjects'
    validations), a failed one (None: the ball fell) counted as ``u_fixed``, Fixed's mean,
    so a fall closes nothing. 1: as good as the oracle; 0: as Fixed; NaN without a gap."""
    values = np.array([u_fixed if v is None else v for v in u], dtype=float)
    gap = u_fixed - u_oracle
    if values.size == 0 or not (np.isfinite(gap) and gap > 0):
        return float("nan")
    return float((u_fixed - values.mean()) / gap)
