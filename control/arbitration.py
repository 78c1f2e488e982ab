"""Role arbitration on the robot's edge: a compliant follower blended with the leader.

The robot's board command is ``u = a u_leader + (1 - a) u_follower`` (Evrard & Kheddar,
World Haptics 2009) with its authority ``a`` in [0, 1]. The leader is the learned holder;
the follower is an admittance to the board's internal torque, the torque of the robot's
grip on the board that the physics (or a wrist sensor) measures: it turns the robot's
edge the way the partner pushes it, so a push becomes the board's motion (and so the
ball's, the learner's evidence) instead of squeeze. While the partner pushes against the
robot the authority drops (Li, Tee et al., T-RO 2015: the robot yields to the human's
force), whatever the learner's confidence: at once when the push comes, because a rigid
edge that holds for even a few control steps against a person turning the board builds a
disagreement the rate-limited follower then needs a second to undo (hundreds of newtons of
squeeze meanwhile), and back over a time constant once it ends, so the robot takes the
lead again gently.

All commands are (roll, pitch) rate commands in [-1, 1], as :class:`twin.task.BoardTask`
takes them; torques are in the board frame [Nm], roll about its x axis, pitch about y.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from control.errors import ParameterError


@dataclasses.dataclass(frozen=True)
class ArbitrationParameters:
    """How the follower yields and how a push takes the robot's authority.

    Attributes:
        torque_full_rate: Grip torque [Nm] past the deadband at which the follower turns
            at full rate. The grips are about 4 Nm per degree of disagreement and the full
            rate is 1 degree a control step, so 5 Nm keeps the loop's gain below 1 (stable).
        deadband: Grip torque [Nm] the follower ignores: the board's weight shared between
            the grips reads up to 0.8 Nm with both holders level.
        push_time_constant: [s] over which a push's hold on the authority fades once the
            torque falls (the push itself takes hold at once).
        push_onset: Filtered torque [Nm] at which a push starts to take authority.
        push_full: Filtered torque [Nm] at which the robot has none left.
    """

    torque_full_rate: float = 5.0
    deadband: float = 1.0
    push_time_constant: float = 1.0
    # Chosen on non-learning partners only (docs/experiment.md, the third declaration): of
    # the pushes whose grip force stayed <= 30 N in every bench run, the one that costs the
    # oracle least U; a push full at 8 Nm let a person's squeeze build past 70 N once.
    push_onset: float = 4.0
    push_full: float = 12.0

    def __post_init__(self) -> None:
        positive = ("torque_full_rate", "push_time_constant", "push_full")
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be finite and > 0; got {value!r}.")
        for name in ("deadband", "push_onset"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be finite and >= 0; got {value!r}.")
        if not self.push_onset < self.push_full:
            raise ParameterError(
                f"push_onset must be below push_full [Nm]; got {self.push_onset!r} and {self.push_full!r}."
            )


def blend(authority: float, u_leader: np.ndarray, u_follower: np.ndarray) -> np.ndarray:
    """``a u_leader + (1 - a) u_follower``: the robot's rate command, in [-1, 1].

    Raises:
        ParameterError: ``authority`` is not in [0, 1].
    """
    if not 0.0 <= authority <= 1.0:
        raise ParameterError(f"The authority must be in [0, 1]; got {authority!r}.")
    u = authority * np.asarray(u_leader, dtype=float) + (1.0 - authority) * np.asarray(u_follower, dtype=float)
    return u.clip(-1.0, 1.0)


def follower_command(torque_board_grip: np.ndarray, parameters: ArbitrationParameters) -> np.ndarray:
    """The admittance's rate command (roll, pitch) in [-1, 1] from the grip's torque on the
    board [Nm] (board frame; its first two components, about x and y, are used).

    A partner turning the board toward +roll loads the robot's grip with -roll torque (it
    holds the board back), so the follower turns against the torque it feels.
    """
    torque = np.asarray(torque_board_grip, dtype=float)[:2]
    beyond = np.sign(torque) * np.maximum(np.abs(torque) - parameters.deadband, 0.0)
    return (-beyond / parameters.torque_full_rate).clip(-1.0, 1.0)


def filtered_push(previous: float, torque_board_grip: np.ndarray, dt: float, parameters: ArbitrationParameters) -> float:
    """One step [s] of the push's filter over the grip torque's magnitude [Nm]: it rises at
    once with the torque and falls by a first-order low-pass (``push_time_constant``)."""
    magnitude = float(np.linalg.norm(np.asarray(torque_board_grip, dtype=float)[:2]))
    keep = float(np.exp(-dt / parameters.push_time_constant))
    return max(magnitude, keep * previous + (1.0 - keep) * magnitude)


def authority(confidence: float, push: float, parameters: ArbitrationParameters) -> float:
    """The robot's authority in [0, 1]: its ``confidence`` in [0, 1] less the share a
    ``push`` (:func:`filtered_push`, [Nm]) takes, from none at ``push_onset``
    to all at ``push_full``.

    Raises:
        ParameterError: ``confidence`` is not in [0, 1].
    """
    if not 0.0 <= confidence <= 1.0:
        raise ParameterError(f"The confidence must be in [0, 1]; got {confidence!r}.")
    taken = (push - parameters.push_onset) / (parameters.push_full - parameters.push_onset)
    return float(confidence * (1.0 - min(max(taken, 0.0), 1.0)))


class Arbiter:
    """One holder's arbitration over an episode: the push's filter between steps.

    Args:
        confidence: The leader's confidence in [0, 1] (0: the robot follows).
        parameters: The follower's and the push's.
    """

    def __init__(self, confidence: float = 0.0, parameters: ArbitrationParameters = ArbitrationParameters()) -> None:
        self.parameters = parameters
        self.confidence = 0.0
        self.set_confidence(confidence)
        self.push = 0.0  # [Nm], the filtered grip torque
        self.authority = authority(self.confidence, self.push, parameters)

    def set_confidence(self, confidence: float) -> None:
        """The leader's confidence in [0, 1] from the next step on."""
        authority(confidence, 0.0, self.parameters)  # checks its range
        self.confidence = float(confidence)

    def reset(self) -> None:
        """A new episode: no push yet."""
        self.push = 0.0

    def command(self, u_leader: np.ndarray, torque_board_grip: np.ndarray, dt: float) -> np.ndarray:
        """The robot's rate command this step [-1, 1], from the leader's and the grip's
        torque on the board [Nm] measured at the last step, ``dt`` [s] after it."""
        self.push = filtered_push(self.push, torque_board_grip, dt, self.parameters)
        self.authority = authority(self.confidence, self.push, self.parameters)
        leader = np.clip(np.asarray(u_leader, dtype=float), -1.0, 1.0)
        return blend(self.authority, leader, follower_command(torque_board_grip, self.parameters))
