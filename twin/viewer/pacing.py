"""``RealtimePacer``: holds a run to a chosen speed so a person can watch it."""

from __future__ import annotations

import time

from dm_control import mujoco as dm_mujoco

from twin.viewer.errors import ViewerError


class RealtimePacer:
    """Sleeps after each step until wall-clock time catches up; a StepObserver.

    Headless, the loop runs tens of times faster than real time; a viewer (or a person
    at the human's edge) needs it at real time. The pace is kept from the episode's
    start, so a slow step is made up by the following ones rather than lost.

    Args:
        speed: Simulated seconds per wall-clock second (1: real time).
    """

    def __init__(self, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ViewerError(f"speed must be > 0 (simulated s per wall s), got {speed!r}.")
        self.speed = float(speed)
        self._wall0 = self._sim0 = 0.0

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        self._wall0 = time.monotonic()
        self._sim0 = physics.data.ptr.time

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        ahead = (physics.data.ptr.time - self._sim0) / self.speed - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    def close(self) -> None:
        pass
