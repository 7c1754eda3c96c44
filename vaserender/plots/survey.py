"""Survey figures, drawn with Pillow: strengths with intervals, measures against scores."""

from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np

from vaserender.io import atomic_path
from vaserender.plots.dataset import load_font

INK, PAPER, BAR, GRID, ACCENT = (40, 40, 48), (255, 255, 255), (92, 120, 168), (225, 228, 235), (200, 80, 50)
SOURCE_COLOURS = {"random": (92, 120, 168), "evolved": (200, 80, 50), "birkhoff": (80, 150, 90), "control": (150, 90, 170),
                  "map-elites": (210, 150, 40), "file": (110, 110, 110)}


def strengths_plot(rows: Sequence[Mapping], path: str | os.PathLike, *, z: float = 1.96) -> None:
    """Items sorted by Plackett–Luce strength, each a dot with a ±z·SE bar, coloured by source."""
    from PIL import Image, ImageDraw

    order = sorted(range(len(rows)), key=lambda k: rows[k]["strength"])
    s = np.array([rows[k]["strength"] for k in order])
    e = np.array([rows[k]["strength_se"] for k in order])
    h_row, left, right, top = 16, 250, 60, 60
    width, height = 900, top + 40 + h_row * max(len(rows), 1)
    img = Image.new("RGB", (width, height), PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((10, 10), f"Plackett-Luce strength (log scale) with {z:g}·SE bars; {len(rows)} items", fill=INK, font=load_font(16))
    lo, hi = float((s - z * e).min(initial=0)), float((s + z * e).max(initial=0))
    lo, hi = (lo, hi) if hi > lo else (lo - 1, hi + 1)
    scale = (width - left - right) / (hi - lo)
    px = lambda v: left + (v - lo) * scale  # noqa: E731
    draw.line((px(0), top - 10, px(0), height - 30), fill=GRID, width=2)
    for tick in np.linspace(lo, hi, 5):
        draw.text((px(tick) - 15, height - 26), f"{tick:.2g}", fill=INK, font=load_font(12))
    for r, k in enumerate(order):
        y = top + r * h_row + h_row // 2
        colour = SOURCE_COLOURS.get(rows[k].get("source"), BAR)
        draw.line((px(s[r] - z * e[r]), y, px(s[r] + z * e[r]), y), fill=colour, width=2)
        draw.ellipse((px(s[r]) - 4, y - 4, px(s[r]) + 4, y + 4), fill=colour)
        draw.text((8, y - 7), f"{rows[k]['image_id'][:28]} ({rows[k]['shown']})", fill=INK, font=load_font(11))
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")


def measure_score_plot(items: Sequence[Mapping], weights: Mapping[str, float], path: str | os.PathLike, *,
                       target: str = "strength", title: str = "") -> None:
    """One panel per weighted measure: standardised measure (x) against the item's ``target`` (y),
    with a least-squares line and the fitted weight in the panel title."""
    from PIL import Image, ImageDraw

    names = list(weights)
    cols, cw, ch = 3, 320, 240
    rows_n = math.ceil(len(names) / cols)
    img = Image.new("RGB", (cols * cw, 40 + rows_n * ch), PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((10, 10), title or f"standardised measure vs item {target}", fill=INK, font=load_font(16))
    shown = [it for it in items if it.get("shown", 1)]
    y = np.array([it[target] for it in shown], dtype=float)
    for k, name in enumerate(names):
        x0, y0 = (k % cols) * cw, 40 + (k // cols) * ch
        x = np.array([it["standardised"][name] for it in shown], dtype=float)
        draw.text((x0 + 12, y0 + 4), f"{name}: w = {weights[name]:.3g}", fill=INK, font=load_font(13))
        l, t, r, b = x0 + 14, y0 + 26, x0 + cw - 14, y0 + ch - 14
        draw.rectangle((l, t, r, b), outline=GRID)
        if x.size < 2:
            continue
        xl, xh = float(x.min()), float(x.max())
        yl, yh = float(y.min()), float(y.max())
        xh, yh = (xh if xh > xl else xl + 1), (yh if yh > yl else yl + 1)
        fx = lambda v: l + 6 + (v - xl) / (xh - xl) * (r - l - 12)  # noqa: E731
        fy = lambda v: b - 6 - (v - yl) / (yh - yl) * (b - t - 12)  # noqa: E731
        for xv, yv, it in zip(x, y, shown):
            c = SOURCE_COLOURS.get(it.get("source"), BAR)
            draw.ellipse((fx(xv) - 3, fy(yv) - 3, fx(xv) + 3, fy(yv) + 3), fill=c)
        if np.ptp(x) > 0:
            slope, icpt = np.polyfit(x, y, 1)
            draw.line((fx(xl), fy(icpt + slope * xl), fx(xh), fy(icpt + slope * xh)), fill=ACCENT, width=2)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
