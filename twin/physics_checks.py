"""Measurements of the twin's physics that tests assert and docs/model.md quotes.

``python scripts/physics_facts.py`` prints them.
"""

from __future__ import annotations

import mujoco
import numpy as np

from control.human import ScriptedHuman
from twin.env import load
from twin.policies import ramp_to

G = 9.81  # [m/s^2]


def held_at(board: str, angles_rad: np.ndarray, steps: int):
    """An environment whose two holders both ramp to ``angles_rad`` and hold; run ``steps``.

    Returns the environment and the robot's command function (by step index), so a caller
    can keep stepping with the same hold.
    """
    command = ramp_to(angles_rad)
    env = load(board, seed=0, human=ScriptedHuman(lambda t: command(int(round(t / 0.05)))))
    env.reset()
    for k in range(steps):
        env.step(command(k))
    return env, command


def rolling_acceleration(tilt_deg: float) -> tuple[float, float]:
    """The ball's acceleration down a walled board held at ``tilt_deg`` (pitch) [m/s^2],
    and (5/7) g sin(theta) at the measured tilt, for a ball released at rest."""
    env, command = held_at("walled", np.deg2rad([0.0, -tilt_deg]), 30)
    physics = env.physics
    m, d = physics.model.ptr, physics.data.ptr
    p_wb, R_wb = physics.board_pose()
    qadr, vadr = m.jnt_qposadr[m.joint("ball").id], m.jnt_dofadr[m.joint("ball").id]
    d.qpos[qadr : qadr + 3] = p_wb + R_wb @ np.array([0.2, 0.0, env.task.info.ball_radius + 1e-4])
    d.qvel[vadr : vadr + 6] = 0.0
    mujoco.mj_forward(m, d)
    t, x, theta = [], [], []
    for k in range(30, 44):  # 0.7 s
        ts = env.step(command(k))
        t.append(d.time)
        x.append(ts.observation["ball_position"][0])
        theta.append(abs(ts.observation["board_angles"][1]))
    t = np.array(t) - t[0]
    accel = -2.0 * np.polyfit(t[2:], np.array(x)[2:], 2)[0]
    return float(accel), float(5.0 / 7.0 * G * np.sin(np.mean(theta)))


def tilt_after_one_second(board: str, angles_deg: tuple[float, float]) -> np.ndarray:
    """Measured board angles [deg] 1 s after both holders command ``angles_deg``."""
    env, _ = held_at(board, np.deg2rad(angles_deg), 20)
    return np.rad2deg(env.physics.board_angles())
