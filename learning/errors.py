"""Exceptions raised by the learning package (SMBI, guidance features, EVL reward).

Every error of the package derives from :class:`LearningError`; each message says what
was wrong and what is valid. ``twin`` commands print a :class:`LearningError` as one
line and exit with code 2.
"""

from __future__ import annotations

from typing import Iterable


class LearningError(Exception):
    """Base class for errors raised by the learning package."""


class InvalidGridError(LearningError, ValueError):
    """A state grid whose shape or ranges cannot span a state space."""


class InvalidTrajectoryError(LearningError, ValueError):
    """A trajectory that is empty, not of shape (N, 2), or holds NaN or inf."""


class InvalidParameterError(LearningError, ValueError):
    """A model parameter outside its valid range; the message names the range."""


class UnknownMethodError(LearningError, ValueError):
    """A reward method that is not one of the known ones."""

    def __init__(self, method: object, valid: Iterable[str]) -> None:
        self.method = method
        self.valid = tuple(valid)
        super().__init__(
            f"Unknown reward method {method!r}. Valid methods: {', '.join(self.valid)}."
        )


class ConvergenceError(LearningError, RuntimeError):
    """An iterative solve (Newton or conjugate gradients) that did not converge."""
