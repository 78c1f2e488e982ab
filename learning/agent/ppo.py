"""The PPO agent of the cooperation: the paper's Table I and a small, CPU-only network.

The policy acts on the twin's gymnasium observation (:func:`twin.gym_env.flatten`), so
a saved ``.zip`` loads with ``stable_baselines3.PPO.load`` (or
:func:`twin.policies.make_policy`) and drives :class:`twin.BoardEnv` as is.

The network (:class:`BoardState`) sees the ball's position and velocity and the board's
angles, scaled to comparable sizes (the scale is part of the saved policy). Like the
paper's agent, whose state is the ball's position, it does not see the human's command
or the grip force: it learns where the ball should be from the reward alone, and its
answer to a human's push it never saw in pretraining is not an extrapolation.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from control.board import CONTROL_TIMESTEP
from learning.errors import InvalidParameterError, UnknownNameError
from twin.gym_env import OBS_KEYS
from twin.inputs import check_input_file
from twin.policies import MAX_POLICY_BYTES

# Typical magnitude of each observation entry the network sees.
_KEY_SCALE: dict[str, tuple[float, ...]] = {
    "ball_position": (0.25, 0.25),  # [m], about the board's half-size
    "ball_velocity": (0.3, 0.3),  # [m/s]
    "board_angles": (0.26, 0.26),  # [rad], the 15 deg tilt limit
}
_KEY_SIZE: dict[str, int] = {
    "ball_position": 2, "ball_velocity": 2, "board_angles": 2, "human_action": 2, "grip_force": 3
}


def _columns(key: str) -> slice:
    start = sum(_KEY_SIZE[k] for k in OBS_KEYS[: OBS_KEYS.index(key)])
    return slice(start, start + _KEY_SIZE[key])


OBSERVATION_SIZE = sum(_KEY_SIZE[k] for k in OBS_KEYS)
STATE_COLUMNS: np.ndarray = np.concatenate([np.arange(OBSERVATION_SIZE)[_columns(k)] for k in _KEY_SCALE])
STATE_SCALE: np.ndarray = np.concatenate([_KEY_SCALE[k] for k in _KEY_SCALE]).astype(np.float32)


class BoardState(BaseFeaturesExtractor):
    """The ball's position and velocity and the board's angles, each divided by its scale."""

    def __init__(self, observation_space: gym.spaces.Box) -> None:
        if observation_space.shape != (OBSERVATION_SIZE,):
            raise InvalidParameterError(
                f"The policy expects the twin's flat observation of shape ({OBSERVATION_SIZE},) "
                f"({', '.join(OBS_KEYS)}); got shape {observation_space.shape}."
            )
        super().__init__(observation_space, features_dim=int(STATE_SCALE.size))
        self.register_buffer("columns", torch.as_tensor(STATE_COLUMNS))
        self.register_buffer("scale", torch.as_tensor(STATE_SCALE))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations[..., self.columns] / self.scale


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are the simulation column of the paper's Table I.

    Attributes:
        gamma: Discount factor.
        n_steps: Experience horizon: steps collected per policy update.
        ent_coef: Entropy loss weight.
        clip_range: Clip factor.
        gae_lambda: GAE factor.
        batch_size: Mini-batch size.
        learning_rate: Adam step size.
        n_epochs: Passes over each horizon per update.
        control_timestep: Sample time [s] (the environment's, recorded here for reference).
        episode_steps: Control steps per episode (800 x 0.05 s = 40 s).
        net_arch: Hidden layer sizes of the policy and value networks.
        log_std_init: Initial log standard deviation of the Gaussian policy (not in
            Table I). stable-baselines3's default, 0, explores with a standard deviation
            of one full-scale command, which on a balancing board throws the ball
            about (and off the open board) in most training episodes; 0.2 of full scale
            still moves the ball by centimetres.
    """

    gamma: float = 0.995
    n_steps: int = 512
    ent_coef: float = 0.02
    clip_range: float = 0.05
    gae_lambda: float = 0.95
    batch_size: int = 64
    learning_rate: float = 1e-3
    n_epochs: int = 3
    control_timestep: float = CONTROL_TIMESTEP
    episode_steps: int = 800
    net_arch: tuple[int, ...] = (64, 64)
    log_std_init: float = -1.6

    def __post_init__(self) -> None:
        for name in ("n_steps", "batch_size", "n_epochs", "episode_steps"):
            if int(getattr(self, name)) < 1:
                raise InvalidParameterError(f"{name} must be >= 1; got {getattr(self, name)!r}.")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise InvalidParameterError(f"{name} must be in (0, 1]; got {getattr(self, name)!r}.")
        if not (self.clip_range > 0 and self.learning_rate > 0 and self.ent_coef >= 0):
            raise InvalidParameterError(
                f"clip_range and learning_rate must be > 0 and ent_coef >= 0; got {self!r}."
            )


# Table I's two columns: the simulation experiment (the defaults) and the physical one, on
# the real MICO (sample time 0.1 s, 400 steps, horizon 256, minibatch 128, entropy 0.04).
PROFILES: dict[str, PPOConfig] = {
    "simulation": PPOConfig(),
    "physical": PPOConfig(
        n_steps=256, batch_size=128, ent_coef=0.04, control_timestep=0.1, episode_steps=400
    ),
}


def ppo_profile(name: str) -> PPOConfig:
    """Table I's column ``name`` (:data:`PROFILES`).

    Raises:
        UnknownNameError: naming the profiles.
    """
    if name not in PROFILES:
        raise UnknownNameError("profile", name, PROFILES)
    return PROFILES[name]


def make_ppo(env: gym.Env, config: PPOConfig = PPOConfig(), seed: int | None = None) -> PPO:
    """A fresh PPO agent for ``env`` (a :class:`twin.BoardEnv`, possibly wrapped), on the CPU."""
    return _quiet(PPO(
        "MlpPolicy",
        env,
        **learning_kwargs(config),
        policy_kwargs={
            "net_arch": list(config.net_arch),
            "log_std_init": config.log_std_init,
            "features_extractor_class": BoardState,
        },
        seed=seed,
        device="cpu",
        verbose=0,
    ))


def _quiet(model: PPO) -> PPO:
    """Gives ``model`` a logger with no output (SB3's default makes an empty folder in the
    temporary directory at every ``learn`` call, thousands of them over a study) and the
    per-step shortcuts of :func:`_lean_policy`."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    _lean_policy(model.policy)
    return model


def _lean_policy(policy: torch.nn.Module) -> None:
    """Two costs of every action SB3 computes that do not change one number of it.

    ``predict`` puts the policy in evaluation mode on every call (a walk over its 15
    modules, about a fifth of a call); here that walk runs only when a module is in the
    other mode. torch checks the arguments of the action's Normal distribution (finite
    mean, positive spread, a sample in its support) on every step, about a tenth of the
    forward pass; a policy that diverged to NaN is still stopped, by the task's check of
    every action (twin.task.check_action). docs/speed.md has the profile.
    """
    torch.distributions.Distribution.set_default_validate_args(False)
    if not isinstance(policy.set_training_mode, functools.partial):
        policy.set_training_mode = functools.partial(_set_training_mode_if_changed, policy.set_training_mode, policy)


def _set_training_mode_if_changed(set_training_mode, policy: torch.nn.Module, mode: bool) -> None:
    if any(module.training != mode for module in policy.modules()):
        set_training_mode(mode)


def learning_kwargs(config: PPOConfig) -> dict[str, float | int]:
    """The stable-baselines3 arguments of ``config``'s learning hyperparameters."""
    return {
        "learning_rate": config.learning_rate,
        "n_steps": config.n_steps,
        "batch_size": config.batch_size,
        "n_epochs": config.n_epochs,
        "gamma": config.gamma,
        "gae_lambda": config.gae_lambda,
        "clip_range": config.clip_range,
        "ent_coef": config.ent_coef,
    }


def load_ppo(path: str | os.PathLike[str], env: gym.Env | None = None, config: PPOConfig = PPOConfig()) -> PPO:
    """Loads a saved agent to keep learning on ``env`` with ``config``'s hyperparameters.

    A pretrained policy may have been trained with other settings; the cooperation
    continues with the paper's. The network is the saved one.

    Raises:
        InvalidParameterError: If ``path`` is not a loadable PPO for ``env``.
    """
    check_ppo_file(path)
    try:
        model = PPO.load(
            path, env=env, device="cpu", custom_objects=_moved_classes(path), **learning_kwargs(config)
        )
    except Exception as exc:  # SB3 reports a bad file as ValueError, KeyError, RuntimeError...
        raise InvalidParameterError(
            f"Policy {str(path)!r} is not a loadable stable-baselines3 PPO for this board: {exc!r}"
        ) from exc
    return _quiet(model)


def _moved_classes(path: str | os.PathLike[str]) -> dict[str, object]:
    """SB3's ``custom_objects`` for a save whose ``policy_kwargs`` pickled this module's
    :class:`BoardState` under a module path it no longer has (``learning.ppo`` before
    learning/ had rooms); empty for a save that unpickles as it is.

    The save's ``data`` keeps the keyword arguments readable beside their pickle, so they
    are rebuilt from there with the class named by its current path.
    """
    with zipfile.ZipFile(path) as archive:
        try:
            kwargs = json.loads(archive.read("data")).get("policy_kwargs", {})
        except (KeyError, ValueError):
            return {}  # SB3's own load reports what is wrong with the file
    if not isinstance(kwargs, dict):
        return {}
    extractor = kwargs.get("features_extractor_class", "")
    if not (isinstance(extractor, str) and extractor.endswith(".BoardState'>")) or BoardState.__module__ in extractor:
        return {}
    rebuilt = {k: v for k, v in kwargs.items() if not k.startswith(":")}
    rebuilt["features_extractor_class"] = BoardState
    if any(isinstance(v, str) and v.startswith("<") for v in rebuilt.values()):
        return {}  # another pickled object: not ours to rebuild
    return {"policy_kwargs": rebuilt}


def check_ppo_file(path: str | os.PathLike[str]) -> Path:
    """Checks, without loading it, that ``path`` looks like a stable-baselines3 save: an
    existing file that is a zip archive with its ``data`` and ``policy.pth`` entries.

    Raises:
        InvalidParameterError: Saying what the file is instead.
    """
    path = Path(path)
    if path.is_dir():
        raise InvalidParameterError(f"Policy {str(path)!r} is a folder; give the .zip file of a saved PPO.")
    check_input_file(path, "Policy", MAX_POLICY_BYTES, "give the .zip file of a saved PPO", InvalidParameterError)
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise InvalidParameterError(
            f"Policy {str(path)!r} is not a stable-baselines3 save (not a zip archive: {exc})."
        ) from None
    missing = {"data", "policy.pth"} - names
    if missing:
        raise InvalidParameterError(
            f"Policy {str(path)!r} is not a stable-baselines3 save: it lacks {', '.join(sorted(missing))}."
        )
    return path
