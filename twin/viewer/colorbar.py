"""The reward map's colour bar: its colour map, its range and what it shows, on the page.

A PNG (Pillow; the gradient is the map's own colour map) on a thin plane under the
camera, just below the heads-up line, so it stays in view however the page is turned::

    [ viridis gradient ................................. ]
    0.00          reward the learner sees (log)        1.00
"""

from __future__ import annotations

import functools
import io

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np

from twin.viewer.hud import HUD_DISTANCE, HUD_PIXELS, HUD_TOP, HUD_WIDTH, range_text
from twin.viewer.scene import COLORBAR_PATH

__all__ = ["COLORBAR_PATH", "colorbar_png", "draw_colorbar", "range_text"]
COLORBAR_PIXELS = (720, 76)  # (width, height): the heads-up line's width
COLORBAR_FONT_SIZE = 22  # [px]
COLORBAR_GAP = 0.004  # [m] between the heads-up line and the bar, at HUD_DISTANCE


@functools.lru_cache(maxsize=1)
def _font():
    from PIL import ImageFont

    return ImageFont.load_default(size=COLORBAR_FONT_SIZE)


def colorbar_png(low: float, high: float, label: str, colormap: str) -> bytes:
    """The bar from ``low`` to ``high`` in ``colormap`` with both bounds and ``label`` under it."""
    import matplotlib
    from PIL import Image, ImageDraw

    w, h = COLORBAR_PIXELS
    image = Image.new("RGB", COLORBAR_PIXELS, (28, 28, 28))
    x0, x1, y0, y1 = 12, w - 12, 8, 34
    ramp = matplotlib.colormaps[colormap](np.linspace(0.0, 1.0, x1 - x0), bytes=True)[:, :3]
    image.paste(Image.fromarray(np.repeat(ramp[None], y1 - y0, axis=0)), (x0, y0))
    draw = ImageDraw.Draw(image)
    font = _font()
    y = (y1 + h) // 2 + 2
    draw.text((x0, y), range_text(low), fill=(255, 255, 255), font=font, anchor="lm")
    draw.text((x1, y), range_text(high), fill=(255, 255, 255), font=font, anchor="rm")
    draw.text((w // 2, y), label, fill=(255, 255, 255), font=font, anchor="mm")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def draw_colorbar(vis: meshcat.Visualizer, low: float, high: float, label: str, colormap: str) -> None:
    """Shows the bar at :data:`COLORBAR_PATH`'s node ``vis`` (under the heads-up line)."""
    width = HUD_WIDTH
    height = width * COLORBAR_PIXELS[1] / COLORBAR_PIXELS[0]
    hud_bottom = HUD_TOP - HUD_WIDTH * HUD_PIXELS[1] / HUD_PIXELS[0] / 2
    texture = g.ImageTexture(g.PngImage(colorbar_png(low, high, label, colormap)))
    material = g.MeshBasicMaterial(map=texture, transparent=True, opacity=0.9, depthTest=False, side=0)
    vis.set_object(g.Box([width, height, 1e-5]), material)
    vis.set_transform(tf.translation_matrix([0.0, hud_bottom - COLORBAR_GAP - height / 2, -HUD_DISTANCE]))
