"""Exceptions raised by the learning package (SMBI, guidance features, EVL reward).

Every error of the package derives from :class:`LearningError` (and so from the project's
root, :class:`robots.errors.ProjectError`); each message says what was wrong and what is
valid. ``twin`` commands print it as one line and exit with code 2.
"""

from __future__ import annotations

from robots.errors import ProjectError
from robots.errors import ParameterError, UnknownNameError  # noqa: F401 (re-exported: shared)


class LearningError(ProjectError):
    """Base class for errors raised by the learning package."""


class InvalidGridError(LearningError, ValueError):
    """A state grid whose shape or ranges cannot span a state space."""


class InvalidTrajectoryError(LearningError, ValueError):
    """A trajectory that is empty, not of shape (N, 2), or holds NaN or inf."""


class InvalidParameterError(LearningError, ParameterError):
    """A model parameter outside its valid range; the message names the range."""


class PartnerFitError(LearningError, ValueError):
    """Series too short or malformed to fit a partner model; the message says the minimum."""


class ConvergenceError(LearningError, RuntimeError):
    """An iterative solve (Newton or conjugate gradients) that did not converge."""


class StudyFolderError(LearningError, ValueError):
    """An experiment folder that holds something else than an earlier run of the same study."""


class StudyEngineError(LearningError, RuntimeError):
    """The engine that runs a study's sessions (process pool or Ray) could not run them."""


class BallUnseenError(LearningError, RuntimeError):
    """Episodes in a row on the arm in which the camera measured the ball in no step."""
