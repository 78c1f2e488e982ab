"""The world a hardware run works in when there is no hardware: arm, board, ball and person.

:class:`WorldStandIn` is a full twin stepped in real time whose arm answers the CAN protocol
through :class:`~robots.mico.emulator.ArmEmulator`. It runs in the run's own process
(``twin run --emulate-arm``) or in the emulator's (``twin emulate-arm --world BOARD``), as
the real arm, board and ball are not part of the PC. One lock guards its physics for
every reader and writer: the world's stepping, the emulator's reads and targets, the camera.

In the emulator's process it publishes its state after each step (:class:`WorldStream`, UDP
multicast on this machine only); :class:`RemoteWorld` in the run's process receives it, so
the run's ``sim`` camera renders the emulator's world and the run knows when the ball fell,
as a camera cable and a person's eyes would tell it on the real setup.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from dm_control.rl import control

from robots.mico.bus import UDP_DEFAULT_PORT, UDP_MULTICAST
from robots.pacing import Clock, Pacer
from twin.env import physics_steps_per_control_step
from twin.hardware.errors import HardwareError
from twin.scene import ARM_PREFIX

if TYPE_CHECKING:
    from twin.camera.sources import FrameSource

# The world's state travels on this group, at the CAN bus's UDP port + 1.
WORLD_GROUP = "239.74.163.3"
_MAGIC = b"MWS1"
# magic, step counter, board name, ball fell, ball (x, y) in the board frame [m].
_HEADER = struct.Struct("<4sI16sB2d")


def world_address(can_config: dict[str, Any]) -> tuple[str, int]:
    """Where the world's state is published for a CAN bus: (group, port)."""
    port = int(can_config.get("port", UDP_DEFAULT_PORT)) if can_config.get("interface") == UDP_MULTICAST else UDP_DEFAULT_PORT
    return WORLD_GROUP, port + 1


class World:
    """What a hardware run asks of its world; subclasses fill :meth:`_copy_state`."""

    physics: Any
    error: BaseException | None = None

    @property
    def fell(self) -> bool:
        raise NotImplementedError

    def ball_position(self) -> np.ndarray:
        """Ground truth: the ball in the board frame [m]."""
        raise NotImplementedError

    def _copy_state(self, data: Any, since: int) -> int | None:
        """Copies the world's state (qpos, mocap) into ``data`` if it stepped after step
        ``since``; returns the step copied, or None."""
        raise NotImplementedError

    def snapshot_camera(self, **camera_kwargs) -> "FrameSource":
        """A camera over the world: each new world state is rendered once, on a private
        copy of the physics (rendering takes far longer than a step), None in between."""
        from twin.camera.sources import SimCamera

        world = self
        snapshot = self.physics.copy(share_model=True)

        class SnapshotCamera(SimCamera):
            step = -1

            def read(self) -> np.ndarray | None:
                copied = world._copy_state(snapshot.data.ptr, self.step)
                if copied is None:
                    return None
                self.step = copied
                mujoco.mj_kinematics(snapshot.model.ptr, snapshot.data.ptr)
                return super().read()

            def close(self) -> None:
                super().close()
                snapshot.free()  # its OpenGL context too, on the thread that made it

        return SnapshotCamera(snapshot, **camera_kwargs)


class WorldStream:
    """Sends the world's state to :class:`RemoteWorld` s on this machine (UDP, TTL 0)."""

    def __init__(self, address: tuple[str, int], board: str) -> None:
        self.address = address
        self._board = board.encode()[:16]
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)

    def send(self, step: int, fell: bool, ball_xy: np.ndarray, state: np.ndarray) -> None:
        header = _HEADER.pack(_MAGIC, step & 0xFFFFFFFF, self._board, fell, *ball_xy)
        try:
            self._socket.sendto(header + state.tobytes(), self.address)
        except OSError:
            pass  # a camera that misses a frame; the arm's link is the CAN bus

    def close(self) -> None:
        self._socket.close()


def _state_of(d: Any) -> np.ndarray:
    return np.concatenate([d.qpos, d.mocap_pos.ravel(), d.mocap_quat.ravel()])


def _set_state(d: Any, state: np.ndarray) -> None:
    nq, nm = d.qpos.size, d.mocap_pos.size
    d.qpos[:] = state[:nq]
    d.mocap_pos[:] = state[nq : nq + nm].reshape(-1, 3)
    d.mocap_quat[:] = state[nq + nm :].reshape(-1, 4)


class WorldStandIn(World):
    """A full twin in place of the real arm, board, ball and person, in real time.

    Args:
        env: The world's environment (``twin.load``) with its human partner.
        can_config: ``can.Bus`` keyword arguments of the bus the emulated arm answers on.
        clock: The world's clock; the wall clock by default.
        stream: Publish each step's state there, for a run in another process.
    """

    def __init__(
        self,
        env: control.Environment,
        can_config: dict,
        clock: Clock | None = None,
        stream: WorldStream | None = None,
    ) -> None:
        from robots.mico.emulator import ArmEmulator

        self.env = env
        self.env.reset()
        self.physics = env.physics
        self.task = env.task
        self._n_sub = physics_steps_per_control_step(env)
        # Held for every read and write of the physics: the world's steps, the emulator,
        # the camera's copy. MuJoCo releases the GIL while it steps.
        self.lock = threading.Lock()
        self.emulator = ArmEmulator(
            can_config, physics=self.physics, prefix=ARM_PREFIX, step_physics=False,
            physics_lock=self.lock,
        )
        self.stream = stream
        self.steps = 0
        self._running = False
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.pacer = Pacer(env.control_timestep(), clock)

    @property
    def fell(self) -> bool:
        return bool(self.task.fell)

    def start(self) -> "WorldStandIn":
        self.emulator.start()
        self._running = True
        self._thread = threading.Thread(target=self._run, name="WorldStandIn", daemon=True)
        self._thread.start()
        return self

    @property
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self.emulator.is_running

    def _run(self) -> None:
        self.pacer.reset()
        try:
            while self._running:
                with self.lock:
                    self.task.command_human(self.physics)
                    self.physics.step(self._n_sub)
                    self.task.after_step(self.physics)
                    self.steps += 1
                    if self.stream is not None:
                        state = _state_of(self.physics.data.ptr)
                        ball = self.physics.ball_in_board()[0][:2].copy()
                if self.stream is not None:
                    self.stream.send(self.steps, self.fell, ball, state)
                self.pacer.wait()
        except BaseException as exc:  # reported by the run loop, never lost
            self.error = exc

    def ball_position(self) -> np.ndarray:
        with self.lock:
            return self.physics.ball_in_board()[0][:2].copy()

    def _copy_state(self, data: Any, since: int) -> int | None:
        with self.lock:
            if self.steps == since:
                return None
            d = self.physics.data.ptr
            data.qpos[:] = d.qpos
            data.mocap_pos[:] = d.mocap_pos
            data.mocap_quat[:] = d.mocap_quat
            return self.steps

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.emulator.close()
        if self.stream is not None:
            self.stream.close()


class RemoteWorld(World):
    """The world of ``twin emulate-arm --world BOARD`` in another process, as its stream shows it.

    Args:
        env: This process's copy of the same board (``twin.load(board)``), for rendering.
        address: The stream's (group, port), :func:`world_address`.
        board: The board this run expects; a stream of another board is an error.
    """

    def __init__(self, env: control.Environment, address: tuple[str, int], board: str) -> None:
        self.physics = env.physics
        self.address = address
        self.board = board
        d = self.physics.data.ptr
        self._size = _HEADER.size + _state_of(d).nbytes
        self._lock = threading.Lock()
        self._state: np.ndarray | None = None
        self._step = -1
        self._fell = False
        self._ball = np.full(2, np.nan)
        self.packets = 0
        self.error = None
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        self._socket.bind(("", address[1]))
        request = socket.inet_aton(address[0]) + socket.inet_aton("0.0.0.0")
        self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, request)
        self._socket.settimeout(0.1)
        self._running = True
        self._first = threading.Event()
        self._thread = threading.Thread(target=self._run, name="RemoteWorld", daemon=True)
        self._thread.start()

    def wait_first(self, timeout: float) -> None:
        """Waits for the first state of the world.

        Raises:
            HardwareError: Nothing came within ``timeout`` [s], or the stream is not this
                run's board; the message says what to start.
        """
        if not self._first.wait(timeout):
            group, port = self.address
            raise HardwareError(
                f"--camera sim: no world heard from an emulator on {group}:{port} within "
                f"{timeout:g} s; start `twin emulate-arm --world {self.board} ...` on the same "
                "--can-interface udp_multicast --can-channel first, or add --emulate-arm"
            )
        if self.error is not None:
            raise self.error

    def _run(self) -> None:
        while self._running:
            try:
                packet = self._socket.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            magic, step, board, fell, x, y = _HEADER.unpack_from(packet)
            name = board.rstrip(b"\0").decode(errors="replace")
            if magic != _MAGIC:
                continue  # someone else's datagram on the port
            if name != self.board or len(packet) != self._size:
                self.error = HardwareError(
                    f"--camera sim: the emulator simulates board {name!r}, this run has "
                    f"--board {self.board}; give both the same board"
                )
                self._first.set()
                return
            state = np.frombuffer(packet, dtype=float, offset=_HEADER.size)
            with self._lock:
                self._state, self._step, self._fell = state, step, bool(fell)
                self._ball = np.array([x, y])
                self.packets += 1
            self._first.set()

    @property
    def fell(self) -> bool:
        return self._fell

    def ball_position(self) -> np.ndarray:
        with self._lock:
            return self._ball.copy()

    def _copy_state(self, data: Any, since: int) -> int | None:
        with self._lock:
            if self._state is None or self._step == since:
                return None
            _set_state(data, self._state)
            return self._step

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self._socket.close()
