"""Exceptions of the Kinova SDK backend; all derive from :class:`~robots.mico.errors.MicoError`."""

from __future__ import annotations

from robots.mico.errors import FeedbackTimeout, MicoError
from robots.mico.kinova.types import LINK_ERRORS, error_name


class KinovaSdkMissing(MicoError, OSError):
    """Kinova's USB command layer cannot be loaded; the message says where to get it."""


class KinovaCallFailed(MicoError, ConnectionError):
    """A call of Kinova's SDK returned an error code.

    Attributes:
        function: The SDK function, e.g. ``"SendBasicTrajectory"``.
        code: Its return code.
        link_lost: The code says the USB link to the arm is gone.
    """

    def __init__(self, function: str, code: int, consequence: str = "") -> None:
        self.function = function
        self.code = code
        self.link_lost = code in LINK_ERRORS
        cause = (
            "the USB link to the arm is gone (check the cable, the arm's power and that no "
            "other program holds it)" if self.link_lost else "the arm's SDK refused the call"
        )
        super().__init__(f"Kinova's {function} returned {error_name(code)}: {cause}{consequence}.")

    def stopped(self) -> "KinovaCallFailed":
        """The same failure, saying that the arm was stopped."""
        return KinovaCallFailed(self.function, self.code, "; the arm was stopped")


class KinovaDeviceNotFound(MicoError, ConnectionError):
    """No MICO on USB, or none with the serial number asked for; the message lists those found."""


class TrajectoryBacklog(MicoError, RuntimeError):
    """The base's trajectory FIFO holds more points than it should: points come faster than
    the base's 100 Hz takes them, and every command would arrive late; the arm was stopped."""


class KinovaCallHung(FeedbackTimeout):
    """A call of Kinova's SDK has not returned within its limit: the USB link or the
    library hangs; the stream was stopped (the base stops the arm once its points run out).

    Attributes:
        function: The SDK function that hangs.
    """

    def __init__(self, message: str, function: str = "") -> None:
        self.function = function
        super().__init__(message)
