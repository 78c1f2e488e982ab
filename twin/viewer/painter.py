"""``OverlayPainter``: what a live view draws over the scene, on the streaming thread.

The overlays a :class:`twin.viewer.MeshcatViewer` was handed (the reward map and its
colour bar, the two goals, the heads-up line, the grip arrow, the contacts) arrive as
named values (:data:`OVERLAYS`); :meth:`OverlayPainter.draw` sends those that changed,
:meth:`OverlayPainter.after_frame` keeps the ball's trail and draws it at most
``overlay_hz``. It only ever runs on the viewer's streaming thread, so it needs no lock.
"""

from __future__ import annotations

import collections
import time

import meshcat
import mujoco
import numpy as np

from twin.errors import UnknownNameError
from twin.viewer.colorbar import COLORBAR_PATH, draw_colorbar
from twin.viewer.contacts import CONTACTS_PATH, ContactSizes, draw_contacts
from twin.viewer.hud import HUD_HZ, HUD_PATH, draw_hud, hud_text
from twin.viewer.options import ViewerOptions
from twin.viewer.overlays import (
    GOAL_HEIGHT,
    REWARD_COLORMAP,
    draw_force_arrow,
    draw_goal_marker,
    draw_policy_goal_marker,
    draw_reward_map,
    draw_trail,
    force_arrow_transforms,
    move_goal,
    reward_at,
    value_range,
)
from twin.viewer.scene import ROOT, Scene

TRAIL_POINTS = 60  # frames the ball's trail keeps (2 s at 30 Hz)
GOALS = ("goal", "policy_goal")
# The values a viewer hands its painter: reward (values, extent, label); goal and
# policy_goal (x, y) [m] or None; status (Status, episode, last step); contacts
# (points, forces).
OVERLAYS = ("reward", *GOALS, "status", "contacts")


def pose_message_prefix(path: str) -> tuple[str, bytes]:
    """(path, msgpack bytes of a set_transform command up to its matrix's 128 bytes).

    The matrix goes as a msgpack extension 0x18, which meshcat's msgpack-lite decodes to
    a Float64Array (its ``Matrix4.fromArray`` takes one): the 16 column-major float64s
    are then one copy, not 16 packed floats. umsgpack puts an extension's data last, so
    packing once with a placeholder gives everything in front of it.
    """
    import umsgpack

    placeholder = bytes(16 * 8)
    packed = umsgpack.packb({"type": "set_transform", "path": path, "matrix": umsgpack.Ext(0x18, placeholder)})
    assert packed.endswith(placeholder)
    return path, packed[: -len(placeholder)]


class OverlayPainter:
    """Draws a live view's overlays as ``options`` ask, on ``vis``.

    Args:
        vis: The visualizer the scene is drawn in (its window a
            :class:`twin.viewer.MeshcatConnection`).
        scene: The drawn scene.
        options: What to show.
        overlay_body: Body whose frame carries the board's overlays (its z = 0 plane is the top).
        ball_body: The body whose trail is drawn.

    Raises:
        UnknownNameError: If ``overlay_body`` or ``ball_body`` is needed and not drawn.
    """

    def __init__(
        self, vis: meshcat.Visualizer, scene: Scene, options: ViewerOptions, overlay_body: str, ball_body: str
    ) -> None:
        model = scene.model
        self.options = options
        self.connection = vis.window
        drawn = [model.body(b).name for b in scene.body_ids]
        self.board = self.ball = -1
        if options.reward_map or options.goals or options.trail:
            self.board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, overlay_body)
            if self.board not in scene.body_ids:
                raise UnknownNameError("overlay body", overlay_body, drawn)
        if options.trail:
            self.ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ball_body)
            if self.ball not in scene.body_ids:
                raise UnknownNameError("ball body", ball_body, drawn)
        board = scene.body_path(self.board) if self.board >= 0 else None
        self.reward_vis = vis[f"{board}/reward_map"] if board and options.reward_map else None
        self.colorbar_vis = vis[COLORBAR_PATH] if options.reward_map else None
        self.goal_vis = {name: vis[f"{board}/{name}"] for name in GOALS} if board and options.goals else {}
        self.trail_vis = vis[f"{board}/trail"] if board and options.trail else None
        self.hud_vis = vis[HUD_PATH] if options.hud else None
        self.arrow_vis = vis[f"{ROOT}/grip_force"] if options.grip_arrow else None
        self.contacts_vis = vis[f"{ROOT}/{CONTACTS_PATH}"] if options.contacts else None
        self.contact_sizes = ContactSizes.of_board(model, overlay_body, ball_body)
        self.arrow_messages = {
            child: pose_message_prefix((self.arrow_vis[child] if child else self.arrow_vis).path.lower())
            for child in ("", "shaft", "head")
        } if self.arrow_vis is not None else {}
        self.arrow_shown = False
        self.goals_shown: dict[str, bool | None] = dict.fromkeys(GOALS)
        self.overlay_period = 1.0 / options.overlay_hz
        self.next_hud = self.next_overlay = 0.0
        self.trail: collections.deque[np.ndarray] = collections.deque(maxlen=TRAIL_POINTS)
        self.trail_episode = 0

    @property
    def reads_status(self) -> bool:
        """Whether anything drawn reads the watched environment's status."""
        return self.hud_vis is not None or self.arrow_vis is not None

    def draw_static(self) -> None:
        """Draws the markers once per scene (hidden until their first value)."""
        self.goals_shown = dict.fromkeys(GOALS)
        self.next_hud = 0.0
        if self.goal_vis:
            draw_goal_marker(self.goal_vis["goal"])
            draw_policy_goal_marker(self.goal_vis["policy_goal"])
        if self.arrow_vis is not None:
            draw_force_arrow(self.arrow_vis)
            self.arrow_vis.set_property("visible", False)  # until the first status
            self.arrow_shown = False

    def draw(self, changed: set[str], values: dict) -> None:
        """Sends the overlays named in ``changed``, from ``values`` (the latest of each)."""
        if "contacts" in changed and values.get("contacts") is not None and self.contacts_vis is not None:
            draw_contacts(self.contacts_vis, *values["contacts"], self.contact_sizes)
        reward = values.get("reward")
        if "reward" in changed and reward is not None and self.reward_vis is not None:
            draw_reward_map(self.reward_vis, reward[0], reward[1])
            if self.colorbar_vis is not None:
                draw_colorbar(self.colorbar_vis, *value_range(reward[0]), reward[2], REWARD_COLORMAP)
        for which in GOALS:
            if which in changed and self.goal_vis:
                self._move_goal(which, values.get(which))
        if "status" in changed and values.get("status") is not None:
            self._draw_status(*values["status"], reward)

    def _draw_status(self, status, episode: int, last: bool, reward) -> None:
        now = time.monotonic()
        if self.hud_vis is not None and (last or now >= self.next_hud):
            self.next_hud = now + 1.0 / HUD_HZ
            value = None if reward is None else reward_at(reward[0], reward[1], status.p_board_ball)
            bounds = None if reward is None else value_range(reward[0])
            draw_hud(self.hud_vis, hud_text(status, episode, value, bounds))
        if self.arrow_vis is not None:
            for child, T in force_arrow_transforms(status.p_world_pivot, status.f_world_grip).items():
                path, prefix = self.arrow_messages[child]
                self.connection.send_packed("set_transform", path, prefix + T.T.astype("<f8").tobytes())
            if not self.arrow_shown:
                self.arrow_shown = True
                self.arrow_vis.set_property("visible", True)

    def _move_goal(self, which: str, goal: np.ndarray | None) -> None:
        vis = self.goal_vis[which]
        if goal is not None:
            # The policy's disc sits on the intended goal's, so both show where they agree.
            move_goal(vis, goal, lift=GOAL_HEIGHT if which == "policy_goal" else 0.0)
        # The server keeps every property command it gets: send only the changes.
        if self.goals_shown[which] is not (goal is not None):
            self.goals_shown[which] = goal is not None
            vis.set_property("visible", goal is not None)

    def after_frame(self, frame: tuple[np.ndarray, np.ndarray, int] | None) -> set[str]:
        """Keeps the ball's trail point of ``frame`` (xpos, xmat, episode); at most
        ``overlay_hz`` draws the trail and returns the values due from the loop again
        (``status``, ``contacts``)."""
        if frame is not None and self.trail_vis is not None:
            xpos, xmat, episode = frame
            if self.trail_episode != episode:
                self.trail_episode = episode
                self.trail.clear()
            R_world_board = xmat[self.board].reshape(3, 3)
            self.trail.append((R_world_board.T @ (xpos[self.ball] - xpos[self.board]))[:2])
        now = time.monotonic()
        if now < self.next_overlay:
            return set()
        self.next_overlay = now + self.overlay_period
        if self.trail_vis is not None and len(self.trail) > 1:
            draw_trail(self.trail_vis, np.array(self.trail))
        due = {"status"} if self.reads_status else set()
        if self.contacts_vis is not None:
            due.add("contacts")
        return due
