"""The grip force a partner's push makes against the robot, with arbitration off and on.

Figures of ``twin bench`` (the part ``grip``), each the 95th percentile [N] over the steps of
the magnitude of the robot's grip force on the board (:meth:`twin.task.BoardPhysics.grip_force`,
the squeeze a disagreement turns into), on the open board with the pretrained ``fixed``
holder leading:

* ``grip_force_p95_n``: a person over UDP (loopback, the real-time loop of ``twin teleop``)
  sending :func:`push_profile`, a push against the robot's goal: toward +roll and -pitch at
  0.6 of the full rate for 3 s, then no command for 2 s, again and again, for 8 s. The
  robot holds the ball at the board's middle; the person's edge tilts on to its largest tilt
  each push, as a person who wants the ball elsewhere pushes and holds.
* ``grip_force_p95_n_subject``: simulated subject 0 (seed 0), one 800-step episode, unpaced.

Each with ``_arbitration`` appended: the same with the robot's command blended with the
follower (:class:`control.arbitration.Arbiter`) at confidence 1, the robot fully sure of
its goal, so only the partner's push takes its authority: the case that decides
whether a sure robot still fights a person.
"""

from __future__ import annotations

import threading
from typing import Mapping

import numpy as np

from control.arbitration import Arbiter, ArbitrationParameters
from twin.policies import Policy

PUSH_COMMAND = (0.6, -0.6)  # [1] of the full rate, (roll, pitch)
PUSH_SECONDS, REST_SECONDS = 3.0, 2.0  # [s]
PUSH_RUN_SECONDS = 8.0  # [s] of wall clock of the UDP run


def push_profile(t: float) -> tuple[float, float]:
    """The pushing person's command (roll, pitch) [1] at ``t`` [s] since its first."""
    return PUSH_COMMAND if t % (PUSH_SECONDS + REST_SECONDS) < PUSH_SECONDS else (0.0, 0.0)


class GripForces:
    """A step observer that keeps the grip force's magnitude [N] of every step."""

    def __init__(self) -> None:
        self.forces: list[float] = []

    def on_reset(self, physics) -> None:
        self.forces.clear()

    def on_step(self, physics) -> None:
        self.forces.append(float(np.linalg.norm(physics.grip_force())))

    def close(self) -> None:
        pass

    def p95(self) -> float:
        return float(np.percentile(self.forces, 95))


def robot_policy(
    env, arbitration: bool, parameters: ArbitrationParameters = ArbitrationParameters()
) -> Policy:
    """The pretrained ``fixed`` holder of ``env``'s board, blended with the follower at
    confidence 1 (with ``parameters``) if ``arbitration``."""
    from learning.study.config import pretrained_policy_path
    from twin.policies import load_sb3_policy

    leader = load_sb3_policy(pretrained_policy_path("open"))
    if not arbitration:
        return leader
    arbiter, dt = Arbiter(1.0, parameters), env.control_timestep()

    def act(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return arbiter.command(leader(observation), env.physics.grip_torque(), dt)

    return act


def pushing_person_p95(arbitration: bool, seconds: float = PUSH_RUN_SECONDS) -> float:
    """``grip_force_p95_n`` [N] (``arbitration``: its ``_arbitration`` twin)."""
    import twin
    from control.board import CONTROL_TIMESTEP
    from control.teleop.udp import UdpHuman
    from twin.bench.teleop import send_commands
    from twin.realtime.teleop import episode_steps, run_teleop

    human = UdpHuman(0, host="127.0.0.1")
    stop = threading.Event()
    sender = threading.Thread(target=send_commands, args=(human.address, 50.0, stop, push_profile), daemon=True)
    forces = GripForces()
    try:
        env = twin.load("open", seed=0, human=human, steps=episode_steps(seconds, CONTROL_TIMESTEP))
        sender.start()
        run_teleop(env, robot_policy(env, arbitration), status=None, observers=[forces])
    finally:
        stop.set()
        if sender.is_alive():
            sender.join()
        human.close()
    return forces.p95()


def subject_p95(
    arbitration: bool, steps: int = 800, parameters: ArbitrationParameters = ArbitrationParameters()
) -> float:
    """``grip_force_p95_n_subject`` [N] (``arbitration``: its ``_arbitration`` twin)."""
    import twin
    from twin.humans import make_subject
    from twin.run import run_episode

    env = twin.load("open", seed=0, human=make_subject(0, "open", 0), steps=steps)
    forces = GripForces()
    run_episode(env, robot_policy(env, arbitration, parameters), observers=[forces])
    return forces.p95()


def bench_grip() -> dict[str, float]:
    """The four grip-force figures [N] (see the module's docstring)."""
    figures: dict[str, float] = {}
    for arbitration, suffix in ((False, ""), (True, "_arbitration")):
        figures[f"grip_force_p95_n{suffix}"] = pushing_person_p95(arbitration)
        figures[f"grip_force_p95_n_subject{suffix}"] = subject_p95(arbitration)
    return figures
