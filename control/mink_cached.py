"""mink's posture task and joint limits with their constant parts computed once.

The twin runs one mink QP per 50 ms control step, and a profile of the loop (docs/speed.md,
"Loop overhead") showed mink rebuilding the same matrices every step: the
posture task's identity Jacobian, the velocity limit's ``G`` and ``h`` (constant for a fixed
``dt``) and the configuration limit's ``G`` (only its ``h`` depends on ``q``). These
subclasses return the same numbers as mink's classes, bit for bit (the same operations on
the same inputs, only not repeated), through mink's own extension points
(:class:`mink.Task` and :class:`mink.Limit` methods).
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint

from control.errors import IKError


class PostureTask(mink.PostureTask):
    """:class:`mink.PostureTask` whose Jacobian (the identity) and cost-weighted Jacobian
    are built once (read-only; :meth:`set_cost` rebuilds them)."""

    _jacobian: np.ndarray | None = None
    _weighted_jacobian: np.ndarray | None = None

    def set_cost(self, cost) -> None:
        super().set_cost(cost)
        self._weighted_jacobian = None

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        if self._jacobian is None:
            self._jacobian = super().compute_jacobian(configuration)
            self._jacobian.setflags(write=False)
        return self._jacobian

    def compute_qp_residual(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's ``Task._weighted_residual``, with the weighted Jacobian kept between calls."""
        error = self.compute_error(configuration)
        if self._weighted_jacobian is None:
            self._weighted_jacobian = self.cost[:, None] * self.compute_jacobian(configuration)
            self._weighted_jacobian.setflags(write=False)
        weighted_error = self.cost * (-self.gain * error)
        return self._weighted_jacobian, weighted_error, self.lm_damping * float(weighted_error @ weighted_error)


class VelocityLimit(mink.VelocityLimit):
    """:class:`mink.VelocityLimit` whose constraint (constant for one ``dt`` [s]) is built once."""

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        cached = getattr(self, "_cached", None)
        if cached is None or cached[0] != dt:
            constraint = super().compute_qp_inequalities(configuration, dt)
            for array in constraint:
                if array is not None:
                    array.setflags(write=False)
            cached = self._cached = (dt, constraint)
        return cached[1]


class ConfigurationLimit(mink.ConfigurationLimit):
    """:class:`mink.ConfigurationLimit` with ``G`` stacked once (the same array every call).

    ``h`` is mink's: ``gain * (q_max - q)`` over ``gain * (q - q_min)`` on the limited
    degrees of freedom, by ``mj_differentiatePos``. Only for models whose limited joints
    are hinges or slides (a limited ball joint's rows depend on ``q``).

    Raises:
        IKError: If the model has no limited joint or a limited ball joint.
    """

    def __init__(self, model: mujoco.MjModel, gain: float = 0.95, min_distance_from_limits: float = 0.0):
        super().__init__(model, gain=gain, min_distance_from_limits=min_distance_from_limits)
        if self.projection_matrix is None or len(self._ball_qposadr) > 0:
            raise IKError(
                "The cached ConfigurationLimit needs limited hinge or slide joints and no limited "
                "ball joint; use mink.ConfigurationLimit for this model."
            )
        self._G = np.vstack([self.projection_matrix, -self.projection_matrix])
        self._G.setflags(write=False)
        self._delta_max = np.empty(model.nv)
        self._delta_min = np.empty(model.nv)
        # The limited degrees of freedom as a slice where they are contiguous (a view, not a
        # copy, of the same numbers).
        first, last = int(self.indices[0]), int(self.indices[-1])
        contiguous = np.array_equal(self.indices, np.arange(first, last + 1))
        self._limited = slice(first, last + 1) if contiguous else self.indices

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        q = configuration.data.qpos
        mujoco.mj_differentiatePos(self.model, self._delta_max, 1.0, q, self.upper)
        mujoco.mj_differentiatePos(self.model, self._delta_min, 1.0, self.lower, q)
        n = len(self.indices)
        h = np.empty(2 * n)
        np.multiply(self.gain, self._delta_max[self._limited], out=h[:n])
        np.multiply(self.gain, self._delta_min[self._limited], out=h[n:])
        return Constraint(G=self._G, h=h)
