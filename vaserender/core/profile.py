"""Vase profiles (SPEC §2): the Bézier outline with breaks, and the embryology.

A profile is sampled at ``m`` nodes from base (node 0) to rim (node ``m - 1``).
The measures use the 50-node profile; meshes use ``subdivisions > 1``, which inserts
evenly spaced samples between the 50 nodes inside each segment, so every one of the
50 nodes (and so every corner) stays exactly where it is.

Breaks (**our choice**, SPEC §2): a break with value ``b`` puts the corner at node
``b`` (1-based); its control point moves to height ``height * (b - 1) / 49`` and the
curve splits there into consecutive Bézier segments, each sampled with uniform ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from vaserender.core.genotype import BREAK_LOW, N_BREAKS, N_GENES, Genotypes

N_NODES = 50
HEIGHT = 5.0
MIN_RADIUS = 0.5
PRINT_MIN_RADIUS = 0.75

# Binomial coefficients C(d, i) for Bézier degree d = 0..4.
_BINOMIAL = np.array([[1, 0, 0, 0, 0], [1, 1, 0, 0, 0], [1, 2, 1, 0, 0], [1, 3, 3, 1, 0], [1, 4, 6, 4, 1]], dtype=np.float64)


@dataclass(frozen=True, kw_only=True, eq=False)
class Profiles:
    """Sampled outlines of a batch of vases (model units; base at height 0).

    Attributes:
        radius: ``(n, m)`` radius of each node after the embryology.
        height: ``(n, m)`` height of each node, strictly increasing along axis 1.
        corner: ``(n, m)`` bool, True at break nodes.
        edge_degree: ``(n, m - 1)`` Bézier degree of the segment that holds each edge
            (1 means a straight segment of 2 control points).
        subdivisions: samples per interval of the 50-node profile (1 for the measures).
    """

    radius: np.ndarray
    height: np.ndarray
    corner: np.ndarray
    edge_degree: np.ndarray
    subdivisions: int

    def __len__(self) -> int:
        return self.radius.shape[0]

    @property
    def max_radius(self) -> np.ndarray:
        """``(n,)`` widest radius of each vase."""
        return self.radius.max(axis=1)

    def flip(self, total_height: float = HEIGHT) -> "Profiles":
        """The same outlines upside down (node order reversed, heights mirrored)."""
        return Profiles(
            radius=self.radius[:, ::-1].copy(),
            height=total_height - self.height[:, ::-1],
            corner=self.corner[:, ::-1].copy(),
            edge_degree=self.edge_degree[:, ::-1].copy(),
            subdivisions=self.subdivisions,
        )


def control_points(genotypes: Genotypes, *, height: float = HEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """Control point radii and heights, each ``(n, 5)``; broken points moved to their node."""
    n = len(genotypes)
    z = np.broadcast_to(np.linspace(0.0, height, N_GENES), (n, N_GENES)).copy()
    b = genotypes.breaks
    z[:, 1:4] = np.where(b != 0, height * (b - 1) / (N_NODES - 1), z[:, 1:4])
    return genotypes.x.copy(), z


def _segment_bounds(breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment boundaries per genotype, ``(n, 5)`` each: 0-based node and control point.

    Entry ``s`` is where segment ``s`` starts; entry ``s + 1`` where it ends. Unused
    trailing entries repeat the last node (49) and control point (4).
    """
    present = breaks != 0
    order = np.argsort(~present, axis=1, kind="stable")  # present breaks first, in order
    node = np.take_along_axis(np.where(present, breaks - 1, N_NODES - 1), order, axis=1)
    cp = np.take_along_axis(np.where(present, np.arange(1, 4), N_GENES - 1), order, axis=1)
    n = breaks.shape[0]
    first = np.zeros((n, 1), dtype=np.int64)
    node_bounds = np.concatenate([first, node, np.full((n, 1), N_NODES - 1)], axis=1)
    cp_bounds = np.concatenate([first, cp, np.full((n, 1), N_GENES - 1)], axis=1)
    return node_bounds, cp_bounds


def profiles(
    genotypes: Genotypes,
    *,
    height: float = HEIGHT,
    min_radius: float = MIN_RADIUS,
    subdivisions: int = 1,
) -> Profiles:
    """Evaluate the outlines of a batch of genotypes.

    Args:
        genotypes: the batch (``n`` vases).
        height: total height in model units (5 in the final experiment).
        min_radius: the narrowest radius after the embryology (0.5; 0.75 for printing).
        subdivisions: samples per interval of the 50-node profile; the result has
            ``m = 49 * subdivisions + 1`` nodes.

    Returns:
        Profiles with arrays of shape ``(n, m)``.
    """
    if subdivisions < 1:
        raise ValueError(f"subdivisions must be >= 1, got {subdivisions}")
    if not height > 0 or not min_radius > 0:
        raise ValueError(f"height and min_radius must be positive, got {height}, {min_radius}")
    # Every genotype with the same breaks shares one basis: evaluate each distinct
    # break pattern once, then map genes to radii with a small matrix product.
    if subdivisions == 1:  # the measures' profile: every possible pattern, computed once
        basis, z_pattern, corner_pattern, degree_pattern = _all_patterns(float(height))
        which = _pattern_code(genotypes.breaks)
    else:
        patterns, which = np.unique(genotypes.breaks, axis=0, return_inverse=True)
        which = which.reshape(-1)
        basis, z_pattern, corner_pattern, degree_pattern = _pattern_basis(
            patterns, subdivisions=subdivisions, height=height
        )
    radius = np.einsum("nmk,nk->nm", basis[which], genotypes.x)
    radius = radius - radius.min(axis=1, keepdims=True) + min_radius
    return Profiles(
        radius=radius, height=z_pattern[which], corner=corner_pattern[which],
        edge_degree=degree_pattern[which], subdivisions=subdivisions,
    )


def _pattern_code(breaks: np.ndarray) -> np.ndarray:
    """Index of each ``(n, 3)`` break pattern among all 17**3 (0 = no break, else 1..16)."""
    digit = np.where(breaks != 0, breaks - BREAK_LOW + 1, 0)
    return (digit[:, 0] * 17 + digit[:, 1]) * 17 + digit[:, 2]


@lru_cache(maxsize=4)
def _all_patterns(height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_pattern_basis` of all 4913 break patterns of the 50-node profile, read-only."""
    digits = np.stack(np.meshgrid(*[np.arange(17)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    breaks = np.where(digits != 0, digits - 1 + BREAK_LOW, 0)
    tables = _pattern_basis(breaks, subdivisions=1, height=height)
    for table in tables:
        table.setflags(write=False)
    return tables


def _pattern_basis(
    breaks: np.ndarray, *, subdivisions: int, height: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bézier basis of each break pattern.

    Args:
        breaks: ``(u, 3)`` distinct break patterns.

    Returns:
        ``basis`` ``(u, m, 5)`` weights of the 5 genes at each node, node heights
        ``(u, m)``, corner mask ``(u, m)`` and edge degrees ``(u, m - 1)``.
    """
    u = breaks.shape[0]
    m = (N_NODES - 1) * subdivisions + 1
    position = np.arange(m) / subdivisions  # 0-based position on the 50-node scale
    node_bounds, cp_bounds = _segment_bounds(breaks)
    break_node = np.where(breaks != 0, breaks - 1, N_NODES)  # (u, 3)

    # Segment of each sample: breaks strictly below it (a break node ends the lower segment).
    seg = (break_node[:, None, :] < position[None, :, None]).sum(axis=2)  # (u, m)
    start = np.take_along_axis(node_bounds, seg, axis=1)
    end = np.take_along_axis(node_bounds, seg + 1, axis=1)
    t = (position[None, :] - start) / (end - start)
    cp0 = np.take_along_axis(cp_bounds, seg, axis=1)
    degree = np.take_along_axis(cp_bounds, seg + 1, axis=1) - cp0

    basis = np.zeros((u, m, N_GENES))
    rows, cols = np.indices((u, m))
    for i in range(N_GENES):
        used = i <= degree
        exponent = np.where(used, degree - i, 0)
        weight = np.where(used, _BINOMIAL[degree, i] * (1.0 - t) ** exponent * t**i, 0.0)
        np.add.at(basis, (rows, cols, np.minimum(cp0 + i, N_GENES - 1)), weight)
    z_control = control_points(Genotypes(x=np.zeros((u, N_GENES)), breaks=breaks), height=height)[1]
    z = np.einsum("umk,uk->um", basis, z_control)

    corner = np.zeros((u, m), dtype=bool)
    rows, cols = np.nonzero(breaks)
    corner[rows, (breaks[rows, cols] - 1) * subdivisions] = True

    edge_mid = (position[:-1] + position[1:]) / 2
    edge_seg = (break_node[:, None, :] < edge_mid[None, :, None]).sum(axis=2)
    edge_degree = np.take_along_axis(cp_bounds, edge_seg + 1, axis=1) - np.take_along_axis(
        cp_bounds, edge_seg, axis=1
    )
    return basis, z, corner, edge_degree


__all__ = [
    "HEIGHT",
    "MIN_RADIUS",
    "N_BREAKS",
    "N_NODES",
    "PRINT_MIN_RADIUS",
    "Profiles",
    "control_points",
    "profiles",
]
