"""Characteristic points of vase profiles (SPEC §3, Birkhoff's "significant points").

All functions take 50-node profiles, arrays of shape ``(n, 50)``, and return
per-node arrays of the same shape.

Zero differences (**our choice**): an edge whose radius change, or a node whose
turn, is within a small tolerance of 0 has no sign and is skipped; a point is
placed where the sign differs from the last non-zero sign earlier in the same
segment. So a cylinder or a cone has only its two end points, and rounding noise
on a straight run never creates points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vaserender.core.profile import Profiles

#: |dR| at or below this is "no change of radius" (model units).
RADIUS_TOLERANCE = 1e-9
#: |cross| at or below this is "no turn" (model units squared).
TURN_TOLERANCE = 1e-12


@dataclass(frozen=True, eq=False)
class CharacteristicPoints:
    """Per-node point types, each ``(n, 50)`` bool; ``count`` is their sum (int).

    A node that is both a vertical tangent and an inflection counts twice in ``count``.
    """

    end: np.ndarray
    vertical_tangent: np.ndarray
    inflection: np.ndarray
    corner: np.ndarray

    @property
    def count(self) -> np.ndarray:
        return (
            self.end.astype(np.int64)
            + self.vertical_tangent
            + self.inflection
            + self.corner
        )

    @property
    def n_points(self) -> np.ndarray:
        """``(n,)`` N, the number of characteristic points with multiplicity."""
        return self.count.sum(axis=1)

    @property
    def any(self) -> np.ndarray:
        """``(n, 50)`` bool: the node is a characteristic point of any type."""
        return self.end | self.vertical_tangent | self.inflection | self.corner


def _sign(values: np.ndarray, tolerance: float) -> np.ndarray:
    return np.where(np.abs(values) <= tolerance, 0, np.sign(values)).astype(np.int8)


def _sign_changes(sign: np.ndarray, segment: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """True at entries whose non-zero sign differs from the previous non-zero one in the same segment.

    Args:
        sign: ``(n, k)`` signs in {-1, 0, 1}.
        segment: ``(n, k)`` segment index of each entry.
        allowed: ``(n, k)`` entries that may take part at all.
    """
    live = allowed & (sign != 0)
    k = sign.shape[1]
    index = np.where(live, np.arange(k), -1)
    last = np.maximum.accumulate(index, axis=1)
    previous = np.concatenate([np.full((sign.shape[0], 1), -1), last[:, :-1]], axis=1)
    has_previous = previous >= 0
    prev_clipped = np.maximum(previous, 0)
    prev_sign = np.take_along_axis(sign, prev_clipped, axis=1)
    prev_segment = np.take_along_axis(segment, prev_clipped, axis=1)
    return live & has_previous & (prev_segment == segment) & (prev_sign != sign)


def characteristic_points(profiles: Profiles) -> CharacteristicPoints:
    """Find end points, vertical tangents, inflections and corners of 50-node profiles."""
    if profiles.subdivisions != 1:
        raise ValueError("characteristic points are defined on the 50-node profile (subdivisions=1)")
    r, h, corner = profiles.radius, profiles.height, profiles.corner
    n, m = r.shape
    dr = np.diff(r, axis=1)
    dh = np.diff(h, axis=1)
    curved = profiles.edge_degree >= 2  # (n, m-1): edge lies in a segment of > 2 control points
    edge_segment = np.cumsum(corner[:, : m - 1], axis=1)  # corners at or below an edge's start node

    # Vertical tangent at node e (start of edge e) when dR changes sign.
    changes = _sign_changes(_sign(dr, RADIUS_TOLERANCE), edge_segment, curved)
    vertical = np.zeros((n, m), dtype=bool)
    vertical[:, : m - 1] = changes

    # Turn at inner node j from edges j-1 and j; inflection at node j-1 when its sign changes.
    cross = dr[:, :-1] * dh[:, 1:] - dh[:, :-1] * dr[:, 1:]  # (n, m-2), node j = index + 1
    inner_ok = curved[:, 1:] & ~corner[:, 1 : m - 1]
    flips = _sign_changes(_sign(cross, TURN_TOLERANCE), edge_segment[:, 1:], inner_ok)
    inflection = np.zeros((n, m), dtype=bool)
    inflection[:, : m - 2] = flips  # turn at node j -> point at node j - 1

    end = np.zeros((n, m), dtype=bool)
    end[:, [0, m - 1]] = True
    return CharacteristicPoints(end, vertical, inflection, corner.copy())


def ordered_nodes(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The marked nodes of each row in height order, padded.

    Args:
        mask: ``(n, m)`` bool.

    Returns:
        ``(index, valid)``, each ``(n, p)`` with ``p`` the largest row count (at least
        1): node indices (padding repeats the row's last node) and which entries are real.
    """
    counts = mask.sum(axis=1)
    p = max(int(counts.max()) if mask.size else 0, 1)
    order = np.argsort(~mask, axis=1, kind="stable")[:, :p]
    valid = np.arange(p)[None, :] < counts[:, None]
    last = np.take_along_axis(order, np.maximum(counts - 1, 0)[:, None], axis=1)
    return np.where(valid, order, last), valid
