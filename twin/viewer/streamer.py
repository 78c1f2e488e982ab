"""``MeshcatViewer``: streams a running episode to meshcat beside the control loop.

The viewer is four parts, one concern each: the :class:`twin.viewer.scene.Scene` (drawn
once, then moved by body poses alone), the :class:`twin.viewer.painter.OverlayPainter`
(reward map, goals, trail, heads-up line, grip arrow, contacts), the
:class:`twin.viewer.page_status.PageStatus` (the person's status, HTML in the page) and
the :class:`twin.viewer.stream.FrameStream` (the connection: a one-frame slot a daemon
thread sends at up to ``rate_hz``, reconnecting and redrawing after a server's absence).
This class is the control loop's side: each step only copies the bodies' poses into the
slot (a few microseconds).

The heads-up line, the ball's trail and the grip force arrow change at most
``overlay_hz``: the thread asks for a :class:`twin.viewer.hud.Status` when one is due,
and the control loop's next step reads it from the watched environment (:meth:`watch`).
"""

from __future__ import annotations

from typing import Callable

import meshcat
import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco

from twin.errors import UnknownNameError
from twin.viewer.connection import MeshcatConnection
from twin.viewer.contacts import read_contacts
from twin.viewer.errors import ViewerError
from twin.viewer.hud import Status
from twin.viewer.options import ViewerOptions
from twin.viewer.overlays import REWARD_LABEL, check_extent, check_reward_values
from twin.viewer.page_status import FINISHED_WORDS, PAUSED_WORDS, PageStatus
from twin.viewer.painter import GOALS, OVERLAYS, OverlayPainter, pose_message_prefix
from twin.viewer.scene import Scene
from twin.viewer.stream import FrameStream, StreamStats

__all__ = ["MeshcatViewer", "StreamStats", "env_status"]

GoalSource = Callable[[], "np.ndarray | None"]
StatusSource = Callable[[], Status]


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


class MeshcatViewer:
    """Shows the twin in meshcat, live; a :class:`twin.observers.StepObserver`.

    Args:
        model: The MuJoCo model of the physics that will be observed.
        options: What to show and where (:class:`twin.viewer.ViewerOptions`; its presets
            ``experimenter`` and ``participant``).
        goal_source: Returns the intended goal (x, y) [m] in the board frame, or None;
            polled by the streaming thread, once a frame sent, when ``options.goals``.
        overlay_body: Body whose frame carries the overlays (its z = 0 plane is the top).
        ball_body: The body whose trail is drawn.
        camera: Name of a model camera to view from; None: MuJoCo's default free camera.
        target: World point [m] the view looks at; see :class:`twin.viewer.scene.Scene`.

    Raises:
        ViewerError: If the server cannot be started or reached.
        UnknownNameError: If ``overlay_body`` or ``camera`` is not in the model.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        options: ViewerOptions = ViewerOptions(),
        *,
        goal_source: GoalSource | None = None,
        overlay_body: str = "board",
        ball_body: str = "ball",
        camera: str | None = None,
        target: np.ndarray | None = None,
    ) -> None:
        if not isinstance(options, ViewerOptions):
            raise ViewerError(f"options must be a twin.viewer.ViewerOptions; got {type(options).__name__}.")
        self.options = options
        self.scene = Scene(model, camera=camera, target=target, collision=options.collision, view=options.view)
        self.goal_source = goal_source
        self.status_source: StatusSource | None = None
        self._t_last: float | None = None  # [s] the last step's time (watch)
        self.connection = MeshcatConnection(
            options.zmq_url, timeout=options.timeout, host=options.host, web_port=options.web_port
        )
        self.vis = meshcat.Visualizer(window=self.connection)
        try:
            self.overlays = OverlayPainter(self.vis, self.scene, options, overlay_body, ball_body)
            self.page = PageStatus(self.connection, options.status, options.notice)
            self._pose_messages = [pose_message_prefix(self.vis[path].path.lower()) for path in self.scene.body_paths]
            self._T_sent: np.ndarray | None = None  # the thread's: the poses the server has
            self._goal: np.ndarray | None = None  # the thread's: goal_source's last answer
            self._episode = 0
            self._stepped = False  # a step since the last reset
            self._status_wanted = self._contacts_wanted = False
            self.stream = FrameStream(self.connection, self._send_round, options.rate_hz, options.retry_interval)
            self._draw_all({})
        except (ViewerError, UnknownNameError):
            self.connection.close()
            raise
        self.stream.start()

    @property
    def web_url(self) -> str:
        """The page that shows the twin."""
        return self.connection.web_url

    @property
    def stats(self) -> StreamStats:
        return self.stream.stats

    # -- the control loop's side: quick, never blocks on the server ---------------------

    def watch(self, env) -> None:
        """Reads the heads-up line's and the grip arrow's numbers from ``env`` (a
        :func:`twin.load` environment) from now on, and draws them on its episodes' last step."""
        self.status_source = env_status(env)
        # dm_control keeps the episode's length private; without it only close() draws the last step.
        steps = getattr(env, "_step_limit", None)  # control steps per episode
        dt = float(env.control_timestep())
        self._t_last = (float(steps) - 0.5) * dt if steps is not None and np.isfinite(steps) else None

    def show_start(self, physics: dm_mujoco.Physics) -> None:
        """Shows ``physics`` as it stands without starting an episode. A live session calls
        it after the episode's reset and before asking the person for ready, so the ready
        screen shows the reset scene (the ball at its start), not the model before a reset."""
        d = physics.data.ptr
        self.stream.put((d.xpos.copy(), d.xmat.copy(), self._episode))

    def on_reset(self, physics: dm_mujoco.Physics) -> None:
        if self._stepped:
            # Only a reset after steps starts a new episode: a learner's resets with no
            # step between them numbered the line past the recordings on disk.
            self._episode += 1  # the thread starts a new trail
        self._status_wanted = True
        self._contacts_wanted = self.options.contacts
        self.on_step(physics)
        self._stepped = False  # the reset's own frame is no step

    def on_step(self, physics: dm_mujoco.Physics) -> None:
        d = physics.data.ptr
        frame = (d.xpos.copy(), d.xmat.copy(), self._episode)
        self._stepped = True
        # Read only when the thread asked for one (at most overlay_hz): a few microseconds.
        last = self._t_last is not None and physics.data.time >= self._t_last
        values = {}
        if (self._status_wanted or last) and self.status_source is not None:
            self._status_wanted = False
            values["status"] = (self.status_source(), self._episode, last)
        # Contacts too, only when asked for and due: with them off this costs one attribute read.
        if self._contacts_wanted:
            self._contacts_wanted = False
            values["contacts"] = read_contacts(physics.model.ptr, d)
        self.stream.put(frame, **values)

    def set_reward_map(self, values: np.ndarray, extent: np.ndarray, label: str = REWARD_LABEL) -> None:
        """Shows a reward map on the board (if ``options.reward_map``), coloured from its
        minimum to its maximum, with a colour bar giving that range and ``label``.

        Args:
            values: Reward at each cell centre, (nx, ny); cell [i, j] is the i-th along x.
                Give what the learner sees (a session's rescaled map), so the colours are
                the policy's reward.
            extent: [[x_min, x_max], [y_min, y_max]] the cells cover [m], board frame.
            label: What the values are, under the colour bar.
        """
        if not self.options.reward_map:
            return
        self.stream.put(reward=(check_reward_values(values), check_extent(extent), str(label)))

    def set_goal(self, p_board_goal: np.ndarray | None, which: str = "goal") -> None:
        """Shows a goal marker at (x, y) [m] in the board frame, or hides it for None.

        Args:
            which: "goal", the human's intended goal (green), or "policy_goal" (blue).
        """
        if which not in GOALS:
            raise UnknownNameError("goal marker", which, GOALS)
        if not self.options.goals:
            return
        goal = None if p_board_goal is None else np.array(p_board_goal, dtype=float)[:2]
        self.stream.put(**{which: goal})

    def set_policy_goal(self, p_board_goal: np.ndarray | None) -> None:
        """Shows the policy's goal (x, y) [m] in the board frame (blue), or hides it for None."""
        self.set_goal(p_board_goal, "policy_goal")

    def show_status(self, text: str | None, progress: float | None = None) -> None:
        """Shows the episode's status in large type over the bottom of the page (HTML, not
        in the 3-D scene: :mod:`twin.viewer.page_status`), on every preset that has
        ``options.status`` (the participant's page too); None hides it.

        For the person at the board: "episode 2 of 10", a countdown ("7 s left"), "the
        robot is learning" with ``progress``, what to press, "input lost". The parts of a
        terminal line (``" | "`` between them) and its newlines are lines of their own.
        Call it from any thread; it costs the caller nothing (the streaming thread sends it).

        Args:
            text: The status, or None to hide it.
            progress: A share in [0, 1] drawn as a bar under the text; None: no bar.

        Raises:
            ViewerError: For a ``progress`` that is not a finite number in [0, 1].
        """
        if progress is not None and not (np.isfinite(progress) and 0.0 <= progress <= 1.0):
            raise ViewerError(f"progress must be a share in [0, 1] or None; got {progress!r}.")
        if not self.options.status:
            return
        self.stream.put(page_status=None if text is None else (str(text), None if progress is None else float(progress)))

    def show_end(self, finished: bool) -> None:
        """Tells the person that the session is paused (the experimenter will continue it)
        or finished, in a participant's words, as the status and as the page's notice once
        its server ends; the terminal keeps the developer's words. Call it before :meth:`close`."""
        words = FINISHED_WORDS if finished else PAUSED_WORDS
        self.show_status(words)
        if self.options.notice is not None:
            self.stream.put(notice=words)

    def flush(self, timeout: float = 5.0) -> bool:
        """Waits until everything handed over so far was sent (or dropped); True if so."""
        return self.stream.flush(timeout)

    def close(self) -> None:
        """Sends the last frame and heads-up line (if the server answers), stops the thread
        and the server. Call it after the loop: it reads the watched environment once more."""
        if self.status_source is not None and self.stream.stats.published:
            self.stream.put(status=(self.status_source(), self._episode, True))
        self.stream.close()
        self.connection.close()

    # -- the streaming thread -----------------------------------------------------------

    def _draw_all(self, values: dict) -> None:
        with self.connection.batch():
            self.scene.draw(self.vis)
            self.overlays.draw_static()
            self.overlays.draw(set(OVERLAYS), values)
            self.page.draw({"page_status", "notice"}, values)
        self._T_sent = None

    def _send_round(self, frame, changed: set[str], values: dict, redraw: bool) -> None:
        if self.options.goals and self.goal_source is not None:
            # Polled here, not on the loop's thread: a goal a frame old is drawn the same.
            goal = self.goal_source()
            if not _same_goal(goal, self._goal):
                self._goal = None if goal is None else np.array(goal, dtype=float)[:2]
                changed = changed | {"goal"}
            values["goal"] = self._goal  # the source's goal wins over a set_goal, as each step's did
        if redraw:
            self._draw_all(values)
        with self.connection.batch():
            if changed and not redraw:
                self.overlays.draw(changed, values)
                self.page.draw(changed, values)
            if frame is not None:
                self._send_frame(frame)
            due = self.overlays.after_frame(frame)
            if "status" in due and self.status_source is not None:
                self._status_wanted = True
            if "contacts" in due:
                self._contacts_wanted = True

    def _send_frame(self, frame: tuple[np.ndarray, np.ndarray, int]) -> None:
        T = self.scene.T_world_bodies(frame[0], frame[1])
        for i, (path, prefix) in enumerate(self._pose_messages):
            # Bodies that did not move (the arm's base, a resting board) cost nothing.
            if self._T_sent is None or not np.array_equal(T[i], self._T_sent[i]):
                self.connection.send_packed("set_transform", path, prefix + T[i].T.astype("<f8").tobytes())
        self._T_sent = T  # if the answers do not arrive, the redraw that follows forgets it


def _same_goal(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(np.asarray(a, dtype=float)[:2], b))
