"""Text on video frames (Pillow): sim time and parts placed on top, the state legend below.

The legend lists only the states that occur in the run and is drawn once per video; the
top line is drawn per frame. Font size follows the frame height, so small test videos stay
legible and the text never covers more than a thin band at the top and bottom.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from trussim.render.style import rgb255

BAND_ALPHA = 170


@lru_cache(maxsize=8)
def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def font_size(height: int) -> int:
    return max(9, round(height / 34))


def _band(draw: ImageDraw.ImageDraw, box: tuple[int, int, int, int]) -> None:
    draw.rectangle(box, fill=(0, 0, 0, BAND_ALPHA))


class Captioner:
    """Draws the caption onto RGB frames of one size."""

    def __init__(self, width: int, height: int,
                 legend: list[tuple[str, list[tuple[str, str]], str]] | None = None):
        """``legend``: rows of (title, [(label, colour)], marker 'o' or 's')."""
        self.width, self.height = width, height
        self.size = font_size(height)
        self.font = font(self.size)
        self.pad = max(2, self.size // 3)
        self.legend = self._legend_layer(legend or [])

    def _legend_layer(self, rows) -> tuple[Image.Image, int] | None:
        rows = [r for r in rows if r[1]]
        if not rows:
            return None
        s, pad = self.size, self.pad
        lines: list[tuple[str, int, list[tuple[str, str, str]]]] = []
        for title, entries, marker in rows:  # wrap each row to the frame width
            indent = self._text_w(title) + 2 * pad
            items: list[tuple[str, str, str]] = []
            x, shown = pad + indent, title
            for label, colour in entries:
                w = s + pad + self._text_w(label) + 2 * pad
                if items and x + w > self.width - pad:
                    lines.append((shown, indent, items))
                    items, x, shown = [], pad + indent, ""
                items.append((label, colour, marker))
                x += w
            lines.append((shown, indent, items))
        line_h = s + pad
        band_h = len(lines) * line_h + pad
        layer = Image.new("RGBA", (self.width, band_h), (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        _band(draw, (0, 0, self.width, band_h))
        white = (235, 235, 235, 255)
        y = pad
        for title, indent, items in lines:
            draw.text((pad, y), title, font=self.font, fill=white)
            x = pad + indent
            for label, colour, marker in items:
                box = (x, y + 1, x + s - 2, y + s - 1)
                fill = (*rgb255(colour), 255)
                if marker == "s":
                    draw.rectangle(box, fill=fill)
                else:
                    draw.ellipse(box, fill=fill)
                x += s + pad
                draw.text((x, y), label, font=self.font, fill=white)
                x += self._text_w(label) + 2 * pad
            y += line_h
        return layer, band_h

    def _text_w(self, text: str) -> int:
        if not text:
            return 0
        left, _, right, _ = self.font.getbbox(text)
        return int(right - left)

    @property
    def top_height(self) -> int:
        return self.size + 2 * self.pad

    @property
    def bottom_height(self) -> int:
        return 0 if self.legend is None else self.legend[1]

    def apply(self, frame: np.ndarray, text: str) -> np.ndarray:
        """``frame`` with the top line ``text`` and the legend drawn on (a new array)."""
        img = Image.fromarray(frame).convert("RGBA")
        layer = Image.new("RGBA", img.size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        _band(draw, (0, 0, self.width, self.top_height))
        draw.text((self.pad, self.pad), text, font=self.font, fill=(255, 255, 255, 255))
        if self.legend is not None:
            legend, h = self.legend
            layer.alpha_composite(legend, (0, self.height - h))
        img.alpha_composite(layer)
        return np.asarray(img.convert("RGB"))
