"""Pictures for people: measure histograms and contact sheets, drawn with Pillow."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from vaserender.io import atomic_path
from vaserender.core.measures import MEASURE_NAMES

INK, PAPER, BAR, GRID = (40, 40, 48), (255, 255, 255), (92, 120, 168), (225, 228, 235)


def load_font(size: int):
    """Pillow's default font at ``size`` pixels (the unsized bitmap font where FreeType is missing)."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:
        return ImageFont.load_default()


def measure_histograms(vases: Sequence[dict], path: str | os.PathLike, *, bins: int = 20) -> None:
    """A grid of histograms, one per raw measure of ``vases`` (rows with a ``measures`` dict)."""
    from PIL import Image, ImageDraw

    names = list(MEASURE_NAMES)
    cols, cell_w, cell_h = 4, 260, 170
    rows = math.ceil(len(names) / cols)
    img = Image.new("RGB", (cols * cell_w, rows * cell_h), PAPER)
    draw = ImageDraw.Draw(img)
    title, small = load_font(14), load_font(11)
    for k, name in enumerate(names):
        x0, y0 = (k % cols) * cell_w, (k // cols) * cell_h
        values = np.array([v["measures"][name] for v in vases], dtype=float) if vases else np.zeros(0)
        draw.text((x0 + 10, y0 + 6), name, fill=INK, font=title)
        left, top, right, bottom = x0 + 12, y0 + 30, x0 + cell_w - 12, y0 + cell_h - 26
        draw.rectangle((left, top, right, bottom), outline=GRID)
        if values.size:
            lo, hi = float(values.min()), float(values.max())
            counts, _ = np.histogram(values, bins=bins, range=(lo, hi if hi > lo else lo + 1))
            width = (right - left) / bins
            for b, c in enumerate(counts):
                h = (bottom - top) * c / max(counts.max(), 1)
                draw.rectangle((left + b * width + 1, bottom - h, left + (b + 1) * width - 1, bottom), fill=BAR)
            draw.text((left, bottom + 4), f"{lo:.3g}", fill=INK, font=small)
            draw.text((right - 40, bottom + 4), f"{hi:.3g}", fill=INK, font=small)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")


def contact_sheet(
    images: Sequence[str | os.PathLike], labels: Sequence[str], path: str | os.PathLike, *, thumb: int = 160, cols: int = 6
) -> None:
    """A grid of thumbnails with a label under each."""
    from PIL import Image, ImageDraw

    n = max(len(images), 1)
    rows = math.ceil(n / cols)
    pad = 18
    sheet = Image.new("RGB", (min(n, cols) * thumb, rows * (thumb + pad)), PAPER)
    draw = ImageDraw.Draw(sheet)
    font = load_font(11)
    for k, (src, label) in enumerate(zip(images, labels)):
        x, y = (k % cols) * thumb, (k // cols) * (thumb + pad)
        with Image.open(Path(src)) as im:
            im = im.convert("RGBA")
            im.thumbnail((thumb, thumb))
            tile = Image.new("RGBA", (thumb, thumb), PAPER + (255,))
            tile.alpha_composite(im, ((thumb - im.width) // 2, (thumb - im.height) // 2))
        sheet.paste(tile.convert("RGB"), (x, y))
        draw.text((x + 4, y + thumb + 2), label[:26], fill=INK, font=font)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
