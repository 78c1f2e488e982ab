"""Finds the MICO grip pose :data:`twin.scene.Q_GRIP` with mink.

The grip pose puts the tool frame (``attachment_site``) in front of the base with the
approach axis (tool z) along world +y and the fingers' spread axis (tool x) vertical, as
when clamping the edge of a level board. Run: ``python scripts/find_grip_pose.py``.
"""

from __future__ import annotations

import argparse

import mink
import mujoco
import numpy as np

from robots.mico import HOME, JOINT_NAMES, MICO_XML, VELOCITY_LIMIT

R_WORLD_TOOL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def solve(p_world_tool: np.ndarray, q_start: np.ndarray, iters: int = 2000, dt: float = 0.01):
    model = mujoco.MjModel.from_xml_path(str(MICO_XML))
    configuration = mink.Configuration(model, q_start.copy())
    task = mink.FrameTask("attachment_site", "site", position_cost=1.0, orientation_cost=1.0)
    task.set_target(
        mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R_WORLD_TOOL), p_world_tool)
    )
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(q_start)
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, dict(zip(JOINT_NAMES, VELOCITY_LIMIT * 20)))]
    for _ in range(iters):
        v = mink.solve_ik(configuration, [task, posture], dt, "daqp", damping=1e-4, limits=limits)
        configuration.integrate_inplace(v, dt)
    err = task.compute_error(configuration)
    jac = configuration.get_frame_jacobian("attachment_site", "site")
    sv = np.linalg.svd(jac, compute_uv=False)
    return configuration.q.copy(), np.linalg.norm(err[:3]), np.linalg.norm(err[3:]), sv.min()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--y", type=float, default=0.50, help="tool distance in front of the base [m]")
    parser.add_argument("--z", type=float, default=0.30, help="tool height above the mounting face [m]")
    args = parser.parse_args()
    # Start from Kinova's home turned about joint 1 so the tool faces +y (home faces -44 deg).
    q_start = HOME.copy()
    q_start[0] -= np.deg2rad(133.6)
    q, ep, eo, smin = solve(np.array([0.0, args.y, args.z]), q_start, iters=4000)
    print("Q_GRIP =", np.array2string(q, precision=8, separator=", "))
    print(f"position error {ep * 1e3:.3f} mm, orientation error {np.rad2deg(eo):.4f} deg, "
          f"smallest Jacobian singular value {smin:.3f}")


if __name__ == "__main__":
    main()
