"""Gymnasium face of the board task, for stable-baselines3.

``import twin`` registers ``twin/WalledBoard-v0`` and ``twin/OpenBoard-v0``. The
observation is the dm_control observation flattened in a fixed order (:data:`OBS_KEYS`);
the action is the robot's (roll, pitch) rate command in [-1, 1].
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import gymnasium as gym
import numpy as np

from control.human import Human
from twin.env import load
from twin.recording import SeriesSpec
from twin.task import CONTROL_TIMESTEP, EPISODE_STEPS, RewardFn

OBS_KEYS: tuple[str, ...] = (
    "ball_position",
    "ball_velocity",
    "board_angles",
    "human_action",
    "grip_force",
)


def flatten(observation: dict[str, np.ndarray]) -> np.ndarray:
    """The observation dict as one float32 vector in :data:`OBS_KEYS` order."""
    return np.concatenate([np.asarray(observation[k], dtype=np.float32).ravel() for k in OBS_KEYS])


class DmControlGym(gym.Env):
    """A gymnasium face on a :func:`twin.load` environment ``env`` (set by the subclass
    before :meth:`_spaces`): the flattened observation's and the robot's action's spaces, and
    the environment's task and physics, and what its recordings add to the twin's series."""

    env: Any
    # Extra series of every recorded row, as twin.recording.EpisodeRecording's ``series``:
    # none on the twin; the arm's readings on the arm.
    recorded_series: ClassVar[Mapping[str, SeriesSpec]] = {}

    def measured(self) -> Mapping[str, Any]:
        """The latest step's values of :attr:`recorded_series` (at reset: the reset's)."""
        return {}

    def _spaces(self) -> None:
        size = sum(int(np.prod(s.shape)) for s in self.env.observation_spec().values())
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    @property
    def task(self):
        return self.env.task

    @property
    def physics(self):
        return self.env.physics


class BoardEnv(DmControlGym):
    """The cooperation task as a gymnasium environment.

    Args:
        board: ``"walled"`` or ``"open"``.
        human: Partner on the human's edge (level-holding by default).
        reward: Reward of a ball position in the board frame [m]; 1 while on board by default.
        steps: Control steps per episode.
        control_timestep: Sample time [s].
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        board: str = "open",
        human: Human | None = None,
        reward: RewardFn | None = None,
        steps: int = EPISODE_STEPS,
        render_mode: str | None = None,
        control_timestep: float = CONTROL_TIMESTEP,
    ) -> None:
        self.board = board
        self.env = load(board, human=human, reward=reward, steps=steps, control_timestep=control_timestep)
        self.render_mode = render_mode
        self._spaces()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.env.task.rng = np.random.default_rng(seed)
        ts = self.env.reset()
        return flatten(ts.observation), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ts = self.env.step(np.asarray(action, dtype=np.float64))
        terminated = ts.last() and (ts.discount == 0.0 or self.env.task.human.wants_to_stop)
        truncated = ts.last() and not terminated
        info = {"fell": self.env.task.fell}
        return flatten(ts.observation), float(ts.reward), terminated, truncated, info

    def render(self) -> np.ndarray:
        return self.env.physics.render(height=480, width=640, camera_id="perspective")
