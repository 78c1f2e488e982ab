"""``MeshcatViewer``: streams a running episode to meshcat beside the control loop.

The scene is drawn once; after that each control step only copies the bodies' poses
into a one-frame slot (a few microseconds) that a daemon thread sends at up to
``rate_hz``. A frame the thread has not taken yet is overwritten by the next one, so a
slow server makes the stream drop frames, never the loop wait. A server that stops
answering is logged once; the thread then retries every ``retry_interval`` and redraws
the whole scene (overlays included) when the server answers again.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from typing import Callable

import meshcat
import mujoco
import numpy as np
import umsgpack
from dm_control import mujoco as dm_mujoco

from twin.errors import UnknownNameError
from twin.viewer.connection import MeshcatConnection
from twin.viewer.errors import ViewerError
from twin.viewer.overlays import (
    check_extent,
    check_reward_values,
    draw_goal_marker,
    draw_reward_map,
    move_goal,
)
from twin.viewer.scene import Scene

log = logging.getLogger(__name__)

GoalSource = Callable[[], "np.ndarray | None"]


@dataclasses.dataclass(frozen=True)
class StreamStats:
    """Counts of the stream so far.

    Attributes:
        published: Frames handed over by the control loop.
        sent: Frames sent to the server.
        dropped: Frames overwritten or discarded before they could be sent.
        errors: Times the server stopped answering.
        connected: Whether the last exchange with the server succeeded.
    """

    published: int
    sent: int
    dropped: int
    errors: int
    connected: bool


class MeshcatViewer:
    """Shows the twin in meshcat, live; a :class:`twin.observers.StepObserver`.

    Args:
        model: The MuJoCo model of the physics that will be observed.
        zmq_url: ``tcp://HOST:PORT`` of a running meshcat-server; None starts one here.
        rate_hz: Most frames sent per second [Hz].
        show_reward: Whether :meth:`set_reward_map` draws the reward map on the board.
        show_goal: Whether the human's intended goal is drawn as a marker.
        goal_source: Returns the intended goal (x, y) [m] in the board frame, or None;
            polled each step when ``show_goal``.
        overlay_body: Body whose frame carries the overlays (its z = 0 plane is the top).
        camera: Name of a model camera to view from; None: MuJoCo's default free camera.
        target: World point [m] the view looks at; see :class:`twin.viewer.scene.Scene`.
        timeout: Longest wait for the server's answer to one command [s].
        retry_interval: Time between attempts to reach a server that went away [s].

    Raises:
        ViewerError: If the server cannot be started or reached.
        UnknownNameError: If ``overlay_body`` or ``camera`` is not in the model.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        zmq_url: str | None = None,
        *,
        rate_hz: float = 30.0,
        show_reward: bool = True,
        show_goal: bool = True,
        goal_source: GoalSource | None = None,
        overlay_body: str = "board",
        camera: str | None = None,
        target: np.ndarray | None = None,
        timeout: float = 1.0,
        retry_interval: float = 1.0,
    ) -> None:
        if not rate_hz > 0:
            raise ViewerError(f"rate_hz must be > 0 [Hz], got {rate_hz!r}.")
        if not retry_interval > 0:
            raise ViewerError(f"retry_interval must be > 0 [s], got {retry_interval!r}.")
        self.scene = Scene(model, camera=camera, target=target)
        self.show_reward = bool(show_reward)
        self.show_goal = bool(show_goal)
        self.goal_source = goal_source
        self.period = 1.0 / rate_hz
        self.retry_interval = float(retry_interval)
        overlay_path = None
        if self.show_reward or self.show_goal:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, overlay_body)
            if body not in self.scene.body_ids:
                raise UnknownNameError("overlay body", overlay_body, [model.body(b).name for b in self.scene.body_ids])
            overlay_path = self.scene.body_path(body)

        self.connection = MeshcatConnection(zmq_url, timeout=timeout)
        self.vis = meshcat.Visualizer(window=self.connection)
        self._pose_messages = [_pose_message_prefix(self.vis[path].path.lower()) for path in self.scene.body_paths]
        self._reward_vis = self.vis[f"{overlay_path}/reward_map"] if overlay_path else None
        self._goal_vis = self.vis[f"{overlay_path}/goal"] if overlay_path else None

        self._cond = threading.Condition()
        self._frame: tuple[np.ndarray, np.ndarray] | None = None
        self._reward: tuple[np.ndarray, np.ndarray] | None = None
        self._goal: np.ndarray | None = None
        self._dirty: set[str] = set()
        self._closing = False
        self._closed = threading.Event()
        self._published = self._sent = self._dropped = self._errors = 0
        self._connected = True
        self._warned = False
        self._T_sent: np.ndarray | None = None
        self._goal_shown: bool | None = None
        self._busy = False
        try:
            self._draw_all()
        except ViewerError:
            self.connection.close()
            raise
        self._thread = threading.Thread(target=self._stream, name="meshcat-stream", daemon=True)
        self._thread.start()

    @property
    def web_url(self) -> str:
        """The page that shows the twin."""
        return self.connection.web_url

    @property
    def stats(self) -> StreamStats:
        with self._cond:
            return StreamStats(self._published, self._sent, self._dropped, self._errors, self._connected)

    # -- the control loop's side: quick, never blocks on the server ---------------------

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        self.on_step(physics)

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        d = physics.data.ptr
        frame = (d.xpos.copy(), d.xmat.copy())
        with self._cond:
            if self._frame is not None:
                self._dropped += 1
            self._frame = frame
            self._published += 1
            self._cond.notify_all()
        if self.show_goal and self.goal_source is not None:
            goal = self.goal_source()
            if not _same_goal(goal, self._goal):
                self.set_goal(goal)

    def set_reward_map(self, values: np.ndarray, extent: np.ndarray) -> None:
        """Shows a reward map on the board (if ``show_reward``).

        Args:
            values: Reward at each cell centre, (nx, ny); cell [i, j] is the i-th along x.
            extent: [[x_min, x_max], [y_min, y_max]] the cells cover [m], board frame.
        """
        if not self.show_reward:
            return
        reward = (check_reward_values(values), check_extent(extent))
        with self._cond:
            self._reward = reward
            self._dirty.add("reward")
            self._cond.notify_all()

    def set_goal(self, p_board_goal: np.ndarray | None) -> None:
        """Shows the goal marker at (x, y) [m] in the board frame, or hides it for None."""
        if not self.show_goal:
            return
        goal = None if p_board_goal is None else np.array(p_board_goal, dtype=float)[:2]
        with self._cond:
            self._goal = goal
            self._dirty.add("goal")
            self._cond.notify_all()

    def flush(self, timeout: float = 5.0) -> bool:
        """Waits until everything handed over so far was sent (or dropped); True if so."""
        with self._cond:
            return self._cond.wait_for(
                lambda: self._frame is None and not self._dirty and not self._busy, timeout
            )

    def close(self) -> None:
        """Sends the last frame (if the server answers), stops the thread and the server."""
        with self._cond:
            if self._closing:
                return
            self._closing = True
            self._cond.notify_all()
        self._closed.set()
        self._thread.join(timeout=2 * self.connection.timeout + self.period + 1.0)
        self.connection.close()

    # -- the streaming thread -----------------------------------------------------------

    def _draw_all(self) -> None:
        with self.connection.batch():
            self.scene.draw(self.vis)
            self._goal_shown = None
            if self._goal_vis is not None and self.show_goal:
                draw_goal_marker(self._goal_vis)
            self._draw_overlays({"reward", "goal"})
        self._T_sent = None

    def _draw_overlays(self, names: set[str]) -> None:
        with self._cond:
            reward, goal = self._reward, self._goal
        if "reward" in names and reward is not None and self._reward_vis is not None:
            draw_reward_map(self._reward_vis, *reward)
        if "goal" in names and self._goal_vis is not None and self.show_goal:
            if goal is not None:
                move_goal(self._goal_vis, goal)
            # The server keeps every property command it gets: send only the changes.
            if self._goal_shown is not (goal is not None):
                self._goal_shown = goal is not None
                self._goal_vis.set_property("visible", self._goal_shown)

    def _send_frame(self, frame: tuple[np.ndarray, np.ndarray]) -> None:
        T = self.scene.T_world_bodies(*frame)
        for i, (path, prefix) in enumerate(self._pose_messages):
            # Bodies that did not move (the arm's base, a resting board) cost nothing.
            if self._T_sent is None or not np.array_equal(T[i], self._T_sent[i]):
                self.connection.send_packed("set_transform", path, prefix + T[i].T.astype("<f8").tobytes())
        self._T_sent = T  # if the answers do not arrive, the redraw that follows forgets it

    def _stream(self) -> None:
        next_send = time.monotonic()
        while True:
            frame, dirty, closing, connected = self._take()
            if closing and not connected:
                self._settle(False, frame, dirty)
                return
            try:
                self._send(frame, dirty, connected)
            except ViewerError as exc:
                self._settle(False, frame, dirty, error=True)
                if not self._warned:
                    self._warned = True
                    log.warning("meshcat: %s The run goes on; streaming retries every %g s.", exc, self.retry_interval)
                if closing or self._closed.wait(self.retry_interval):
                    return
                continue
            self._settle(True, frame, dirty)
            if closing:
                return
            # At most one frame per period; frames arriving meanwhile overwrite each other.
            next_send = max(next_send + self.period, time.monotonic())
            self._closed.wait(max(0.0, next_send - time.monotonic()))

    def _take(self) -> tuple[tuple[np.ndarray, np.ndarray] | None, set[str], bool, bool]:
        """Waits for work; returns (frame, changed overlays, closing, connected)."""
        with self._cond:
            self._cond.wait_for(lambda: self._frame is not None or self._dirty or self._closing)
            frame, self._frame = self._frame, None
            dirty, self._dirty = self._dirty, set()
            self._busy = True
            return frame, dirty, self._closing, self._connected

    def _send(self, frame: tuple[np.ndarray, np.ndarray] | None, dirty: set[str], connected: bool) -> None:
        if not connected:
            self.connection.reconnect()
            self._draw_all()
            log.info("meshcat: the server at %s answers again; scene redrawn.", self.connection.zmq_url)
        with self.connection.batch():
            if connected and dirty:
                self._draw_overlays(dirty)
            if frame is not None:
                self._send_frame(frame)

    def _settle(self, ok: bool, frame, dirty: set[str], error: bool = False) -> None:
        """Books the outcome of one round; a failed round's overlays wait for the redraw."""
        with self._cond:
            self._connected = ok
            if ok:
                self._sent += frame is not None
            else:
                self._dropped += frame is not None
                self._dirty |= dirty
            self._errors += error
            self._busy = False
            self._cond.notify_all()


def _pose_message_prefix(path: str) -> tuple[str, bytes]:
    """(path, msgpack bytes of a set_transform command up to its matrix's 128 bytes).

    The matrix goes as a msgpack extension 0x18, which meshcat's msgpack-lite decodes to
    a Float64Array (its ``Matrix4.fromArray`` takes one): the 16 column-major float64s
    are then one copy, not 16 packed floats. umsgpack puts an extension's data last, so
    packing once with a placeholder gives everything in front of it.
    """
    placeholder = bytes(16 * 8)
    packed = umsgpack.packb({"type": "set_transform", "path": path, "matrix": umsgpack.Ext(0x18, placeholder)})
    assert packed.endswith(placeholder)
    return path, packed[: -len(placeholder)]


def _same_goal(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(np.asarray(a, dtype=float)[:2], b))
