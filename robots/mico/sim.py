"""``SimMico``: the :class:`~robots.mico.arm.Arm` interface on the twin's MuJoCo physics."""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco

from robots.mico.arm import Arm, JointState
from robots.mico.errors import (
    ArmStopped,
    NotConnectedError,
    UnknownNameError,
    check_positive,
    check_targets,
)
from robots.mico.limits import JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, clip_targets


def _ids(physics: dm_mujoco.Physics, kind: mujoco.mjtObj, names: list[str]) -> np.ndarray:
    """Returns the ids of named objects, or raises listing the names the model has."""
    ids = [mujoco.mj_name2id(physics.model.ptr, kind, name) for name in names]
    for name, i in zip(names, ids):
        if i < 0:
            count = physics.model.njnt if kind == mujoco.mjtObj.mjOBJ_JOINT else physics.model.nu
            valid = [mujoco.mj_id2name(physics.model.ptr, kind, j) for j in range(count)]
            raise UnknownNameError(kind.name.removeprefix("mjOBJ_").lower(), name, valid)
    return np.array(ids)


class SimMico(Arm):
    """The MICO of a MuJoCo physics, driven through its position actuators.

    The physics is stepped by its owner (the twin's loop or the emulator): ``send_targets``
    only writes ``ctrl``, ``read_state`` only reads ``qpos``, ``qvel`` and
    ``actuator_force``.

    Args:
        physics: A dm_control physics holding the arm.
        prefix: Prefix of the arm's names in the model, e.g. ``"mico/"`` in the board
            scene, ``""`` for ``mico.xml`` alone.
        control_dt: Time between two ``send_targets`` calls [s]; one step of the joint
            speed limits is allowed per call.
    """

    backend = "sim"

    def __init__(
        self, physics: dm_mujoco.Physics, prefix: str = "", control_dt: float = 0.01
    ) -> None:
        check_positive(control_dt=control_dt)
        self.physics = physics
        self.prefix = prefix
        self.control_dt = control_dt
        joint_ids = _ids(physics, mujoco.mjtObj.mjOBJ_JOINT, [prefix + n for n in JOINT_NAMES])
        actuator_names = [prefix + n.replace("joint", "actuator") for n in JOINT_NAMES]
        self._actuator_ids = _ids(physics, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator_names)
        self._qpos_ids = physics.model.jnt_qposadr[joint_ids]
        self._dof_ids = physics.model.jnt_dofadr[joint_ids]
        ctrlrange = physics.model.actuator_ctrlrange[self._actuator_ids]
        limited = physics.model.actuator_ctrllimited[self._actuator_ids].astype(bool)
        # The joint ranges and the actuators' ctrlrange, as one pair of bounds to clip to.
        self._lower = np.maximum(JOINT_LOWER, np.where(limited, ctrlrange[:, 0], -np.inf))
        self._upper = np.minimum(JOINT_UPPER, np.where(limited, ctrlrange[:, 1], np.inf))
        self._connected = False
        self._stopped = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        """Starts following targets (again, after ``stop()``); idempotent."""
        self._connected = True
        self._stopped = False

    def _check_connected(self) -> None:
        if not self._connected:
            raise NotConnectedError("SimMico is not connected; call connect() first.")

    def read_state(self) -> JointState:
        """Returns the arm's joint state at the physics' current time."""
        self._check_connected()
        data = self.physics.data
        return JointState(
            position=data.qpos[self._qpos_ids].copy(),
            velocity=data.qvel[self._dof_ids].copy(),
            torque=data.actuator_force[self._actuator_ids].copy(),
            timestamp=float(data.time),
        )

    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Writes joint targets [rad] to the actuators after :func:`clip_targets`.

        Returns:
            The targets written [rad]: within the joint ranges, the actuators' ``ctrlrange``
            and one ``control_dt`` step of the speed limits from the measured position.

        Raises:
            InvalidTargetError: NaN, infinite or wrongly shaped targets (nothing written).
            ArmStopped: After ``stop()``, until ``connect()``.
        """
        self._check_connected()
        q_target = check_targets(q_target)
        if self._stopped:
            raise ArmStopped("SimMico was stopped; call connect() to follow targets again.")
        d = self.physics.data.ptr  # MuJoCo's arrays, without dm_control's per-access wrapping
        q_sent = clip_targets(q_target, d.qpos[self._qpos_ids], self.control_dt, self._lower, self._upper)
        d.ctrl[self._actuator_ids] = q_sent
        return q_sent

    def stop(self) -> None:
        """Holds the arm at its measured position; works in any state."""
        self._stopped = True
        q_hold = self.physics.data.qpos[self._qpos_ids]
        self.physics.data.ctrl[self._actuator_ids] = np.clip(q_hold, self._lower, self._upper)

    def disconnect(self) -> None:
        """Holds the arm and stops following targets; idempotent."""
        if self._connected:
            self.stop()
        self._connected = False
