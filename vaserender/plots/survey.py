"""Survey figures, drawn with Pillow: strengths with intervals, and each measure's partial effect."""

from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np

from vaserender.io import atomic_path
from vaserender.plots.dataset import load_font

INK, PAPER, BAR, GRID, ACCENT, MUTED = (40, 40, 48), (255, 255, 255), (92, 120, 168), (225, 228, 235), (200, 80, 50), (150, 150, 160)
SOURCE_COLOURS = {"random": (92, 120, 168), "evolved": (200, 80, 50), "birkhoff": (80, 150, 90), "control": (150, 90, 170),
                  "map-elites": (210, 150, 40), "file": (110, 110, 110)}


def source_colour(source: str | None) -> tuple[int, int, int]:
    """The colour of an item kind (grey-blue for a kind without its own)."""
    return SOURCE_COLOURS.get(source or "", BAR)


def legend(draw, sources: Sequence[str], *, x: int, y: int) -> None:
    """A row of coloured dots naming the item kinds present (in ``SOURCE_COLOURS`` order, then others)."""
    present = list(dict.fromkeys(sources))
    ordered = [s for s in SOURCE_COLOURS if s in present] + [s for s in present if s not in SOURCE_COLOURS]
    font = load_font(13)
    draw.text((x, y), "items:", fill=INK, font=font)
    x += 50
    for s in ordered:
        draw.ellipse((x, y + 3, x + 9, y + 12), fill=source_colour(s))
        label = s or "unknown"
        draw.text((x + 13, y), label, fill=INK, font=font)
        x += 26 + int(draw.textlength(label, font=font))


def ticks(lo: float, hi: float, count: int = 5) -> np.ndarray:
    """Round tick values covering ``[lo, hi]`` (about ``count`` of them)."""
    span = hi - lo if hi > lo else 1.0
    step = 10 ** math.floor(math.log10(span / count))
    for m in (1, 2, 5, 10):
        if span / (m * step) <= count:
            step *= m
            break
    return np.arange(math.ceil(lo / step) * step, hi + step * 1e-9, step)


def strengths_plot(rows: Sequence[Mapping], path: str | os.PathLike, *, z: float = 1.96) -> None:
    """Items sorted by Plackett–Luce strength, each a dot with a ±z·SE bar, coloured by source."""
    from PIL import Image, ImageDraw

    order = sorted(range(len(rows)), key=lambda k: rows[k]["strength"])
    s = np.array([rows[k]["strength"] for k in order])
    e = np.array([rows[k]["strength_se"] for k in order])
    h_row, left, right, top = 16, 250, 60, 64
    width, height = 900, top + 50 + h_row * max(len(rows), 1)
    img = Image.new("RGB", (width, height), PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((10, 10), f"Plackett-Luce strength (log-odds of being chosen) with {z:g}·SE bars; {len(rows)} items "
                        f"(shown in scored trials)", fill=INK, font=load_font(16))
    legend(draw, [r.get("source", "") for r in rows], x=10, y=32)
    lo, hi = float((s - z * e).min(initial=0)), float((s + z * e).max(initial=0))
    lo, hi = (lo, hi) if hi > lo else (lo - 1, hi + 1)
    scale = (width - left - right) / (hi - lo)
    px = lambda v: left + (v - lo) * scale  # noqa: E731
    draw.line((px(0), top - 10, px(0), height - 30), fill=GRID, width=2)
    for tick in ticks(lo, hi):
        draw.line((px(tick), height - 32, px(tick), height - 28), fill=INK)
        draw.text((px(tick) - 10, height - 26), f"{tick:g}", fill=INK, font=load_font(12))
    draw.text((width - right - 200, height - 14), "strength (log-odds)", fill=INK, font=load_font(11))
    for r, k in enumerate(order):
        y = top + r * h_row + h_row // 2
        colour = source_colour(rows[k].get("source"))
        draw.line((px(s[r] - z * e[r]), y, px(s[r] + z * e[r]), y), fill=colour, width=2)
        draw.ellipse((px(s[r]) - 4, y - 4, px(s[r]) + 4, y + 4), fill=colour)
        draw.text((8, y - 7), f"{rows[k]['image_id'][:28]} ({rows[k]['shown']})", fill=INK, font=load_font(11))
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")


def partial_effects_image(panels: Sequence, *, title: str, x_label: str, y_label: str):
    """One panel per measure: points ``(panel.x, panel.y)`` coloured by item kind, and the
    line through the origin with slope ``panel.slope`` (dashed grey where the weight is 0),
    with axis values, the axis labels, and a legend. Returns a Pillow image."""
    from PIL import Image, ImageDraw

    cols, cw, ch, head = 3, 360, 290, 64
    rows_n = max(1, math.ceil(len(panels) / cols))
    img = Image.new("RGB", (cols * cw, head + rows_n * ch), PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((10, 8), title, fill=INK, font=load_font(16))
    legend(draw, [s for p in panels for s in p.sources], x=10, y=32)
    draw.text((cols * cw - 430, 34), "line: the fitted weight (dashed: weight 0)", fill=INK, font=load_font(12))
    small = load_font(11)
    for k, panel in enumerate(panels):
        x0, y0 = (k % cols) * cw, head + (k // cols) * ch
        draw.text((x0 + 14, y0 + 2), panel.name, fill=INK, font=load_font(14))
        draw.text((x0 + 14, y0 + 20), panel.label, fill=ACCENT if panel.weight else MUTED, font=small)
        l, t, r, b = x0 + 58, y0 + 40, x0 + cw - 14, y0 + ch - 44
        draw.rectangle((l, t, r, b), outline=GRID)
        x, y = np.asarray(panel.x, dtype=float), np.asarray(panel.y, dtype=float)
        xl, xh = (float(x.min()), float(x.max())) if x.size else (-1.0, 1.0)
        yl, yh = (float(y.min()), float(y.max())) if y.size else (-1.0, 1.0)
        xl, xh = (xl, xh) if xh > xl else (xl - 1, xh + 1)
        yl, yh = (yl, yh) if yh > yl else (yl - 1, yh + 1)
        fx = lambda v: l + 6 + (v - xl) / (xh - xl) * (r - l - 12)  # noqa: E731
        fy = lambda v: b - 6 - (v - yl) / (yh - yl) * (b - t - 12)  # noqa: E731
        for tick in ticks(xl, xh, 4):
            draw.line((fx(tick), b, fx(tick), b + 4), fill=INK)
            draw.text((fx(tick) - 8, b + 6), f"{tick:g}", fill=INK, font=small)
        for tick in ticks(yl, yh, 4):
            draw.line((l - 4, fy(tick), l, fy(tick)), fill=INK)
            draw.text((x0 + 12, fy(tick) - 6), f"{tick:g}", fill=INK, font=small)
        draw.text((l + 40, b + 22), x_label, fill=INK, font=small)
        for xv, yv, source in zip(x, y, panel.sources):
            draw.ellipse((fx(xv) - 3, fy(yv) - 3, fx(xv) + 3, fy(yv) + 3), fill=source_colour(source))
        lo, hi = xl, xh
        if panel.slope:  # keep the line inside the panel: yl <= slope * x <= yh
            a, c = sorted((yl / panel.slope, yh / panel.slope))
            lo, hi = max(lo, a), min(hi, c)
        if lo >= hi:
            continue
        line = [(fx(v), fy(panel.slope * v)) for v in (lo, hi)]
        (ax, ay), (bx, by) = line
        colour = ACCENT if panel.weight else MUTED
        if panel.weight:
            draw.line((ax, ay, bx, by), fill=colour, width=2)
        else:
            for s in np.linspace(0, 1, 21)[::2]:
                e = min(s + 0.05, 1)
                draw.line((ax + s * (bx - ax), ay + s * (by - ay), ax + e * (bx - ax), ay + e * (by - ay)), fill=colour, width=2)
    draw.text((cols * cw - 430, 48), f"y: {y_label}", fill=INK, font=load_font(12))
    return img
