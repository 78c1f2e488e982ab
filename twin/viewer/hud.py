"""The heads-up line: a short block of text pinned to the top of the page's view.

The line is a PNG (drawn here with Pillow) on a thin plane that is a child of meshcat's
camera, so it stays at the top of the view however the user turns it. It reads, in three
lines that fit a narrow window::

    t  12.35 s | episode 3 | ball +0.123 -0.045 m
    human +0.50 -1.00 | robot +0.10 +0.00
    reward +0.73 | grip 4.1 N

(commands are the (roll, pitch) rates in [-1, 1]; the reward is the map's at the ball).
The viewer draws it at most :data:`HUD_HZ`, and always on an episode's last step.
"""

from __future__ import annotations

import dataclasses
import functools

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np

from twin.viewer.scene import HUD_PATH

__all__ = ["HUD_PATH", "Status", "draw_hud", "hud_lines", "hud_png", "hud_text"]
HUD_DISTANCE = 0.5  # [m] in front of the camera
# [m] at that distance: inside a 45 deg view down to an aspect of 0.65 (500 x 770 px, a
# phone or a narrow window); one 0.5 m line was cut on windows under about 700 px wide.
HUD_WIDTH = 0.26
HUD_PIXELS = (720, 112)  # (width, height) of the text image: three lines
HUD_TOP = 0.165  # [m] above the view's centre at HUD_DISTANCE (the view's top edge is ~0.207)
HUD_FONT_SIZE = 26  # [px]
HUD_LINE_PARTS = (3, 2)  # parts on the first and the second line; the rest on the third
HUD_HZ = 1.0  # most redraws a second [Hz]: each costs the streaming thread a few ms


def range_text(value: float) -> str:
    """A bound of a colour bar or range, short: 0.00, 1.00, -9.9, 902."""
    return f"{value:.2f}" if abs(value) < 10 else f"{value:.3g}" if abs(value) < 1000 else f"{value:.3e}"


@dataclasses.dataclass(frozen=True)
class Status:
    """What the heads-up line and the grip arrow show of one control step.

    Attributes:
        t: Simulated time [s].
        p_board_ball: Ball position (x, y) [m], board frame.
        human_command: The human's (roll, pitch) rate command, in [-1, 1].
        robot_command: The robot's (roll, pitch) rate command, in [-1, 1].
        p_world_pivot: The robot's pivot (its grip on the board) [m], world frame.
        f_world_grip: The robot's grip force on the board [N], world frame.
    """

    t: float
    p_board_ball: np.ndarray
    human_command: np.ndarray
    robot_command: np.ndarray
    p_world_pivot: np.ndarray
    f_world_grip: np.ndarray


def hud_text(
    status: Status, episode: int, reward: float | None, reward_range: tuple[float, float] | None = None
) -> str:
    """The heads-up line of ``status`` in episode ``episode``; ``reward`` None leaves it out,
    ``reward_range`` (the map's (min, max)) follows it."""
    x, y = status.p_board_ball[:2]
    h, r = status.human_command, status.robot_command
    parts = [
        f"t {status.t:6.2f} s",
        f"episode {episode}",
        f"ball {x:+.3f} {y:+.3f} m",
        f"human {h[0]:+.2f} {h[1]:+.2f}",
        f"robot {r[0]:+.2f} {r[1]:+.2f}",
    ]
    if reward is not None:
        shown = f"reward {reward:+.2f}" if abs(reward) < 10 else f"reward {reward:+.1f}"
        if reward_range is not None:
            shown += f" of {range_text(reward_range[0])} to {range_text(reward_range[1])}"
        parts.append(shown)
    parts.append(f"grip {float(np.linalg.norm(status.f_world_grip)):.1f} N")
    return " | ".join(parts)


@functools.lru_cache(maxsize=1)
def _font():
    from PIL import ImageFont

    return ImageFont.load_default(size=HUD_FONT_SIZE)


def hud_lines(text: str) -> list[str]:
    """The heads-up line's text as the three lines it is drawn in (its parts as
    :data:`HUD_LINE_PARTS` say): where, then the commands, then reward and grip."""
    parts = text.split(" | ")
    first, second = HUD_LINE_PARTS
    lines = [parts[:first], parts[first : first + second], parts[first + second :]]
    return [" | ".join(line) for line in lines if line]


def hud_png(text: str) -> bytes:
    """``text`` in white on a dark grey strip, as a grayscale PNG of :data:`HUD_PIXELS`
    (grayscale and light compression: a few milliseconds, on the streaming thread)."""
    import io

    from PIL import Image, ImageDraw

    image = Image.new("L", HUD_PIXELS, 28)
    draw = ImageDraw.Draw(image)
    lines = hud_lines(text)
    font = _font()
    while max(draw.textlength(line, font=font) for line in lines) > HUD_PIXELS[0] - 24 and font.size > 14:
        font = _font_of(font.size - 2)  # a longer line shrinks rather than run off the strip
    draw.multiline_text((12, HUD_PIXELS[1] // 2), "\n".join(lines), fill=255, font=font, anchor="lm", spacing=6)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def draw_hud(vis: meshcat.Visualizer, text: str, top: float = HUD_TOP) -> None:
    """Shows ``text`` as the heads-up line (replacing the last one), ``top`` [m] above the
    view's centre."""
    width, height = HUD_WIDTH, HUD_WIDTH * HUD_PIXELS[1] / HUD_PIXELS[0]
    texture = g.ImageTexture(g.PngImage(hud_png(text)))
    # Front faces only: the box's back face would show the text mirrored through it.
    material = g.MeshBasicMaterial(map=texture, transparent=True, opacity=0.85, depthTest=False, side=0)
    vis.set_object(g.Box([width, height, 1e-5]), material)
    # The camera looks along its -z; the box's +z face (the one the texture reads right on) faces it.
    vis.set_transform(tf.translation_matrix([0.0, HUD_TOP, -HUD_DISTANCE]))


@functools.lru_cache(maxsize=4)
def _font_of(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)
