"""Pictures of a MAP-Elites run, drawn with Pillow: the archive heat map and a contact sheet.

Both functions return a ``PIL.Image.Image`` and write nothing; the commands save
them through :mod:`vaserender.io`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from vaserender.core.genotype import Genotypes
from vaserender.plots.dataset import load_font
from vaserender.core.profile import HEIGHT, profiles
from vaserender.search.map_elites import MapElitesResult

# A perceptually ordered ramp (dark blue -> teal -> yellow), interpolated linearly.
_RAMP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=np.float64)
_EMPTY = (225, 225, 225)


def _colour(t: float) -> tuple[int, int, int]:
    t = float(np.clip(t, 0.0, 1.0)) * (len(_RAMP) - 1)
    i = min(int(t), len(_RAMP) - 2)
    c = _RAMP[i] + (t - i) * (_RAMP[i + 1] - _RAMP[i])
    return tuple(int(round(v)) for v in c)


def heatmap_image(
    grid: np.ndarray,
    *,
    x_name: str,
    y_name: str,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    title: str = "",
    cell_px: int = 32,
):
    """Heat map of ``grid`` ``(cx, cy)`` (objective per cell, NaN empty): x right, y up."""
    from PIL import Image, ImageDraw

    grid = np.asarray(grid, dtype=np.float64)
    if grid.ndim != 2:
        raise ValueError(f"grid must be 2-D, got shape {grid.shape}")
    cx, cy = grid.shape
    left, top, bar = 70, 60, 70
    width, height = left + cx * cell_px + bar + 60, top + cy * cell_px + 60
    img = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(img)
    font, small = load_font(14), load_font(11)
    filled = grid[np.isfinite(grid)]
    lo, hi = (float(filled.min()), float(filled.max())) if filled.size else (0.0, 1.0)
    span = hi - lo if hi > lo else 1.0
    for i in range(cx):
        for j in range(cy):
            v = grid[i, j]
            colour = _EMPTY if not np.isfinite(v) else _colour((v - lo) / span)
            x0, y0 = left + i * cell_px, top + (cy - 1 - j) * cell_px
            draw.rectangle([x0, y0, x0 + cell_px - 1, y0 + cell_px - 1], fill=colour, outline="white")
    x_end, y_end = left + cx * cell_px, top + cy * cell_px
    draw.rectangle([left - 1, top - 1, x_end, y_end], outline="black")
    draw.text((8, 8), title, fill="black", font=font)
    for k in range(5):  # axis ticks
        f = k / 4
        draw.text((left + f * cx * cell_px - 10, y_end + 4), f"{x_range[0] + f * (x_range[1] - x_range[0]):.2g}", fill="black", font=small)
        draw.text((8, y_end - f * cy * cell_px - 7), f"{y_range[0] + f * (y_range[1] - y_range[0]):.2g}", fill="black", font=small)
    draw.text((left + cx * cell_px // 2 - 40, y_end + 22), x_name, fill="black", font=font)
    draw.text((8, top - 24), y_name, fill="black", font=font)
    bx = x_end + 25  # colour bar
    for k in range(cy * cell_px):
        draw.line([bx, y_end - k, bx + 16, y_end - k], fill=_colour(k / max(cy * cell_px - 1, 1)))
    draw.rectangle([bx, top, bx + 16, y_end], outline="black")
    draw.text((bx + 20, top - 4), f"{hi:.3g}", fill="black", font=small)
    draw.text((bx + 20, y_end - 10), f"{lo:.3g}", fill="black", font=small)
    draw.text((bx - 6, y_end + 22), "empty", fill=(120, 120, 120), font=small)
    draw.rectangle([bx + 30, y_end + 24, bx + 42, y_end + 36], fill=_EMPTY, outline="black")
    return img


def archive_heatmap(result: MapElitesResult, *, title: str = ""):
    """Heat map of a MAP-Elites archive's best objective per cell over its first two descriptors.

    An archive over one descriptor is drawn as a single row.
    """
    params = result.params
    names, ranges = params.descriptors, params.ranges
    two = len(names) > 1
    dims = (0, 1) if two else (0, 0)
    return heatmap_image(result.objective_grid(dims), x_name=names[0], y_name=names[1] if two else "",
                         x_range=ranges[0], y_range=ranges[1] if two else (0.0, 1.0), title=title)


def contact_sheet_image(
    genotypes: Genotypes,
    labels: Sequence[str],
    *,
    columns: int = 5,
    cell_px: int = 180,
    title: str = "",
):
    """A grid of filled profile silhouettes (the outline of the surface of revolution).

    Every vase is drawn at one scale (height 5 = the same pixels), base down, with its
    label under it.
    """
    from PIL import Image, ImageDraw

    n = len(genotypes)
    if len(labels) != n:
        raise ValueError(f"{n} vases but {len(labels)} labels")
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    rows = max(1, -(-n // columns))
    head = 30 if title else 0
    label_px = 34
    img = Image.new("RGB", (columns * cell_px, head + rows * (cell_px + label_px)), "white")
    draw = ImageDraw.Draw(img)
    font = load_font(12)
    if title:
        draw.text((8, 8), title, fill="black", font=font)
    p = profiles(genotypes, subdivisions=4) if n else None
    scale = (cell_px - 20) / HEIGHT
    for k in range(n):
        r, h = p.radius[k], p.height[k]
        cx = (k % columns) * cell_px + cell_px / 2
        base = head + (k // columns) * (cell_px + label_px) + cell_px - 10
        right = [(cx + ri * scale, base - hi * scale) for ri, hi in zip(r, h)]
        left = [(cx - ri * scale, base - hi * scale) for ri, hi in zip(r[::-1], h[::-1])]
        draw.polygon(right + left, fill=(70, 90, 120), outline=(20, 30, 50))
        for j, line in enumerate(str(labels[k]).split("\n")[:2]):
            draw.text(((k % columns) * cell_px + 6, base + 6 + 14 * j), line, fill="black", font=font)
    return img
