"""``ArmBoardEnv``: the board task as a gymnasium environment on the arm over CAN.

It has :class:`twin.BoardEnv`'s face (the same flat observation, the same action, ``env``,
``task`` and ``physics`` of the mirror twin), so a session (:mod:`learning.study.session`)
and PPO drive the arm as they drive the twin. Each step sends the action through the
twin's IK to the arm, waits for the next control period and measures
(:func:`~twin.hardware.episode.act`, :func:`~twin.hardware.episode.measure`); the
observation is the mirror's, and each recorded row adds what the arm measured beside it
(:data:`~twin.hardware.episode.HARDWARE_SERIES`: the gaps, torques and currents).

Between episodes the arm is not commanded: it holds its last targets, which were checked
and clipped when sent, by the arm's own command watchdog, and the CAN I/O process keeps
the heartbeat and the feedback, so a learner that holds the interpreter for seconds (the
reward update, a rehearsal) cannot move it. :meth:`ArmBoardEnv.reset` then levels the
board and starts the next episode once a ball rests at its start (the emulated person
puts a new one there; on the real setup the person places it and presses Enter).

A person in a live session (:mod:`learning.study.live`) is the environment's partner: their
hand holds the board's edge itself, so their input is asked each step only for its buttons
("done" ends the episode as on the twin) and its commands go nowhere.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from control.human import Human
from robots.pacing import Pacer
from twin.gym_env import DmControlGym, flatten
from twin.hardware.episode import HARDWARE_SERIES, Measurement, Rig, act, level_board, measure


class ArmBoardEnv(DmControlGym):
    """The cooperation task on the rig's arm, as a gymnasium environment.

    Args:
        rig: The open hardware run (:func:`twin.hardware.run.hardware_rig`).
        steps: Control steps per episode.
        level_seconds: Time :meth:`reset` levels the board before an episode [s].
        level_first: Level the board before the first episode too (the arm played an
            episode of another environment before).
        partner: The person at the board's edge, asked each step (its command ignored: the
            hand is the person's own); their wish to stop ends the episode and is the
            recording's ``stopped``. Default the mirror's own human, who never stops.

    Attributes:
        episodes: Episodes begun.
    """

    metadata = {"render_modes": []}
    recorded_series = HARDWARE_SERIES
    # Longest wait at reset for camera frames taken after the ball was placed [s].
    FRESH_FRAME_WAIT = 2.0

    def __init__(
        self, rig: Rig, steps: int, level_seconds: float = 1.0, level_first: bool = False, partner: Human | None = None
    ) -> None:
        self.rig = rig
        self.env = rig.mirror.env
        self.partner = partner if partner is not None else self.env.task.human
        self.board = self.env.task.info.name
        self.steps = steps
        self.level_seconds = level_seconds
        self.episodes = 0
        self._level_next = level_first
        self._step = 0
        self._pacer = Pacer(rig.dt, rig.clock)
        self._measurement: Measurement | None = None
        self._spaces()

    def measured(self) -> Mapping[str, Any]:
        """The latest measurement's gaps, torques and currents (before the first reset: none)."""
        return self._measurement.extra if self._measurement is not None else {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Levels the board (after an episode), waits for a ball at its start and
        measures the first observation."""
        super().reset(seed=seed)
        if self.episodes or self._level_next:
            level_board(self.rig, self.level_seconds)
        self.rig.ball_ready()
        # The first observation shows the ball at its start: a frame taken after it was placed.
        self.rig.camera.wait_new(frames=2, timeout=self.FRESH_FRAME_WAIT)
        # The mirror's task is where the recording asks whether the partner stopped; the
        # reset resets the partner too. Set each episode: the rig's envs share one mirror.
        self.task.human = self.partner
        self.rig.mirror.reset(self.rig.arm.read_state().position)
        self.episodes += 1
        self._step = 0
        self._pacer = Pacer(self.rig.dt, self.rig.clock)
        self._measurement = measure(self.rig)
        return flatten(self._measurement.observation), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        act(self.rig, np.asarray(action, dtype=np.float64))
        self._pacer.wait()
        self._measurement = measure(self.rig)
        observation = self._measurement.observation
        self.partner.act(observation)  # its buttons only ("done"); the hand moves itself
        self._step += 1
        fell = self.rig.world is not None and self.rig.world.fell
        self.task.fell = fell  # the recording and the metrics read the fall from the task
        # As on the twin (twin.task, twin.gym_env): a stop ends the episode as terminated.
        terminated = fell or self.partner.wants_to_stop
        truncated = not terminated and self._step >= self.steps
        reward = 0.0 if fell else 1.0
        return flatten(observation), reward, terminated, truncated, {"fell": fell}
