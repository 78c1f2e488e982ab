"""The human side of the board: one interface for simulated and live humans.

A human holds the board's human pivot. Each control step the run loop calls
:meth:`Human.act` with the task's observation and gets the human's command: a
(roll, pitch) rate in [-1, 1]^2, the same normalised form as the robot's action (the
task maps both to the same documented tilt-rate limit). A human may end the cooperation
by setting :attr:`Human.wants_to_stop`, which the run loop reads after each step; a
person in a live session may also end an episode without ending the cooperation
(:attr:`Human.interruption`: a pause, a re-record), which its recording says.
"""

from __future__ import annotations

import abc
from typing import Callable, Mapping

import numpy as np

from control.board import CONTROL_TIMESTEP
from control.errors import ParameterError

Observation = Mapping[str, np.ndarray]
# How a person may end an episode short of the task's end without saying "done".
INTERRUPTIONS: tuple[str, ...] = ("paused", "re-record")


class Human(abc.ABC):
    """A partner holding the human's edge of the board."""

    def reset(self, random: np.random.Generator) -> None:
        """Called at the start of each episode; does nothing by default."""

    @abc.abstractmethod
    def act(self, observation: Observation) -> np.ndarray:
        """Returns the (roll, pitch) rate command in [-1, 1] for this observation."""

    @property
    def wants_to_stop(self) -> bool:
        """True once the human ends the cooperation (the paper's subjects could)."""
        return False

    @property
    def interruption(self) -> str | None:
        """Why the human ends the episode without the task being done, or None: one of
        :data:`INTERRUPTIONS` ("paused": the session pauses; "re-record": the episode is
        played again). Its recording then has ``stopped`` false."""
        return None

    @property
    def intended_goal(self) -> np.ndarray | None:
        """Where the human currently means the ball to go, (x, y) [m] in the board frame.

        A simulated human knows it; a live person does not say, so None by default.
        """
        return None

    def close(self) -> None:
        """Releases devices or sockets; does nothing by default."""


class LevelHuman(Human):
    """Holds the board level: pushes its own tilt target back toward zero.

    Args:
        gain: Proportional gain from the board angle [rad] to the rate command [1/rad].
    """

    def __init__(self, gain: float = 5.0) -> None:
        if not gain >= 0:
            raise ParameterError(f"gain must be >= 0, got {gain}.")
        self.gain = gain

    def act(self, observation: Observation) -> np.ndarray:
        angles = np.asarray(observation["board_angles"], dtype=float)
        return (-self.gain * angles).clip(-1.0, 1.0)


class ScriptedHuman(Human):
    """Plays back a command as a function of time [s]; for tests and demos.

    Args:
        command: Maps the elapsed time [s] to a (roll, pitch) rate command in [-1, 1].
        control_timestep: Time between two calls of :meth:`act` [s].
    """

    def __init__(
        self, command: Callable[[float], np.ndarray], control_timestep: float = CONTROL_TIMESTEP
    ) -> None:
        self.command = command
        self.control_timestep = control_timestep
        self._t = 0.0

    def reset(self, random: np.random.Generator) -> None:
        self._t = 0.0

    def act(self, observation: Observation) -> np.ndarray:
        a = np.clip(np.asarray(self.command(self._t), dtype=float), -1.0, 1.0)
        self._t += self.control_timestep
        return a
