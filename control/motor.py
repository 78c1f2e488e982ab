"""Pieces of a person's sensorimotor loop: a reaction delay and motor noise."""

from __future__ import annotations

import collections
from typing import Generic, TypeVar

import numpy as np

from control.errors import ParameterError

T = TypeVar("T")


class DelayLine(Generic[T]):
    """What a person perceives: the inputs of a few control steps ago.

    Args:
        longest: The longest lag that :meth:`read` is asked for [control steps].
    """

    def __init__(self, longest: int) -> None:
        if not (isinstance(longest, (int, np.integer)) and longest >= 0):
            raise ParameterError(f"longest must be an integer >= 0 [steps], got {longest!r}.")
        self._items: collections.deque[T] = collections.deque(maxlen=int(longest) + 1)

    def clear(self) -> None:
        self._items.clear()

    def push(self, item: T) -> None:
        self._items.append(item)

    def read(self, lag: int) -> T:
        """The item pushed ``lag`` steps before the latest one; the oldest one while the
        line is still filling (a person at rest sees the start until the first reaction)."""
        if not self._items:
            raise ParameterError("The delay line is empty; push an item first.")
        if not 0 <= lag < self._items.maxlen:
            raise ParameterError(f"lag must be in [0, {self._items.maxlen - 1}] [steps], got {lag}.")
        return self._items[max(len(self._items) - 1 - lag, 0)]


class MotorNoise:
    """Ornstein-Uhlenbeck noise added to a command: smooth, zero-mean, bounded spread.

    ``n <- n - n dt / tau + std sqrt(2 dt / tau) xi`` with ``xi`` standard normal, so the
    stationary standard deviation is ``std``.

    Args:
        std: Stationary standard deviation per axis [command units].
        tau: Correlation time [s].
        dt: Step [s].
        size: Number of axes.
    """

    def __init__(self, std: float, tau: float, dt: float, size: int = 2) -> None:
        if not (std >= 0 and tau > 0 and dt > 0):
            raise ParameterError(f"Need std >= 0, tau > 0 [s], dt > 0 [s]; got {std}, {tau}, {dt}.")
        self.std = float(std)
        self._decay = dt / tau
        self._kick = std * np.sqrt(2.0 * dt / tau)
        self.value = np.zeros(size)

    def reset(self, random: np.random.Generator) -> None:
        self.value = random.normal(0.0, self.std, size=self.value.shape)

    def step(self, random: np.random.Generator) -> np.ndarray:
        self.value = (1.0 - self._decay) * self.value + self._kick * random.normal(size=self.value.shape)
        return self.value
