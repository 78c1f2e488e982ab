"""The robot's command blended with a compliant follower by its authority (arbitration).

:class:`ArbitratedEnv` wraps a :class:`twin.BoardEnv`: the policy's action is the leader's
command, and the task receives :func:`control.arbitration.blend` of it with the follower's
admittance to the grip torque the physics measured at the last step. The authority is the
learner's confidence (:mod:`learning.agent.authority`, set after each update) less what the
partner's push takes. The recordings hold the blended command (what the robot did).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from control.arbitration import Arbiter, ArbitrationParameters
from learning.errors import InvalidParameterError
from twin.gym_env import BoardEnv


class ArbitratedEnv(gym.ActionWrapper):
    """Blends the policy's rate command with the follower's by the robot's authority.

    Args:
        env: A :class:`twin.BoardEnv` (possibly wrapped) whose physics measures the grip.
        confidence: The learner's confidence in [0, 1] (0: the robot follows).
        parameters: The follower's and the push's.

    Raises:
        InvalidParameterError: ``env`` is not the twin's (the arm's mirror measures no grip).
    """

    def __init__(
        self, env: gym.Env, confidence: float = 0.0, parameters: ArbitrationParameters = ArbitrationParameters()
    ) -> None:
        if not isinstance(env.unwrapped, BoardEnv):
            raise InvalidParameterError(
                f"Arbitration yields to the grip torque the twin's physics measures; "
                f"{type(env.unwrapped).__name__} measures none (on the arm use --arbitration off)."
            )
        super().__init__(env)
        self.arbiter = Arbiter(confidence, parameters)

    @property
    def confidence(self) -> float:
        return self.arbiter.confidence

    @property
    def parameters(self) -> ArbitrationParameters:
        return self.arbiter.parameters

    @property
    def authority(self) -> float:
        """The robot's authority in [0, 1] at the last step."""
        return self.arbiter.authority

    def set_confidence(self, confidence: float) -> None:
        """The learner's confidence in [0, 1] from the next step on."""
        self.arbiter.set_confidence(confidence)

    def reset(self, **kwargs):
        self.arbiter.reset()
        return self.env.reset(**kwargs)

    def action(self, action: np.ndarray) -> np.ndarray:
        base = self.env.unwrapped
        return self.arbiter.command(action, base.physics.grip_torque(), base.task.control_timestep)
