"""How different a set of vases is: pairwise difference, distinct designs, coverage.

The difference of two vases is SPEC §6's ``D(a, b) = Σ_k |R_a,k - R_b,k|`` over the
50 embryology-normalised radii, the quantity the GA's selection penalises. Every
function here takes radii of shape ``(n, 50)`` (``profiles(g).radius``) or the
genotypes themselves, and does no I/O.

**Our choice** for "distinct designs": pairs closer than the similarity threshold
count as one design. Vases are visited best first (or in the given order) and a vase
counts as a new design when it is at least ``threshold`` from every design counted
so far; the count is the size of that greedy packing. (Clustering by connected
components would chain a dense archive into a single "design".)

``invariant=True`` compares each pair in both orientations and keeps the smaller
difference, so a vase and its upside-down copy count as one shape.
"""

from __future__ import annotations

import numpy as np

from vaserender.core.genotype import Genotypes
from vaserender.core.profile import N_NODES, profiles

#: SPEC §6's similarity threshold on ``D``.
SIMILARITY_THRESHOLD = 10.0


def _check_radii(radii: np.ndarray, name: str = "radii") -> np.ndarray:
    radii = np.asarray(radii, dtype=np.float64)
    if radii.ndim != 2 or radii.shape[1] < 1:
        raise ValueError(f"{name} must have shape (n, {N_NODES}), got {radii.shape}")
    if not np.isfinite(radii).all():
        raise ValueError(f"{name} must be finite")
    return radii


def radii_of(genotypes: Genotypes) -> np.ndarray:
    """``(n, 50)`` embryology-normalised radii, the input of every measure here."""
    return profiles(genotypes).radius


def pairwise_difference(radii: np.ndarray, other: np.ndarray | None = None, *, invariant: bool = False) -> np.ndarray:
    """Matrix of ``D`` between rows: ``(n, m)`` for ``radii`` ``(n, 50)`` and ``other`` ``(m, 50)``.

    ``other`` defaults to ``radii`` (a symmetric ``(n, n)`` matrix with a zero diagonal).
    With ``invariant``, each entry is ``min(D(a, b), D(a, flip b))``.
    """
    a = _check_radii(radii)
    b = a if other is None else _check_radii(other, "other")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"radii have {a.shape[1]} nodes but other has {b.shape[1]}")
    d = _l1(a, b)
    if invariant:
        d = np.minimum(d, _l1(a, b[:, ::-1]))
    return d


def _l1(a: np.ndarray, b: np.ndarray, chunk: int = 512) -> np.ndarray:
    """``(n, m)`` L1 distances, in row chunks to bound memory at ``chunk * m * 50``."""
    out = np.empty((a.shape[0], b.shape[0]))
    for i in range(0, a.shape[0], chunk):
        out[i : i + chunk] = np.abs(a[i : i + chunk, None, :] - b[None, :, :]).sum(axis=2)
    return out


def mean_pairwise_difference(radii: np.ndarray, *, invariant: bool = False) -> float:
    """Mean of ``D`` over the ``n (n - 1) / 2`` pairs of a set ``(n, 50)``; 0 for fewer than 2."""
    radii = _check_radii(radii)
    n = radii.shape[0]
    if n < 2:
        return 0.0
    d = pairwise_difference(radii, invariant=invariant)
    return float(d[np.triu_indices(n, k=1)].mean())


def distinct_designs(
    radii: np.ndarray,
    *,
    threshold: float = SIMILARITY_THRESHOLD,
    order: np.ndarray | None = None,
    invariant: bool = False,
) -> int:
    """Number of designs in a set ``(n, 50)``: vases closer than ``threshold`` count as one.

    ``order`` (``(n,)`` indices, e.g. best first) sets the visiting order; default: as given.
    """
    return len(_packing(radii, threshold=threshold, order=order, invariant=invariant, limit=None))


def select_diverse(
    radii: np.ndarray,
    score: np.ndarray,
    *,
    count: int,
    threshold: float = SIMILARITY_THRESHOLD,
    invariant: bool = False,
) -> np.ndarray:
    """The best ``count`` vases that are mutually at least ``threshold`` apart.

    Visits vases best score first (ties by index) and keeps one when its ``D`` to every
    kept vase is ``>= threshold``. Returns up to ``count`` indices, best first; fewer
    when the set holds fewer distinct designs.

    Args:
        radii: ``(n, 50)`` embryology-normalised radii.
        score: ``(n,)`` finite scores, higher is better.
    """
    radii = _check_radii(radii)
    score = np.asarray(score, dtype=np.float64)
    if score.shape != (radii.shape[0],):
        raise ValueError(f"score must have shape ({radii.shape[0]},), got {score.shape}")
    if not np.isfinite(score).all():
        raise ValueError("score must be finite")
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    order = np.argsort(-score, kind="stable")
    return _packing(radii, threshold=threshold, order=order, invariant=invariant, limit=count)


def _packing(radii, *, threshold, order, invariant, limit) -> np.ndarray:
    """Greedy packing: indices (in visiting order) at least ``threshold`` from all kept."""
    radii = _check_radii(radii)
    if not threshold >= 0:
        raise ValueError(f"threshold must be >= 0, got {threshold}")
    n = radii.shape[0]
    order = np.arange(n) if order is None else np.asarray(order, dtype=np.int64)
    if order.shape != (n,) or not np.array_equal(np.sort(order), np.arange(n)):
        raise ValueError(f"order must be a permutation of range({n})")
    nearest = np.full(n, np.inf)  # distance from each vase to the closest kept one
    kept: list[int] = []
    for i in order:
        if nearest[i] < threshold:
            continue
        kept.append(int(i))
        if limit is not None and len(kept) == limit:
            break
        nearest = np.minimum(nearest, pairwise_difference(radii, radii[i : i + 1], invariant=invariant)[:, 0])
    return np.array(kept, dtype=np.int64)


def cell_index(descriptors: np.ndarray, *, ranges: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Flat grid cell of each row of ``descriptors`` ``(n, d)``; values outside clip to the edge.

    ``ranges`` is ``(d, 2)`` (low, high), ``cells`` ``(d,)``; cells are row-major, as in
    pyribs' ``GridArchive``.
    """
    descriptors, ranges, cells = _check_grid(descriptors, ranges, cells)
    low, high = ranges[:, 0], ranges[:, 1]
    grid = np.floor((descriptors - low) / (high - low) * cells).astype(np.int64)
    grid = np.clip(grid, 0, cells - 1)
    return np.ravel_multi_index(tuple(grid.T), tuple(cells))


def coverage(descriptors: np.ndarray, *, ranges: np.ndarray, cells: np.ndarray) -> float:
    """Fraction of the grid's cells that hold at least one of the ``(n, d)`` descriptor rows."""
    descriptors, ranges, cells = _check_grid(descriptors, ranges, cells)
    if descriptors.shape[0] == 0:
        return 0.0
    occupied = np.unique(cell_index(descriptors, ranges=ranges, cells=cells))
    return float(occupied.size / np.prod(cells))


def _check_grid(descriptors, ranges, cells):
    descriptors = np.asarray(descriptors, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64)
    if cells.ndim != 1 or (cells < 1).any():
        raise ValueError(f"cells must be (d,) positive integers, got {cells.tolist()}")
    d = cells.shape[0]
    if ranges.shape != (d, 2) or not (ranges[:, 1] > ranges[:, 0]).all():
        raise ValueError(f"ranges must be ({d}, 2) with low < high, got {ranges.tolist()}")
    if descriptors.ndim != 2 or descriptors.shape[1] != d:
        raise ValueError(f"descriptors must have shape (n, {d}), got {descriptors.shape}")
    return descriptors, ranges, cells


def summary(
    radii: np.ndarray,
    score: np.ndarray,
    *,
    threshold: float = SIMILARITY_THRESHOLD,
    descriptors: np.ndarray | None = None,
    ranges: np.ndarray | None = None,
    cells: np.ndarray | None = None,
) -> dict[str, float]:
    """Fitness and diversity of one set, as plain numbers (the bench's and the run record's)."""
    radii = _check_radii(radii)
    score = np.asarray(score, dtype=np.float64)
    order = np.argsort(-score, kind="stable")
    out = {
        "vases": int(radii.shape[0]),
        "mean_fitness": float(score.mean()) if score.size else 0.0,
        "min_fitness": float(score.min()) if score.size else 0.0,
        "mean_pairwise_difference": mean_pairwise_difference(radii),
        "mean_pairwise_difference_invariant": mean_pairwise_difference(radii, invariant=True),
        "min_pairwise_difference": _min_pair(radii),
        "distinct_designs": distinct_designs(radii, threshold=threshold, order=order),
        "distinct_designs_invariant": distinct_designs(radii, threshold=threshold, order=order, invariant=True),
    }
    if descriptors is not None and ranges is not None and cells is not None:
        out["coverage"] = coverage(descriptors, ranges=ranges, cells=cells)
    return out


def _min_pair(radii: np.ndarray) -> float:
    n = radii.shape[0]
    if n < 2:
        return 0.0
    return float(pairwise_difference(radii)[np.triu_indices(n, k=1)].min())
