"""A set of points that spreads over the range of a larger one (farthest-point order)."""

from __future__ import annotations

import numpy as np


def spanning_indices(points: np.ndarray, count: int) -> np.ndarray:
    """``(count,)`` rows of ``points`` ``(m, k)`` that spread over its range.

    Starts from the row nearest the mean, then repeatedly takes the row farthest from
    all rows taken so far (Euclidean distance).
    """
    if not 1 <= count <= len(points):
        raise ValueError(f"count must be in 1..{len(points)}, got {count}")
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    nearest = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(chosen)
