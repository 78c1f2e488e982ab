"""Robot policies the run loop can drive without learning: level-holding, holding the ball
at a place, and random.

A policy maps the task's observation to the robot's (roll, pitch) rate command in [-1, 1].
Learned policies plug in through the same callable form: :func:`make_policy` also takes
the path of a stable-baselines3 PPO ``.zip`` trained on :class:`twin.BoardEnv`.
"""

from __future__ import annotations

import os
from typing import Callable, Mapping, Sequence

import numpy as np

from control.board import CONTROL_TIMESTEP, RATE_LIMIT
from control.subject import G_BALL
from twin.errors import AssetError, UnknownNameError
from twin.inputs import MiB, check_input_file

Policy = Callable[[Mapping[str, np.ndarray]], np.ndarray]
# A saved PPO of the twin is about 0.2 MiB; far larger files are not one.
MAX_POLICY_BYTES = 256 * MiB


def level_command(observation: Mapping[str, np.ndarray], gain: float = 5.0) -> np.ndarray:
    """Rate command that brings the board's measured angles back to level [1/rad gain]."""
    return np.clip(-gain * np.asarray(observation["board_angles"], dtype=float), -1.0, 1.0)


def hold_ball_at(place: Sequence[float]) -> Policy:
    """A partner that steers the ball to ``place`` (x, y) [m] on the board: a PD law on the
    ball (2.25 [1/s^2], 3 [1/s]) turned into a board tilt, and the tilt error into a rate
    command. The subjects' calibration and tests use it as a partner that does not learn
    and holds the ball where the subject may not want it."""
    q = np.asarray(place, dtype=float)

    def act(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        p, v = observation["ball_position"], observation["ball_velocity"]
        accel = np.clip(2.25 * (q - p) - 3.0 * v, -1.2, 1.2)
        tilt = np.array([-np.arcsin(accel[1] / G_BALL), np.arcsin(accel[0] / G_BALL)])
        return np.clip(5.0 * (tilt - observation["board_angles"]), -1.0, 1.0)

    return act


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


def load_sb3_policy(path: str | os.PathLike[str]) -> Policy:
    """A stable-baselines3 PPO saved as ``.zip``, acting deterministically on the twin.

    The policy sees :func:`twin.gym_env.flatten` of the observation, as in
    :class:`twin.BoardEnv` where it was trained.

    Raises:
        AssetError: If the file is not a loadable PPO for the twin's observation.
    """
    from stable_baselines3 import PPO

    from twin.gym_env import flatten

    check_input_file(path, "Robot policy", MAX_POLICY_BYTES, "give a saved PPO .zip", AssetError)
    try:
        model = PPO.load(path, device="cpu")
    except Exception as exc:  # SB3 reports a bad file as ValueError, AssertionError, KeyError...
        raise AssetError(f"{str(path)!r} is not a loadable stable-baselines3 PPO file: {exc}") from exc
    if model.action_space.shape != (2,):
        raise AssetError(
            f"{str(path)!r} gives actions of shape {model.action_space.shape}; "
            "the robot's action is (2,) (roll rate, pitch rate)."
        )
    broken = [name for name, p in model.policy.state_dict().items() if not bool(p.isfinite().all())]
    if broken:
        raise AssetError(
            f"{str(path)!r} holds NaN or infinite weights ({', '.join(broken[:3])}"
            f"{', ...' if len(broken) > 3 else ''}); it cannot act. Give a policy a finished training saved."
        )
    expected = model.observation_space.shape

    def act(observation: Mapping[str, np.ndarray]) -> np.ndarray:
        obs = flatten(observation)
        if obs.shape != expected:
            raise AssetError(
                f"{str(path)!r} expects observations of shape {expected}; "
                f"the twin's (twin.gym_env.flatten) have shape {obs.shape}."
            )
        action, _ = model.predict(obs, deterministic=True)
        return np.clip(np.asarray(action, dtype=float), -1.0, 1.0)

    return act


def make_policy(name: str, seed: int | None = None) -> Policy:
    """A robot policy by name (see :data:`POLICIES`) or the path of a saved PPO ``.zip``."""
    if name in POLICIES:
        return POLICIES[name](seed)
    if os.path.isdir(name):
        raise AssetError(f"Robot policy {name!r} is a folder; give the .zip file of a saved PPO in it.")
    if os.path.lexists(name):  # a file, or a FIFO, device or symlink loop load_sb3_policy names
        return load_sb3_policy(name)
    if name.endswith(".zip") or os.sep in name:
        raise AssetError(
            f"Robot policy file {name!r} does not exist; give the path of a saved PPO .zip "
            f"or one of {', '.join(sorted(POLICIES))}."
        )
    raise UnknownNameError("robot policy", name, [*POLICIES, "PATH.zip (a saved stable-baselines3 PPO)"])


def ramp_to(
    target: np.ndarray, rate_limit: float = RATE_LIMIT, dt: float = CONTROL_TIMESTEP
) -> Callable[[int], np.ndarray]:
    """Rate commands (by step index) that bring a tilt target exactly to ``target`` [rad].

    Full rate until the last step, a partial step to land on ``target``, then zero; used
    by tests and scripts to hold the board at a chosen tilt.
    """
    target = np.asarray(target, dtype=float)
    per_step = rate_limit * dt
    steps = np.ceil(np.abs(target) / per_step - 1e-9)

    def command(k: int) -> np.ndarray:
        out = np.zeros(2)
        for i in range(2):
            if k < steps[i] - 1:
                out[i] = np.sign(target[i])
            elif k == steps[i] - 1:
                out[i] = (target[i] - np.sign(target[i]) * per_step * (steps[i] - 1)) / per_step
        return out

    return command
