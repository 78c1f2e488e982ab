"""The OpenGL backend MuJoCo renders with, checked before MuJoCo is imported.

MuJoCo and dm_control read ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) once, at import, and
refuse an unknown value with an exception there, so a bogus value would stop every command,
also those that render nothing. ``import twin`` calls :func:`choose_backend` first: a value
that cannot render is replaced by MuJoCo's own "disable" and remembered, and a command
that renders calls :func:`require_rendering`, which refuses in one line naming the values
that work.
"""

from __future__ import annotations

import os
from typing import MutableMapping

from twin.errors import RenderingError

# The backends that render on Linux; glfw needs a display.
BACKENDS: tuple[str, ...] = ("egl", "osmesa", "glfw")
DEFAULT_BACKEND = "egl"
# What MuJoCo and dm_control both read as "no rendering".
_DISABLED = ("off", "disable", "disabled", "false", "0")
_HINT = (
    "set MUJOCO_GL to egl (headless, the default), osmesa (software) or glfw (with a display), "
    "and leave PYOPENGL_PLATFORM unset or equal to it"
)
# Carries why to the processes a command starts (a camera's), which inherit "disable".
REFUSED_VARIABLE = "TWIN_OPENGL_REFUSED"
_refused: str | None = None


def choose_backend(environ: MutableMapping[str, str] = os.environ) -> str | None:
    """Sets ``MUJOCO_GL`` (default :data:`DEFAULT_BACKEND`) for MuJoCo's import; a value that
    cannot render is replaced by "disable". Returns why it was replaced, or None."""
    global _refused
    given = environ.setdefault("MUJOCO_GL", DEFAULT_BACKEND)
    backend = given.lower().strip()
    platform = environ.get("PYOPENGL_PLATFORM")
    problem = None
    if backend == "disable" and environ.get(REFUSED_VARIABLE):
        problem = environ[REFUSED_VARIABLE]
    elif backend in _DISABLED:
        problem = f"MUJOCO_GL={given!r} turns rendering off"
    elif backend not in BACKENDS:
        problem = f"MUJOCO_GL={given!r} is not a rendering backend"
    elif backend == "glfw" and not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")):
        problem = "MUJOCO_GL='glfw' needs a display and DISPLAY is not set"
    elif platform is not None and platform.lower().strip() != ("glx" if backend == "glfw" else backend):
        problem = f"PYOPENGL_PLATFORM={platform!r} does not go with MUJOCO_GL={given!r}"
    if problem is not None:
        environ["MUJOCO_GL"], environ[REFUSED_VARIABLE] = "disable", problem
        if platform is not None:
            del environ["PYOPENGL_PLATFORM"]  # PyOpenGL refuses an unknown one at import
    else:
        environ["MUJOCO_GL"] = backend  # dm_control compares it as given: "EGL" would stop it
    _refused = problem
    return problem


def require_rendering(what: str) -> None:
    """Raises :class:`RenderingError` if :func:`choose_backend` turned rendering off.

    Args:
        what: What is about to render, to start the message ("The simulated camera").
    """
    if _refused is not None:
        raise RenderingError(f"{what} needs OpenGL, but {_refused}; {_HINT}.")


def rendering_failed(what: str, exc: BaseException) -> RenderingError:
    """The one-line error of a backend that was accepted but failed to render (osmesa
    without its library, a display that refused a context)."""
    reason = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or type(exc).__name__
    backend = os.environ.get("MUJOCO_GL", DEFAULT_BACKEND)
    return RenderingError(f"{what} could not render with MUJOCO_GL={backend!r} ({reason}); {_HINT}.")
