"""The world a hardware run works in when there is no hardware: arm, board, ball and person.

:class:`WorldStandIn` is a full twin stepped in real time whose arm answers the CAN protocol
through :class:`~robots.mico.emulator.ArmEmulator`. It runs in the run's own process
(``twin run --emulate-arm``) or in the emulator's (``twin emulate-arm --world BOARD``), as
the real arm, board and ball are not part of the PC. Its physics has one owner, the
emulator's thread, which steps the whole world each 10 ms cycle.

Its person plays the ball as a person at the real setup does: while the arm is not
commanded (its servos off, or its watchdog holding it: the run is between episodes) the
person keeps still and holds a ball on the board's start mark, a new one if the last fell;
when the commands come, the person lets go and plays. So every episode of a run starts
with a ball at rest at its start, and a ball that falls ends only its own episode.

It streams its state after each step (:class:`WorldStream`, UDP on this machine only:
multicast next to the CAN bus for another process, or a private port). The ``sim`` camera
renders that stream in a process of its own (:mod:`twin.hardware.camera_process`), and
:class:`RemoteWorld` gives a run in another process the ball's ground truth, whether it
fell and whether a ball waits at the start, as a camera cable and a person's eyes would
on the real setup.
"""

from __future__ import annotations

import ipaddress
import socket
import struct
import threading
import time
from typing import Any

import numpy as np
from dm_control.rl import control

from robots.mico.bus import UDP_DEFAULT_PORT, UDP_MULTICAST
from robots.mico.config import EmulatorConfig
from robots.mico.emulator import ArmEmulator
from robots.pacing import Clock
from twin.env import physics_steps_per_control_step
from twin.hardware.errors import HardwareError
from twin.scene import ARM_PREFIX

# The world's state travels on this group, at the CAN bus's UDP port + 1.
WORLD_GROUP = "239.74.163.3"
_MAGIC = b"MWS1"
# magic, step counter, board name, flags (_FELL, _AT_START), ball (x, y) in the board frame [m].
_HEADER = struct.Struct("<4sI16sB2d")
_FELL, _AT_START = 1, 2
# How often a run looks whether the ball is back at its start [s].
BALL_POLL = 0.02
# How long the arm stays uncommanded before the person takes the ball to its start [s]:
# longer than any pause of a run inside an episode (the run's 50 ms feedback watchdog
# stops it first), so only a run between episodes sees its ball put back.
PERSON_RESET_AFTER = 0.5


def world_address(can_config: dict[str, Any]) -> tuple[str, int]:
    """Where the world's state is published for a CAN bus: (group, port)."""
    port = int(can_config.get("port", UDP_DEFAULT_PORT)) if can_config.get("interface") == UDP_MULTICAST else UDP_DEFAULT_PORT
    return WORLD_GROUP, port + 1


class World:
    """What a hardware run asks of its world.

    Attributes:
        board: The board's name.
        physics: The world's physics (in another process: this process's copy of its model).
        stream_address: Where the world's state is streamed, for the camera process.
        error: What stopped the world, or None.
    """

    board: str
    physics: Any
    stream_address: tuple[str, int]
    error: BaseException | None = None

    @property
    def fell(self) -> bool:
        raise NotImplementedError

    @property
    def ball_at_start(self) -> bool:
        """A ball rests on the start mark, held there by the person until the arm moves."""
        raise NotImplementedError

    def ball_position(self) -> np.ndarray:
        """Ground truth: the ball in the board frame [m]."""
        raise NotImplementedError

    def wait_ball_at_start(self, timeout: float) -> None:
        """Waits until the person holds a ball at its start: the next episode may begin.

        Raises:
            HardwareError: No ball came within ``timeout`` [s], or the world stopped.
        """
        deadline = time.monotonic() + timeout
        while not self.ball_at_start:
            if self.error is not None:
                raise HardwareError(f"the stand-in world stopped: {self.error!r}") from self.error
            if time.monotonic() > deadline:
                raise HardwareError(
                    f"the emulated person placed no ball at its start within {timeout:g} s"
                )
            time.sleep(BALL_POLL)


def free_local_address() -> tuple[str, int]:
    """A UDP port of this machine nobody uses now, for a private world stream."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return "127.0.0.1", probe.getsockname()[1]


class WorldStream:
    """Sends the world's state to :class:`RemoteWorld` s on this machine (UDP, TTL 0)."""

    def __init__(self, address: tuple[str, int], board: str) -> None:
        self.address = address
        self._board = board.encode()[:16]
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)

    def send(self, step: int, fell: bool, at_start: bool, ball_xy: np.ndarray, state: np.ndarray) -> None:
        flags = _FELL * fell | _AT_START * at_start
        header = _HEADER.pack(_MAGIC, step & 0xFFFFFFFF, self._board, flags, *ball_xy)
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

    The physics has one owner: the emulator's thread. Each 10 ms cycle it applies the arm's
    targets, steps the world (:meth:`_step`) and reads the arm's state; every control step
    (50 ms) the person acts and the step's state is streamed. No other thread touches the
    physics: the run reads the ball and the fall from what the last control step left.

    Args:
        env: The world's environment (``twin.load``) with its human partner.
        can_config: ``can.Bus`` keyword arguments of the bus the emulated arm answers on.
        board: The board's name.
        emulation: How the emulated arm runs (:class:`~robots.mico.config.EmulatorConfig`).
        clock: The emulator's clock; the wall clock by default.
        stream: Where each control step's state goes (a run in another process, the
            camera process); by default a private stream on this machine.

    Attributes:
        balls: Balls the person has put on the start mark so far (the first at reset).
    """

    def __init__(
        self,
        env: control.Environment,
        can_config: dict,
        board: str,
        emulation: EmulatorConfig | None = None,
        clock: Clock | None = None,
        stream: WorldStream | None = None,
    ) -> None:
        self.env = env
        self.env.reset()
        self.physics = env.physics
        self.task = env.task
        self.emulator = ArmEmulator(
            can_config, emulation, physics=self.physics, prefix=ARM_PREFIX, world_step=self._step,
            clock=clock,
        )
        n_sub = physics_steps_per_control_step(env)
        self._cycles_per_step, rest = divmod(n_sub, self.emulator.substeps)
        if rest or not self._cycles_per_step:
            raise HardwareError(
                f"the world's control step ({n_sub} physics steps) is not a whole number of the "
                f"emulator's {self.emulator.substeps}-step cycles"
            )
        self.board = board
        self.stream = stream if stream is not None else WorldStream(free_local_address(), board)
        self.stream_address = self.stream.address
        self.steps = 0
        self.balls = 1
        self._cycle = 0
        self._idle_cycles = round(PERSON_RESET_AFTER / self.emulator.period)  # not yet commanded
        self._commands_seen = self.emulator.commands
        self._fell = False
        self._at_start = True
        m = self.physics.model.ptr
        self._ball_qpos = m.jnt_qposadr[m.joint("ball").id]
        self._ball_qvel = m.jnt_dofadr[m.joint("ball").id]
        info = self.task.info
        self._p_board_start = info.p_board_ball_start + np.array([0.0, 0.0, info.ball_radius])
        self._ball = self.physics.ball_in_board()[0][:2].copy()

    def _arm_commanded(self) -> bool:
        """The run drives the arm (position commands come), or paused it for less than
        :data:`PERSON_RESET_AFTER`. Servos merely on are not driven: a run that connects
        starts them before its first episode."""
        commands = self.emulator.commands
        if self.emulator.servo_on and commands != self._commands_seen:
            self._idle_cycles = 0
        else:
            self._idle_cycles += 1
        self._commands_seen = commands
        return self._idle_cycles * self.emulator.period < PERSON_RESET_AFTER

    def _step(self) -> None:
        """One emulator cycle of the world, in the emulator's thread."""
        commanded = self._arm_commanded()
        if commanded and self._cycle % self._cycles_per_step == 0:
            self.task.command_human(self.physics)
        if not commanded:
            self._hold_ball_at_start()
        self.physics.step(self.emulator.substeps)
        self._cycle += 1
        if self._cycle % self._cycles_per_step == 0:
            self.task.after_step(self.physics)
            self.steps += 1
            self._ball = self.physics.ball_in_board()[0][:2].copy()
            self._fell = bool(self.task.fell)
            self._at_start = not commanded and not self._fell
            self.stream.send(self.steps, self._fell, self._at_start, self._ball, _state_of(self.physics.data.ptr))

    def _hold_ball_at_start(self) -> None:
        """The person's hand on the ball: at rest on the start mark, a new ball if it fell."""
        if self.task.fell:
            self.task.fell = False
            self.balls += 1
        p_world_board, R_world_board = self.physics.board_pose()
        d = self.physics.data.ptr
        d.qpos[self._ball_qpos : self._ball_qpos + 3] = p_world_board + R_world_board @ self._p_board_start
        d.qvel[self._ball_qvel : self._ball_qvel + 6] = 0.0

    @property
    def fell(self) -> bool:
        return self._fell

    @property
    def ball_at_start(self) -> bool:
        return self._at_start

    @property
    def error(self) -> BaseException | None:  # type: ignore[override]
        return self.emulator.error

    @property
    def is_running(self) -> bool:
        return self.emulator.is_running

    def start(self) -> "WorldStandIn":
        self.emulator.start()
        return self

    def ball_position(self) -> np.ndarray:
        return self._ball.copy()

    def close(self) -> None:
        self.emulator.close()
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
        self.stream_address = address
        self.board = board
        d = self.physics.data.ptr
        self._size = _HEADER.size + _state_of(d).nbytes
        self._lock = threading.Lock()
        self._state: np.ndarray | None = None
        self._step = -1
        self._fell = False
        self._at_start = False
        self._ball = np.full(2, np.nan)
        self.packets = 0
        self.error = None
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        group = address[0]
        if ipaddress.ip_address(group).is_multicast:
            self._socket.bind(("", address[1]))
            request = socket.inet_aton(group) + socket.inet_aton("0.0.0.0")
            self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, request)
        else:
            self._socket.bind(address)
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
            group, port = self.stream_address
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
            magic, step, board, flags, x, y = _HEADER.unpack_from(packet)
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
                self._state, self._step = state, step
                self._fell, self._at_start = bool(flags & _FELL), bool(flags & _AT_START)
                self._ball = np.array([x, y])
                self.packets += 1
            self._first.set()

    @property
    def fell(self) -> bool:
        return self._fell

    @property
    def ball_at_start(self) -> bool:
        return self._at_start

    def ball_position(self) -> np.ndarray:
        with self._lock:
            return self._ball.copy()

    def copy_state(self, data: Any, since: int) -> int | None:
        """Copies the world's state (qpos, mocap) into ``data`` if a step newer than
        ``since`` came; returns the step copied, or None."""
        with self._lock:
            if self._state is None or self._step == since:
                return None
            _set_state(data, self._state)
            return self._step

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self._socket.close()
