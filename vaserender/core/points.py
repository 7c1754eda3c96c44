"""Characteristic points of vase profiles (SPEC §3, Birkhoff's "significant points").

All functions take 50-node profiles, arrays of shape ``(n, 50)``, and return
per-node arrays of the same shape.

Zero differences (SPEC §3): an edge's radius change, or a node's turn, that is within
:data:`ZERO_TOLERANCE` of 0 has no sign and is skipped; each signed edge (turn) is
compared with the next signed one in the same segment, and a change between signed
entries ``a < b`` is one point, placed by ``a``: a vertical tangent at the node after
edge ``a``, an inflection at the node of turn ``a``. So a cylinder or a cone has only
its two end points, an exactly symmetric waist is one vertical tangent, and rounding
noise on a straight run never creates points.

**Our choice**: SPEC's "within 1e-10 relative to the largest" is read against the
vase's scale, not against the largest difference (on a cylinder every difference is
rounding noise, so the largest one is noise too): a radius change is zero when
``|dR| <= 1e-10 * L`` and a turn when ``|cross| <= 1e-10 * L**2``, with ``L`` the
vase's longest edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vaserender.core.profile import Profiles

#: Relative size below which a radius change or a turn has no sign (SPEC §3).
ZERO_TOLERANCE = 1e-10


@dataclass(frozen=True, kw_only=True, eq=False)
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
        """``(n, 50)`` int: how many point types each node has."""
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

    def listed(self) -> tuple[np.ndarray, np.ndarray]:
        """The points in height order with multiplicity, as :func:`ordered_nodes` returns them.

        A node of two types appears twice, as in the original's one list of points
        that feeds both ``N`` and Birkhoff's order (SPEC §3). Returns ``(index, valid)``,
        each ``(n, p)`` with ``p`` the largest ``N`` of the batch.
        """
        count = self.count
        slots = max(int(count.max()) if count.size else 0, 1)
        n, m = count.shape
        mask = (np.arange(slots)[None, None, :] < count[:, :, None]).reshape(n, m * slots)
        index, valid = ordered_nodes(mask)
        return index // slots, valid


def edge_scale(dr: np.ndarray, dh: np.ndarray) -> np.ndarray:
    """``(n, 1)`` the longest edge of each vase, the scale of :data:`ZERO_TOLERANCE`."""
    return np.hypot(dr, dh).max(axis=1, keepdims=True)


def turns(dr: np.ndarray, dh: np.ndarray) -> np.ndarray:
    """``(n, m-2)`` ``cross_k = dR_k dH_{k+1} - dH_k dR_{k+1}``, the turn at inner node ``k+1``."""
    return dr[:, :-1] * dh[:, 1:] - dh[:, :-1] * dr[:, 1:]


def _sign(values: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
    return np.where(np.abs(values) <= tolerance, 0, np.sign(values)).astype(np.int8)


def _sign_changes(sign: np.ndarray, segment: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed entries ``a`` whose sign differs from the next signed entry ``b`` of the same segment.

    Args:
        sign: ``(n, k)`` signs in {-1, 0, 1}.
        segment: ``(n, k)`` segment index of each entry.
        allowed: ``(n, k)`` entries that may take part at all.

    Returns:
        ``(rows, a)``: one pair of int arrays, an entry per change.
    """
    live = allowed & (sign != 0)
    k = sign.shape[1]
    index = np.where(live, np.arange(k), -1)
    last = np.maximum.accumulate(index, axis=1)
    previous = np.concatenate([np.full((sign.shape[0], 1), -1), last[:, :-1]], axis=1)
    prev_clipped = np.maximum(previous, 0)
    prev_sign = np.take_along_axis(sign, prev_clipped, axis=1)
    prev_segment = np.take_along_axis(segment, prev_clipped, axis=1)
    change = live & (previous >= 0) & (prev_segment == segment) & (prev_sign != sign)
    rows, b = np.nonzero(change)
    return rows, previous[rows, b]


def characteristic_points(profiles: Profiles) -> CharacteristicPoints:
    """Find end points, vertical tangents, inflections and corners of 50-node profiles."""
    if profiles.subdivisions != 1:
        raise ValueError("characteristic points are defined on the 50-node profile (subdivisions=1)")
    r, h, corner = profiles.radius, profiles.height, profiles.corner
    n, m = r.shape
    dr = np.diff(r, axis=1)
    dh = np.diff(h, axis=1)
    scale = edge_scale(dr, dh)
    curved = profiles.edge_degree >= 2  # (n, m-1): edge lies in a segment of > 2 control points
    edge_segment = np.cumsum(corner[:, : m - 1], axis=1)  # corners at or below an edge's start node

    # Vertical tangent where dR changes sign: at the node after the last signed edge a.
    rows, a = _sign_changes(_sign(dr, ZERO_TOLERANCE * scale), edge_segment, curved)
    vertical = np.zeros((n, m), dtype=bool)
    vertical[rows, a + 1] = True

    # Turn k sits at inner node k + 1; an inflection where it changes sign, at the last signed turn.
    inner_ok = curved[:, 1:] & ~corner[:, 1 : m - 1]
    cross = _sign(turns(dr, dh), ZERO_TOLERANCE * scale**2)
    rows, a = _sign_changes(cross, edge_segment[:, 1:], inner_ok)
    inflection = np.zeros((n, m), dtype=bool)
    inflection[rows, a + 1] = True

    end = np.zeros((n, m), dtype=bool)
    end[:, [0, m - 1]] = True
    return CharacteristicPoints(end=end, vertical_tangent=vertical, inflection=inflection, corner=corner.copy())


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
