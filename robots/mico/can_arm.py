"""``CanMico``: the :class:`~robots.mico.arm.Arm` interface over CAN, through python-can.

It speaks ``PROTOCOL.md`` to the MICO's CAN gateway (or to
:class:`~robots.mico.emulator.ArmEmulator`) on any python-can interface. The link itself
(:class:`~robots.mico.can_link.CanLink`: feedback, PC heartbeat, the feedback watch, the
safety clamps) runs in a small process of its own (:mod:`robots.mico.io_process`) that holds
the bus, so nothing this process does (a PPO update, rendering, the camera tracker, garbage
collection, a thread holding the GIL) delays a frame. Each call is one request to that
process; ``stop()`` is a signal, safe in a signal handler. If the I/O process dies, the arm
is stopped from here and the next call raises :class:`~robots.mico.errors.IOProcessLost`.

On python-can's ``virtual`` interface, which reaches only one process, the link runs in a
thread of this process, next to an emulator on the same bus.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robots.mico.arm import Arm, JointState, LinkReport
from robots.mico.can_link import CanLink
from robots.mico.config import CanArmConfig
from robots.mico.errors import ArmStopped, NotConnectedError
from robots.mico.io_process import LinkProcess

# The interface whose bus reaches only the process that opened it.
ONE_PROCESS_INTERFACE = "virtual"


class CanMico(Arm):
    """The real MICO, through a CAN gateway, its I/O in a process of its own.

    Args:
        config: Which bus, the timeouts, the control period and the I/O's priority; see
            :class:`~robots.mico.config.CanArmConfig`. Real-time priority is an extra:
            the I/O process keeps the feedback on time without it.

    Attributes:
        arm_holding: The arm's command watchdog holds it (no command for 100 ms).
        replies: Number of position command replies (0x11) received.
        saturated_readings: State frames with the saturation flag, per joint.
        is_realtime: The I/O thread got real-time priority.
        io_pid: The I/O process's pid while connected (None on the virtual bus).
    """

    backend = "can"

    def __init__(self, config: CanArmConfig) -> None:
        self.config = config
        # The Arm's timing, as every arm names it (the link reads the rest from the config).
        self.feedback_timeout = config.feedback_timeout
        self.control_dt = config.control_dt
        # The virtual bus reaches only this process: its link is a thread here.
        self._link: CanLink | None = CanLink(config) if config.interface == ONE_PROCESS_INTERFACE else None
        self._process: LinkProcess | None = None
        self._status: dict[str, Any] = {
            "arm_holding": False, "replies": 0, "saturated_readings": np.zeros(6, dtype=int), "is_realtime": False,
        }
        self._gaps = np.zeros(0)
        self._stopped = False

    # What the link counts, from this process's link or the I/O process's last answer.

    def _counter(self, name: str) -> Any:
        if self._link is not None:
            return getattr(self._link, name)
        if self._process is not None and self._process.status:
            self._status = self._process.status
        return self._status[name]

    arm_holding = property(lambda self: self._counter("arm_holding"))
    replies = property(lambda self: self._counter("replies"))
    saturated_readings = property(lambda self: self._counter("saturated_readings"))
    is_realtime = property(lambda self: self._counter("is_realtime"))

    @property
    def io_pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    @property
    def is_connected(self) -> bool:
        if self._link is not None:
            return self._link.is_connected
        return self._process is not None

    # The arm interface.

    def connect(self) -> None:
        """Starts the I/O process, opens the bus there, starts the servos and waits for the
        first complete state. Idempotent. After ``stop()`` or an error, ``disconnect()`` first.

        Raises:
            CanConnectionError: The bus cannot be opened.
            GatewayLost: Nothing heard from the gateway within ``connect_timeout``.
            FeedbackTimeout: Not every joint answered within ``connect_timeout``.
            ActuatorFault: A joint has a latched fault (see ``clear_faults``).
            IOProcessLost: The I/O process did not start.
        """
        if self._link is not None:
            self._link.connect()
            return
        if self._process is not None:
            return
        process = LinkProcess(self.config)
        process.start()
        self._process, self._stopped = process, False
        try:
            process.call("connect", timeout=self.config.connect_timeout)
        except BaseException:
            self.disconnect()
            raise

    def read_state(self) -> JointState:
        """Returns the latest complete joint state [rad, rad/s, Nm].

        ``timestamp`` is the monotonic arrival time of the oldest joint's state [s] (the
        clock is the machine's, the same in every process).

        Raises:
            NotConnectedError: Before ``connect()``.
            FeedbackTimeout: A joint's state is older than ``feedback_timeout``.
            GatewayLost: Nothing at all heard from the gateway for ``feedback_timeout``.
            IOProcessLost: The I/O process died; the arm was stopped from here.
            MicoError: Any earlier error of this connection, again.
        """
        return self._call("read_state")

    def send_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Sends joint targets [rad], clipped (in the I/O process, against its latest
        measured position) into the ranges and one step of the speed limits.

        Returns:
            The targets sent [rad], exactly as the arm decodes them.

        Raises:
            InvalidTargetError: NaN, infinite or wrongly shaped targets (nothing sent).
            ArmStopped: After ``stop()`` (nothing sent).
            CanConnectionError: The bus failed while sending.
            MicoError: Any error :meth:`read_state` raises.
        """
        if self._link is None and self._process is not None and self._stopped:
            raise ArmStopped("CanMico was stopped; disconnect() and connect() again to send targets.")
        return self._call("send_targets", np.asarray(q_target))

    def _call(self, method: str, *args: Any) -> Any:
        if self._link is not None:
            return getattr(self._link, method)(*args)
        if self._process is None:
            raise NotConnectedError("CanMico is not connected; call connect() first.")
        return self._process.call(method, *args)

    def feedback_gaps(self) -> np.ndarray:
        """Time between two state frames of a joint, as the I/O loop took them in [s]
        (the last ``GAPS_KEPT``, all joints; after ``disconnect()``, those of the last
        connection)."""
        if self._link is not None:
            return self._link.feedback_gaps()
        if self._process is not None:
            try:
                self._gaps = self._process.call("feedback_gaps")
            except Exception:  # a lost I/O process: what it sent last is what there is
                pass
        return self._gaps.copy()

    def link_report(self) -> LinkReport:
        """The feedback gaps and the saturated readings of this connection."""
        return LinkReport(self.feedback_gaps(), int(np.sum(self.saturated_readings)))

    def stop(self) -> None:
        """Stops the servos: the arm holds where it is. Works in any state.

        Safe in a signal handler: it takes no lock and signals the I/O process, whose link
        sends StopServo to all joints at once; ``send_targets`` refuses from now on.
        """
        if self._link is not None:
            self._link.stop()
            return
        self._stopped = True
        if self._process is not None:
            self._process.stop()

    def disconnect(self) -> None:
        """Stops the arm, ends the I/O process (it closes the bus); idempotent."""
        if self._link is not None:
            self._link.disconnect()
            return
        process = self._process
        if process is None:
            return
        self.stop()
        self.feedback_gaps()  # kept for after the connection
        try:
            process.call("disconnect")
        except Exception:  # lost, or the link's own error again: the arm is stopped either way
            pass
        process.close()
        self._process = None
