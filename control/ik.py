"""Differential IK from a desired tool pose to MICO joint targets, with mink.

One control step runs one mink QP: a :class:`mink.FrameTask` on the arm's
``attachment_site``, a :class:`mink.PostureTask` that keeps the arm near its grip pose (and
resolves the redundancy of the wrist), :class:`mink.ConfigurationLimit` and
:class:`mink.VelocityLimit` with the MICO's joint speed limits (the last three as the
subclasses of :mod:`control.mink_cached`, which keep their constant parts), solved by daqp.
mink computes every task residual and limit; :meth:`GripIK._qp` stacks them into the QP as
:func:`mink.build_ik` does (``tests/test_mink_cached.py`` holds it to build_ik's numbers), and
daqp solves it directly: :func:`mink.solve_ik` goes through qpsolvers, whose dense
re-packing of this 6-variable problem costs about half again the stacked QP's whole step, far
more than the 10 us a step that would have bought mink's own call; both give the same joint
step to the last bits (``scripts/ik_solve_ik_cost.py``; the figures in docs/speed.md). The IK integrates its own commanded configuration (not
the measured one), as a position-controlled arm does, so gravity sag of the real or
simulated joints does not feed back into the command; that configuration never leaves the
joint ranges, because ConfigurationLimit holds every step.
"""

from __future__ import annotations

import daqp
import mink
import mujoco
import numpy as np

from control import mink_cached
from control.board import CONTROL_TIMESTEP
from control.errors import IKError
from robots.finite import all_finite
from robots.mico import JOINT_NAMES, MICO_XML, VELOCITY_LIMIT

TOOL_SITE = "attachment_site"


class GripIK:
    """Turns a desired ``attachment_site`` pose into joint targets, one step at a time.

    Args:
        q_posture: Joint configuration the posture task pulls toward [rad], shape (6,).
        dt: Control timestep [s].
        position_cost: FrameTask position cost [1/m].
        orientation_cost: FrameTask orientation cost [1/rad].
        posture_cost: PostureTask cost [1/rad].
        damping: Levenberg-Marquardt damping of the QP.
        velocity_limit: Joint speed limits [rad/s], shape (6,).
    """

    def __init__(
        self,
        q_posture: np.ndarray,
        dt: float = CONTROL_TIMESTEP,
        position_cost: float = 1.0,
        orientation_cost: float = 0.5,
        posture_cost: float = 1e-3,
        damping: float = 1e-4,
        velocity_limit: np.ndarray = VELOCITY_LIMIT,
    ) -> None:
        if not dt > 0:
            raise IKError(f"dt must be > 0 [s], got {dt}.")
        q_posture = np.asarray(q_posture, dtype=float)
        if q_posture.shape != (6,) or not np.all(np.isfinite(q_posture)):
            raise IKError(f"q_posture must be 6 finite angles [rad], got {q_posture}.")
        self.model = mujoco.MjModel.from_xml_path(str(MICO_XML))
        self.dt = dt
        self.damping = damping
        self.configuration = mink.Configuration(self.model, q_posture.copy())
        self.frame_task = mink.FrameTask(
            frame_name=TOOL_SITE,
            frame_type="site",
            position_cost=position_cost,
            orientation_cost=orientation_cost,
            lm_damping=1.0,
        )
        self.posture_task = mink_cached.PostureTask(self.model, cost=posture_cost)
        self.posture_task.set_target(q_posture)
        self.frame_task.set_target(mink.SE3.identity())  # the task's own pose, set in place by step
        self.tasks = [self.frame_task, self.posture_task]
        self.limits = [
            mink_cached.ConfigurationLimit(self.model),
            mink_cached.VelocityLimit(self.model, dict(zip(JOINT_NAMES, velocity_limit))),
        ]
        # The QP's buffers: W and e stack the tasks' weighted residuals (one row per task
        # coordinate), G the limits' constant rows, h their bounds.
        nv = self.model.nv
        rows = sum(len(task.cost) for task in self.tasks)
        self._W, self._e = np.empty((rows, nv)), np.empty(rows)
        self._G_parts = [limit.compute_qp_inequalities(self.configuration, dt).G for limit in self.limits]
        self._G = np.vstack(self._G_parts)
        self._h = np.empty(len(self._G))
        self._diagonal = slice(None, None, nv + 1)  # H's diagonal in H.reshape(-1)

    def _qp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The IK's QP ``(H, c, G, h)`` at the commanded configuration, as mink builds it.

        The stacking of mink 1.3's :func:`mink.build_ik` (``_compute_qp_objective``,
        ``_compute_qp_inequalities``), operation for operation, so the numbers are the same
        to the bit; only into buffers allocated once, with the limits' constant ``G``
        stacked once, and without the :class:`qpsolvers.Problem` that daqp does not need.
        mink offers no way to keep constant QP parts between calls, and this stacking was a
        sixth of the IK step (docs/speed.md, "Loop overhead").
        """
        configuration, W, e = self.configuration, self._W, self._e
        row, mu_total = 0, 0.0
        for task in self.tasks:
            weighted_jacobian, weighted_error, mu = task.compute_qp_residual(configuration)
            end = row + len(weighted_error)
            W[row:end] = weighted_jacobian
            e[row:end] = weighted_error
            mu_total += mu
            row = end
        H = W.T @ W
        c = -(e @ W)
        H.reshape(-1)[self._diagonal] += self.damping + mu_total  # mink's H.flat[::nv + 1]
        h, row = self._h, 0
        for limit, G in zip(self.limits, self._G_parts):
            constraint = limit.compute_qp_inequalities(configuration, self.dt)
            if constraint.G is not G:
                raise IKError(f"{type(limit).__name__}'s G changed; GripIK's limits must keep G constant.")
            end = row + len(constraint.h)
            h[row:end] = constraint.h
            row = end
        return H, c, self._G, h

    @property
    def q(self) -> np.ndarray:
        """The commanded joint configuration [rad]."""
        return self.configuration.q.copy()

    def reset(self, q: np.ndarray) -> None:
        """Restarts the command from joint configuration ``q`` [rad]."""
        self.configuration.update(np.asarray(q, dtype=float).copy())

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``attachment_site`` pose (position [m], rotation) at the commanded configuration."""
        T = self.configuration.get_transform_frame_to_world(TOOL_SITE, "site")
        return T.translation(), T.rotation().as_matrix()

    def step(self, p_world_tool: np.ndarray, R_world_tool: np.ndarray) -> np.ndarray:
        """One IK step toward a tool pose; returns the next joint targets [rad]."""
        if not (all_finite(p_world_tool) and all_finite(R_world_tool)):
            raise IKError(f"The tool target must be finite, got position {p_world_tool}.")
        # set_target(SE3.from_rotation_and_translation(SO3.from_matrix(R), p)), written into
        # the task's own target pose (set_target copies into it): the same mju_mat2Quat, the
        # same numbers, without three intermediate objects.
        target = self.frame_task.transform_target_to_world.wxyz_xyz
        mujoco.mju_mat2Quat(target[:4], R_world_tool.ravel())
        target[4:] = p_world_tool
        dq, _, exitflag, _ = daqp.solve(*self._qp())
        if exitflag <= 0:
            raise IKError(
                f"mink's QP has no solution for the tool target (daqp exit flag {exitflag}): "
                "the limits cannot all hold from the current configuration."
            )
        self.configuration.integrate_inplace(dq / self.dt, self.dt)
        return self.configuration.q  # a copy
