"""Step observers: things that watch a running episode (viewers, recorders, probes).

The run loop calls an observer after reset and after each control step. An observer must
return quickly (a viewer hands the pose off to its own thread) and must never raise for a
transient problem such as a viewer that went away.
"""

from __future__ import annotations

from typing import Protocol

from dm_control import mujoco as dm_mujoco


class StepObserver(Protocol):
    """Watches an episode; all three calls are made from the control loop's thread."""

    def on_reset(self, physics: dm_mujoco.Physics) -> None: ...

    def on_step(self, physics: dm_mujoco.Physics) -> None: ...

    def close(self) -> None: ...
