"""``ViewerOptions``: everything a meshcat view is asked to be, built once at the edge.

The CLI builds one :class:`ViewerOptions` from its arguments and hands it whole to
:func:`twin.viewer.board_viewer` (and a session hands the same one to each of its
viewers). Two presets name the two pages the twin shows:

* ``experimenter`` (the default): everything, the reward map, both goals, the heads-up
  line with the commands, the ball's trail and the grip arrow;
* ``participant``: what a person cooperating with the robot may see: the board, the ball,
  the arm, their own hand and the episode's status, from their own side of the board
  (view ``person``), and nothing of what the robot learns or wants (no reward map, no
  goals, no commands, no heads-up line); when its server ends the page says the session
  is paused, in a participant's words.

The experimenter's page of a live session (:func:`experimenter_page`) listens on
127.0.0.1 whatever the participant's page does, unless its own host opens it: the map and
the goals it shows would unblind a participant who reached it.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import math

from twin.viewer.errors import ViewerError
from twin.viewer.page_status import PARTICIPANT_NOTICE

LOOPBACK = "127.0.0.1"
VIEWS = ("perspective", "top", "side", "person")  # start views (docs/viewer.md, "Camera")


@dataclasses.dataclass(frozen=True)
class ViewerOptions:
    """What a meshcat view shows and where.

    Attributes:
        zmq_url: ``tcp://HOST:PORT`` of a running meshcat-server; None starts one here.
        host: Address the page of a server started here listens on (HTTP and its
            websocket); ``127.0.0.1`` keeps it on this machine, ``0.0.0.0`` opens it to
            every interface. The command socket stays on 127.0.0.1 whatever this says.
        web_port: The page's port of a server started here; None: the first free from 7000.
        keep_open: Keep a server started here (and its page) up after the run, until Ctrl-C.
        reward_map: Draw the reward map the learner sees on the board, with its colour bar.
        goals: Draw the human's intended goal (green) and the policy's goal (blue).
        hud: Draw the heads-up line (time, episode, ball, commands, reward, grip).
        trail: Draw the ball's fading trail on the board.
        grip_arrow: Draw the robot's grip force as an arrow at its pivot.
        status: Draw the episode-status line (:meth:`MeshcatViewer.show_status`).
        collision: Draw the collision geometry (translucent) over the visual meshes.
        contacts: Draw the contact points and their normal-force arrows.
        view: The start view: ``perspective``, ``top`` (the board from above), ``side``
            (the arm from the side) or ``person`` (from the person's edge, the board
            filling the page); the page's buttons switch between them.
        notice: What the page says once the run's server has ended; None: the
            developer's notice (start the next run, the tab shows it).
        rate_hz: Most frames sent per second [Hz].
        overlay_hz: Most updates a second of the trail, the arrows and the contacts [Hz].
        timeout: Longest wait for the server's answer to one command [s].
        retry_interval: Time between attempts to reach a server that went away [s].
    """

    zmq_url: str | None = None
    host: str = LOOPBACK
    web_port: int | None = None
    keep_open: bool = False
    reward_map: bool = True
    goals: bool = True
    hud: bool = True
    trail: bool = True
    grip_arrow: bool = True
    status: bool = True
    collision: bool = False
    contacts: bool = False
    view: str = "perspective"
    notice: str | None = None
    rate_hz: float = 30.0
    overlay_hz: float = 5.0
    timeout: float = 1.0
    retry_interval: float = 1.0

    def __post_init__(self) -> None:
        for name in ("rate_hz", "overlay_hz", "timeout", "retry_interval"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ViewerError(f"{name} must be a finite number > 0; got {value!r}.")
        if self.view not in VIEWS:
            raise ViewerError(f"Unknown view {self.view!r}; valid: {', '.join(VIEWS)}.")
        if self.web_port is not None and not 1 <= int(self.web_port) <= 65535:
            raise ViewerError(f"web_port must be in 1..65535; got {self.web_port!r}.")
        check_host(self.host)

    @classmethod
    def experimenter(cls, **changes) -> ViewerOptions:
        """Everything drawn (the default)."""
        return cls(**changes)

    @classmethod
    def participant(cls, **changes) -> ViewerOptions:
        """The board, ball, arm, the person's own hand and the episode status, from the
        person's side; nothing of the robot's reward map, goals or commands."""
        hidden = dict(reward_map=False, goals=False, hud=False, trail=False, grip_arrow=False, contacts=False)
        return cls(**{**hidden, "status": True, "view": "person", "notice": PARTICIPANT_NOTICE, **changes})

    def replace(self, **changes) -> ViewerOptions:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)


def experimenter_page(options: ViewerOptions, host: str = LOOPBACK) -> ViewerOptions:
    """The experimenter's page beside a participant's: everything ``options`` draw, on a
    server of its own that listens on ``host`` (127.0.0.1 unless the experimenter's own
    option opens it), never on the participant's page's host."""
    return options.replace(zmq_url=None, host=check_host(host), web_port=None, keep_open=False, notice=None)


PRESETS = {"experimenter": ViewerOptions.experimenter, "participant": ViewerOptions.participant}


def preset(name: str, **changes) -> ViewerOptions:
    """The options of preset ``name`` (:data:`PRESETS`) with ``changes``.

    Raises:
        ViewerError: Naming the presets for an unknown ``name``.
    """
    if name not in PRESETS:
        raise ViewerError(f"Unknown viewer preset {name!r}; valid: {', '.join(PRESETS)}.")
    return PRESETS[name](**changes)


def check_host(host: str) -> str:
    """``host`` if it is an IPv4 or IPv6 address or ``localhost``; raises ViewerError otherwise."""
    if host != "localhost":
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise ViewerError(
                f"Invalid meshcat host {host!r}; expected an address of this machine such as "
                f"127.0.0.1 (this machine only, the default), 0.0.0.0 (every interface) or 192.168.1.20."
            ) from None
    return host
