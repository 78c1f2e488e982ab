"""Robot policies the run loop can drive without learning: level-holding and random.

A policy maps the task's observation to the robot's (roll, pitch) rate command in [-1, 1].
Learned policies (issue 5) plug in through the same callable form.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from twin.errors import UnknownNameError

Policy = Callable[[Mapping[str, np.ndarray]], np.ndarray]


def level_command(observation: Mapping[str, np.ndarray], gain: float = 5.0) -> np.ndarray:
    """Rate command that brings the board's measured angles back to level [1/rad gain]."""
    return np.clip(-gain * np.asarray(observation["board_angles"], dtype=float), -1.0, 1.0)


def random_policy(seed: int | None = None) -> Policy:
    """Uniform random rate commands in [-1, 1], independent each step."""
    rng = np.random.default_rng(seed)

    def act(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, size=2)

    return act


POLICIES: dict[str, Callable[[int | None], Policy]] = {
    "level": lambda seed: level_command,
    "random": lambda seed: random_policy(seed),
}


def make_policy(name: str, seed: int | None = None) -> Policy:
    """A robot policy by name; see :data:`POLICIES`."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise UnknownNameError("robot policy", name, POLICIES) from None
    return factory(seed)
