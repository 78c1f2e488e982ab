"""``MeshcatViewer``: streams a running episode to meshcat beside the control loop.

The scene is drawn once; after that each control step only copies the bodies' poses
into a one-frame slot (a few microseconds) that a daemon thread sends at up to
``rate_hz``. A frame the thread has not taken yet is overwritten by the next one, so a
slow server makes the stream drop frames, never the loop wait. A server that stops
answering is logged once; the thread then retries every ``retry_interval`` and redraws
the whole scene (overlays included) when the server answers again.

The heads-up line, the ball's trail and the grip force arrow change at most
``overlay_hz``: the thread asks for a :class:`twin.viewer.hud.Status` when one is due,
and the control loop's next step reads it from the watched environment (:meth:`watch`).
"""

from __future__ import annotations

import collections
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

from robots.pacing import Pacer
from twin.errors import UnknownNameError
from twin.viewer.connection import MeshcatConnection
from twin.viewer.errors import ViewerError
from twin.viewer.local_server import LOOPBACK
from twin.viewer.hud import HUD_HZ, HUD_PATH, NOTICE_PATH, NOTICE_TOP, Status, draw_hud, hud_text
from twin.viewer.overlays import (
    GOAL_HEIGHT,
    check_extent,
    check_reward_values,
    draw_force_arrow,
    draw_goal_marker,
    draw_policy_goal_marker,
    draw_reward_map,
    draw_trail,
    force_arrow_transforms,
    move_goal,
    reward_at,
)
from twin.viewer.scene import ROOT, Scene

log = logging.getLogger(__name__)

GoalSource = Callable[[], "np.ndarray | None"]
StatusSource = Callable[[], Status]
TRAIL_POINTS = 60  # frames the ball's trail keeps (2 s at 30 Hz)
GOALS = ("goal", "policy_goal")


def env_status(env) -> StatusSource:
    """A :class:`Status` source reading a :func:`twin.load` environment's task and physics."""
    task, physics = env.task, env.physics
    p_board_pivot = np.asarray(task.info.p_board_robot_grip, dtype=float)

    def status() -> Status:
        p_board_ball, _ = physics.ball_in_board()
        p_world_board, R_world_board = physics.board_pose()
        return Status(
            t=float(physics.data.time),
            p_board_ball=p_board_ball[:2],
            human_command=np.array(task.human_action, dtype=float),
            robot_command=np.array(task.action, dtype=float),
            p_world_pivot=p_world_board + R_world_board @ p_board_pivot,
            f_world_grip=R_world_board @ physics.grip_force(),
        )

    return status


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
        show_goal: Whether the human's intended goal (green) and the policy's goal (blue,
            :meth:`set_policy_goal`) are drawn as markers.
        show_hud: Whether the heads-up line is drawn (needs :meth:`watch`).
        show_trail: Whether the ball's fading trail is drawn on the board.
        show_force: Whether the robot's grip force is drawn as an arrow at its pivot
            (needs :meth:`watch`).
        goal_source: Returns the intended goal (x, y) [m] in the board frame, or None;
            polled each step when ``show_goal``.
        overlay_body: Body whose frame carries the overlays (its z = 0 plane is the top).
        ball_body: The body whose trail is drawn.
        overlay_hz: Most updates of the heads-up line, the trail and the arrow a second [Hz].
        camera: Name of a model camera to view from; None: MuJoCo's default free camera.
        target: World point [m] the view looks at; see :class:`twin.viewer.scene.Scene`.
        timeout: Longest wait for the server's answer to one command [s].
        retry_interval: Time between attempts to reach a server that went away [s].
        web_host: Where a local server (``zmq_url`` None) serves its page: 127.0.0.1
            unless told (see :class:`twin.viewer.connection.MeshcatConnection`).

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
        show_hud: bool = True,
        show_trail: bool = True,
        show_force: bool = True,
        goal_source: GoalSource | None = None,
        overlay_body: str = "board",
        ball_body: str = "ball",
        overlay_hz: float = 5.0,
        camera: str | None = None,
        target: np.ndarray | None = None,
        timeout: float = 1.0,
        retry_interval: float = 1.0,
        web_host: str = LOOPBACK,
    ) -> None:
        if not rate_hz > 0:
            raise ViewerError(f"rate_hz must be > 0 [Hz], got {rate_hz!r}.")
        if not retry_interval > 0:
            raise ViewerError(f"retry_interval must be > 0 [s], got {retry_interval!r}.")
        if not overlay_hz > 0:
            raise ViewerError(f"overlay_hz must be > 0 [Hz], got {overlay_hz!r}.")
        self.scene = Scene(model, camera=camera, target=target)
        self.show_reward = bool(show_reward)
        self.show_goal = bool(show_goal)
        self.show_hud = bool(show_hud)
        self.show_trail = bool(show_trail)
        self.show_force = bool(show_force)
        self.goal_source = goal_source
        self.status_source: StatusSource | None = None
        self.period = 1.0 / rate_hz
        self.overlay_period = 1.0 / overlay_hz
        self.retry_interval = float(retry_interval)
        drawn = [model.body(b).name for b in self.scene.body_ids]
        self._board = self._ball = -1
        if self.show_reward or self.show_goal or self.show_trail:
            self._board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, overlay_body)
            if self._board not in self.scene.body_ids:
                raise UnknownNameError("overlay body", overlay_body, drawn)
        if self.show_trail:
            self._ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ball_body)
            if self._ball not in self.scene.body_ids:
                raise UnknownNameError("ball body", ball_body, drawn)

        self.connection = MeshcatConnection(zmq_url, timeout=timeout, web_host=web_host)
        self.vis = meshcat.Visualizer(window=self.connection)
        self._pose_messages = [_pose_message_prefix(self.vis[path].path.lower()) for path in self.scene.body_paths]
        board = self.scene.body_path(self._board) if self._board >= 0 else None
        self._reward_vis = self.vis[f"{board}/reward_map"] if board else None
        self._goal_vis = {name: self.vis[f"{board}/{name}"] for name in GOALS} if board else {}
        self._trail_vis = self.vis[f"{board}/trail"] if board and self.show_trail else None
        self._hud_vis = self.vis[HUD_PATH] if self.show_hud else None
        self._arrow_vis = self.vis[f"{ROOT}/grip_force"] if self.show_force else None
        self._arrow_shown = False
        self._arrow_messages = {
            child: _pose_message_prefix((self._arrow_vis[child] if child else self._arrow_vis).path.lower())
            for child in ("", "shaft", "head")
        } if self._arrow_vis is not None else {}

        self._cond = threading.Condition()
        self._frame: tuple[np.ndarray, np.ndarray] | None = None
        self._reward: tuple[np.ndarray, np.ndarray] | None = None
        self._goals: dict[str, np.ndarray | None] = dict.fromkeys(GOALS)
        self._goals_shown: dict[str, bool | None] = dict.fromkeys(GOALS)
        self._status: Status | None = None
        self._notice: str | None = None
        self._status_wanted = False
        self._next_overlay = self._next_hud = 0.0
        self._episode = 0
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=TRAIL_POINTS)  # the thread's
        self._trail_episode = 0
        self._dirty: set[str] = set()
        self._closing = False
        self._closed = threading.Event()
        self._published = self._sent = self._dropped = self._errors = 0
        self._connected = True
        self._warned = False
        self._T_sent: np.ndarray | None = None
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

    def watch(self, env) -> None:
        """Reads the heads-up line's and the grip arrow's numbers from ``env`` (a
        :func:`twin.load` environment) from now on."""
        self.status_source = env_status(env)

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        with self._cond:
            if self._published:
                self._episode += 1  # the thread starts a new trail
            self._status_wanted = True
        self.on_step(physics)

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        d = physics.data.ptr
        frame = (d.xpos.copy(), d.xmat.copy())
        # Read only when the thread asked for one (at most overlay_hz): a few microseconds.
        status = self.status_source() if self._status_wanted and self.status_source is not None else None
        with self._cond:
            if self._frame is not None:
                self._dropped += 1
            self._frame = frame
            self._published += 1
            if status is not None:
                self._status, self._status_wanted = status, False
                self._dirty.add("status")
            self._cond.notify_all()
        if self.show_goal and self.goal_source is not None:
            goal = self.goal_source()
            if not _same_goal(goal, self._goals["goal"]):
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

    def set_goal(self, p_board_goal: np.ndarray | None, which: str = "goal") -> None:
        """Shows a goal marker at (x, y) [m] in the board frame, or hides it for None.

        Args:
            which: "goal", the human's intended goal (green), or "policy_goal" (blue).
        """
        if which not in GOALS:
            raise UnknownNameError("goal marker", which, GOALS)
        if not self.show_goal:
            return
        goal = None if p_board_goal is None else np.array(p_board_goal, dtype=float)[:2]
        with self._cond:
            self._goals[which] = goal
            self._dirty.add(which)
            self._cond.notify_all()

    def set_notice(self, text: str) -> None:
        """Shows ``text`` as a line of its own under the heads-up line (a live session's
        status for the person at the board: episode, countdown, what to press); drawn
        whatever the overlay switches say, as it is meant for the participant's page."""
        with self._cond:
            self._notice = str(text)
            self._dirty.add("notice")
            self._cond.notify_all()

    def set_policy_goal(self, p_board_goal: np.ndarray | None) -> None:
        """Shows the policy's goal (x, y) [m] in the board frame (blue), or hides it for None."""
        self.set_goal(p_board_goal, "policy_goal")

    def flush(self, timeout: float = 5.0) -> bool:
        """Waits until everything handed over so far was sent (or dropped); True if so."""
        with self._cond:
            return self._cond.wait_for(
                lambda: self._frame is None and not self._dirty and not self._busy, timeout
            )

    def close(self) -> None:
        """Sends the last frame and heads-up line (if the server answers), stops the thread
        and the server. Call it after the loop: it reads the watched environment once more."""
        status = self.status_source() if self.status_source is not None and self._published else None
        with self._cond:
            if self._closing:
                return
            if status is not None:
                self._status, self._next_hud = status, 0.0
                self._dirty.add("status")
            self._closing = True
            self._cond.notify_all()
        self._closed.set()
        self._thread.join(timeout=2 * self.connection.timeout + self.period + 1.0)
        self.connection.close()

    # -- the streaming thread -----------------------------------------------------------

    def _draw_all(self) -> None:
        with self.connection.batch():
            self.scene.draw(self.vis)
            self._goals_shown = dict.fromkeys(GOALS)
            self._next_hud = 0.0
            if self.show_goal and self._goal_vis:
                draw_goal_marker(self._goal_vis["goal"])
                draw_policy_goal_marker(self._goal_vis["policy_goal"])
            if self._arrow_vis is not None:
                draw_force_arrow(self._arrow_vis)
                self._arrow_vis.set_property("visible", False)  # until the first status
                self._arrow_shown = False
            self._draw_overlays({"reward", *GOALS, "status", "notice"})
        self._T_sent = None

    def _draw_overlays(self, names: set[str]) -> None:
        with self._cond:
            reward, goals, status, episode = self._reward, dict(self._goals), self._status, self._episode
            notice = self._notice
        if "notice" in names and notice is not None:
            draw_hud(self.vis[NOTICE_PATH], notice, top=NOTICE_TOP)
        if "reward" in names and reward is not None and self._reward_vis is not None:
            draw_reward_map(self._reward_vis, *reward)
        for which in GOALS:
            if which in names and self.show_goal and self._goal_vis:
                self._move_goal(which, goals[which])
        if "status" in names and status is not None:
            now = time.monotonic()
            if self._hud_vis is not None and now >= self._next_hud:
                self._next_hud = now + 1.0 / HUD_HZ
                value = None if reward is None else reward_at(*reward, status.p_board_ball)
                draw_hud(self._hud_vis, hud_text(status, episode, value))
            if self._arrow_vis is not None:
                for child, T in force_arrow_transforms(status.p_world_pivot, status.f_world_grip).items():
                    path, prefix = self._arrow_messages[child]
                    self.connection.send_packed("set_transform", path, prefix + T.T.astype("<f8").tobytes())
                if not self._arrow_shown:
                    self._arrow_shown = True
                    self._arrow_vis.set_property("visible", True)

    def _move_goal(self, which: str, goal: np.ndarray | None) -> None:
        vis = self._goal_vis[which]
        if goal is not None:
            # The policy's disc sits on the intended goal's, so both show where they agree.
            move_goal(vis, goal, lift=GOAL_HEIGHT if which == "policy_goal" else 0.0)
        # The server keeps every property command it gets: send only the changes.
        if self._goals_shown[which] is not (goal is not None):
            self._goals_shown[which] = goal is not None
            vis.set_property("visible", goal is not None)

    def _send_frame(self, frame: tuple[np.ndarray, np.ndarray]) -> None:
        T = self.scene.T_world_bodies(*frame)
        for i, (path, prefix) in enumerate(self._pose_messages):
            # Bodies that did not move (the arm's base, a resting board) cost nothing.
            if self._T_sent is None or not np.array_equal(T[i], self._T_sent[i]):
                self.connection.send_packed("set_transform", path, prefix + T[i].T.astype("<f8").tobytes())
        self._T_sent = T  # if the answers do not arrive, the redraw that follows forgets it
        if self._trail_vis is not None:
            if self._trail_episode != self._episode:
                self._trail_episode = self._episode
                self._trail.clear()
            xpos, xmat = frame
            R_world_board = xmat[self._board].reshape(3, 3)
            self._trail.append((R_world_board.T @ (xpos[self._ball] - xpos[self._board]))[:2])

    def _stream(self) -> None:
        # At most one frame per period, drift-free; a frame more than a period late (after
        # an idle spell) restarts the schedule, so it is not followed by a burst.
        pacer = Pacer(self.period)
        while True:
            frame, dirty, closing, connected = self._take()
            pacer.tick()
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
            # Frames arriving meanwhile overwrite each other.
            self._closed.wait(max(0.0, pacer.next_due - pacer.clock.now()))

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
            now = time.monotonic()
            if now >= self._next_overlay:
                self._next_overlay = now + self.overlay_period
                if self._trail_vis is not None and len(self._trail) > 1:
                    draw_trail(self._trail_vis, np.array(self._trail))
                if self.status_source is not None and (self._hud_vis is not None or self._arrow_vis is not None):
                    self._status_wanted = True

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
