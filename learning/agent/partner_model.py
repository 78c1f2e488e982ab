"""A model of the partner learned from what the robot observes, to rehearse with on the twin.

After each episode the session fits the partner's command (roll, pitch rate, in [-1, 1])
from the state the robot sees one step earlier: the ball's position and velocity in the
board frame, the board's angles, the partner's previous command and the grip force
(:data:`FEATURE_KEYS`). The fit is a ridge regression on standardised features
(:func:`fit_partner`); what it does not explain is an AR(1) (discrete Ornstein-Uhlenbeck)
noise per axis, fitted on the residuals within episodes. :class:`PartnerModel` is a
:class:`control.human.Human`, so the twin runs it like any partner.

It never reads a simulated subject's goal, belief or traits: only recorded series. The fit
takes any (features, command) series (:func:`fit_series`), so on the hardware, where the
person's command is not measured, it would be fitted on the grip torque and the board's
motion instead (see ``docs/rehearsal.md``).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from control.human import Human, Observation
from learning.errors import PartnerFitError

# Observation entries the model reads, in order, with their sizes.
FEATURE_KEYS: tuple[tuple[str, int], ...] = (
    ("ball_position", 2),
    ("ball_velocity", 2),
    ("board_angles", 2),
    ("human_action", 2),  # the partner's previous command
    ("grip_force", 3),
)
COMMAND_KEY = "human_action"
RIDGE = 1e-2  # [-] ridge penalty per sample on the standardised features
MIN_FIT_STEPS = 40  # fewer (state, command) pairs than this do not fit a model
HELD_OUT_SHARE = 0.25  # the latest episode's last quarter is held out to score the fit
MAX_AR = 0.99  # [-] largest residual autocorrelation per step (keeps the noise stationary)


def features(observation: Mapping[str, np.ndarray]) -> np.ndarray:
    """The model's input from one observation (or from recorded series of shape (T, n))."""
    return np.concatenate(
        [np.asarray(observation[key], dtype=float).reshape(*np.shape(observation[key])[:-1], size)
         for key, size in FEATURE_KEYS],
        axis=-1,
    )


def episode_pairs(episode: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(features of step t, command of step t+1) of a recorded episode (:mod:`twin.recording`).

    Row t of a recording is the state after step t and the command the partner gave in
    step t; the command of step t+1 answers the state of row t.
    """
    x = features(episode)
    command = np.asarray(episode[COMMAND_KEY], dtype=float)
    return x[:-1], command[1:]


class PartnerModel(Human):
    """``command = W [standardised features, 1] + AR(1) noise``, clipped to [-1, 1].

    Args:
        mean: Feature means, shape (n,).
        scale: Feature standard deviations, shape (n,).
        weights: Shape (n + 1, 2), the last row the bias.
        ar: Residual autocorrelation per step and axis, shape (2,).
        innovation: Standard deviation of the residual's innovation per axis, shape (2,).
    """

    def __init__(
        self, mean: np.ndarray, scale: np.ndarray, weights: np.ndarray, ar: np.ndarray,
        innovation: np.ndarray,
    ) -> None:
        self.mean, self.scale, self.weights = mean, scale, weights
        self.ar, self.innovation = ar, innovation
        self._noise = np.zeros(2)
        self._random = np.random.default_rng(0)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The mean command for features ``x`` (n,) or (T, n), clipped to [-1, 1]."""
        z = (np.asarray(x, dtype=float) - self.mean) / self.scale
        return np.clip(z @ self.weights[:-1] + self.weights[-1], -1.0, 1.0)

    def reset(self, random: np.random.Generator) -> None:
        """Starts an episode: the noise restarts at 0 and draws from ``random`` (the task's)."""
        self._noise = np.zeros(2)
        self._random = random

    def act(self, observation: Observation) -> np.ndarray:
        self._noise = self.ar * self._noise + self.innovation * self._random.standard_normal(2)
        return np.clip(self.predict(features(observation)) + self._noise, -1.0, 1.0)


def fit_series(
    x_series: Sequence[np.ndarray], y_series: Sequence[np.ndarray], ridge: float = RIDGE
) -> PartnerModel:
    """Fits a :class:`PartnerModel` on episodes of features (T_i, n) and commands (T_i, 2).

    Any series of what the robot can measure will do for ``x``; the residual noise is
    fitted within each episode, never across an episode's boundary.

    Raises:
        PartnerFitError: if the episodes hold fewer than :data:`MIN_FIT_STEPS` pairs, or
            their shapes disagree.
    """
    if len(x_series) != len(y_series) or any(len(x) != len(y) for x, y in zip(x_series, y_series)):
        raise PartnerFitError("Each feature series needs a command series of the same length.")
    n = sum(len(x) for x in x_series)
    if n < MIN_FIT_STEPS:
        raise PartnerFitError(
            f"{n} (state, command) pairs are too few to fit a partner model; it needs at least "
            f"{MIN_FIT_STEPS} ({MIN_FIT_STEPS * 0.05:.0f} s of an episode)."
        )
    x = np.concatenate(x_series)
    y = np.concatenate(y_series)
    if x.ndim != 2 or y.shape != (n, 2):
        raise PartnerFitError(f"Expected features (T, n) and commands (T, 2); got {x.shape} and {y.shape}.")
    mean = x.mean(axis=0)
    scale = np.where(x.std(axis=0) > 1e-9, x.std(axis=0), 1.0)
    z = np.hstack([(x - mean) / scale, np.ones((n, 1))])
    penalty = ridge * n * np.eye(z.shape[1])
    penalty[-1, -1] = 0.0  # the bias is not shrunk
    weights = np.linalg.solve(z.T @ z + penalty, z.T @ y)
    ar, innovation = _ar1([yi - np.hstack([(xi - mean) / scale, np.ones((len(xi), 1))]) @ weights
                           for xi, yi in zip(x_series, y_series)])
    return PartnerModel(mean, scale, weights, ar, innovation)


def _ar1(residuals: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """AR(1) coefficient and innovation standard deviation per axis, within episodes."""
    now = np.concatenate([r[1:] for r in residuals if len(r) > 1])
    before = np.concatenate([r[:-1] for r in residuals if len(r) > 1])
    ar = np.clip(np.sum(now * before, axis=0) / np.maximum(np.sum(before**2, axis=0), 1e-12), 0.0, MAX_AR)
    return ar, (now - ar * before).std(axis=0)


def fit_partner(episodes: Sequence[Mapping[str, np.ndarray]]) -> PartnerModel:
    """Fits a :class:`PartnerModel` on the recorded episodes of a session so far."""
    pairs = [episode_pairs(e) for e in episodes]
    return fit_series([x for x, _ in pairs], [y for _, y in pairs])


def r_squared(y: np.ndarray, prediction: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column: 1 - SSE / SS about the mean (0: no better than it)."""
    total = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    return 1.0 - np.sum((y - prediction) ** 2, axis=0) / np.maximum(total, 1e-12)


def held_out_split(
    episodes: Sequence[Mapping[str, np.ndarray]], share: float = HELD_OUT_SHARE
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray]:
    """Training series (every earlier episode and the latest's first part) and the held-out
    tail of the latest episode: ``(x_train, y_train, x_test, y_test)``.

    Raises:
        PartnerFitError: if the latest episode is too short to hold out a tail.
    """
    pairs = [episode_pairs(e) for e in episodes]
    x_last, y_last = pairs[-1]
    cut = len(x_last) - int(round(share * len(x_last)))
    if len(x_last) - cut < MIN_FIT_STEPS // 2:
        raise PartnerFitError(
            f"The latest episode's {len(x_last)} steps are too few to hold out "
            f"{share:.0%} of them for scoring; it needs at least {int(np.ceil(MIN_FIT_STEPS / 2 / share))}."
        )
    x_train = [x for x, _ in pairs[:-1]] + [x_last[:cut]]
    y_train = [y for _, y in pairs[:-1]] + [y_last[:cut]]
    return x_train, y_train, x_last[cut:], y_last[cut:]


def held_out_r2(episodes: Sequence[Mapping[str, np.ndarray]]) -> list[float]:
    """R^2 per axis (roll, pitch) on the held-out tail of the latest episode, of a model
    fitted on everything before it (:func:`held_out_split`)."""
    x_train, y_train, x_test, y_test = held_out_split(episodes)
    model = fit_series(x_train, y_train)
    return [float(v) for v in r_squared(y_test, model.predict(x_test))]
