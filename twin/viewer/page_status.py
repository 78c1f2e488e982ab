"""The episode's status in the page itself: HTML over the 3-D view, never text in the scene.

A person at the board must read what to press and that their input was lost, from 2 m.
Text drawn on a panel in the 3-D scene shrinks with the window and is cut off at its
ends, so the status is a block of HTML over the canvas (twin/viewer/server.py draws it):
large type that wraps inside the page, one line per part. The terminal's one line
(:mod:`twin.realtime.episode_status`) becomes the page's lines here::

    episode 2 of 3 |    7 s left | G (or the gamepad's A) when ...
    ->  episode 2 of 3 / 7 s left / G (or the gamepad's A) when ...

The lines reach the page as the ``userData`` of an empty three.js group at
:data:`PAGE_STATUS_PATH`, sent with meshcat's own ``set_object``: the server keeps the
latest one per path (a ``set_property`` would be kept each time) and gives it to a page
that connects later; the page reads it as the command arrives. The page's notice when
the run's server ends (:data:`PAGE_NOTICE_PATH`) is sent the same way, so a
participant's page says what a participant may be told.
"""

from __future__ import annotations

import uuid

import umsgpack

PAGE_PATH = "/twin_page"  # the page's own nodes; deleted with each new scene (scene.OWNED_PATHS)
PAGE_STATUS_PATH = f"{PAGE_PATH}/status"
PAGE_NOTICE_PATH = f"{PAGE_PATH}/notice"
PAUSED_WORDS = "The session is paused; the experimenter will continue it."
FINISHED_WORDS = "The session is finished: thank you."
# What a participant's page says when its server ends without a word from the session
# (a killed run): the session is paused, as far as the person at the board is concerned.
PARTICIPANT_NOTICE = PAUSED_WORDS


def page_lines(text: str) -> list[str]:
    """The page's lines of a status ``text``: one per ``" | "`` part (the countdown and
    the prompt apart), the episode ahead of what to press, and the text's own newlines."""
    lines: list[str] = []
    for raw in text.splitlines():
        for part in raw.split(" | "):
            where, colon, rest = part.partition(": ")
            if colon and where.startswith(("episode ", "validation episode", "the input was lost")):
                lines += [where.strip(), rest.strip()]
            elif part.strip():
                lines.append(part.strip())
    return lines


def _group_command(path: str, user_data: dict) -> tuple[str, bytes]:
    """(path, msgpack of a ``set_object`` of an empty group carrying ``user_data``)."""
    object_json = {
        "metadata": {"version": 4.5, "type": "Object"},
        "geometries": [],
        "materials": [],
        "object": {"uuid": str(uuid.uuid1()), "type": "Group", "userData": user_data},
    }
    lowered = f"/meshcat{path}"
    return lowered, umsgpack.packb({"type": "set_object", "path": lowered, "object": object_json})


def status_command(text: str, progress: float | None = None) -> tuple[str, bytes]:
    """The command that shows ``text`` (and a bar for ``progress`` in [0, 1]) on the page."""
    return _group_command(PAGE_STATUS_PATH, {"lines": page_lines(text), "progress": progress})


def notice_command(text: str) -> tuple[str, bytes]:
    """The command that sets what the page says once the run's server has ended."""
    return _group_command(PAGE_NOTICE_PATH, {"text": text})


def delete_command(path: str) -> tuple[str, bytes]:
    """The command that removes one of the page's nodes (the page then hides it)."""
    lowered = f"/meshcat{path}"
    return lowered, umsgpack.packb({"type": "delete", "path": lowered})


class PageStatus:
    """The page's status and notice of one viewer, sent by its streaming thread.

    Args:
        connection: Where the commands go (a :class:`twin.viewer.MeshcatConnection`).
        shown: Whether this page shows the status at all (``ViewerOptions.status``).
        notice: What the page says when its server ends; None: the page's own notice.
    """

    def __init__(self, connection, shown: bool, notice: str | None) -> None:
        self.connection, self.shown, self.notice = connection, shown, notice

    def draw(self, changed: set[str], values: dict) -> None:
        """Sends the status (``page_status``: (text, progress) or None) and the notice
        (``notice``) where they are in ``changed``."""
        if "page_status" in changed and self.shown:
            shown = values.get("page_status")
            self.connection.send_packed("set_object" if shown else "delete",
                                        *(status_command(*shown) if shown else delete_command(PAGE_STATUS_PATH)))
        notice = values.get("notice", self.notice)
        if "notice" in changed and notice is not None:
            self.connection.send_packed("set_object", *notice_command(notice))
