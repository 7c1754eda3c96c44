"""The nine aesthetic measures of a vase and their variants (SPEC §4).

:func:`measures` takes a batch of genotypes and returns a dict of ``(n,)`` float64
arrays, one per name in :data:`MEASURE_NAMES`, plus ``n_points``. Every value is
finite for every valid genotype. :data:`MEASURE_VERSION` names the definition.

Birkhoff's order (M1) follows SPEC: the points in height order with multiplicity (a
node that is both a vertical tangent and an inflection appears twice, so the two
copies form a width pair in H); ratios tested with a slack of :data:`TIE_SLACK`;
H, V, HV and T each keep their own counters, one per distance (per tangent in T);
tangents are the mean of the two raw edge vectors; the axis-crossing test runs over
every point ``j``, including ``j = i``.

Readings of SPEC that are **our choice**:

* Product of distances (M5) and balance (M8) use each characteristic node once.
* V pairs distance (j, i) with (i, k) for j < i < k, visited in lexicographic order
  of (j, i, k); HV visits width i with distance to each other point in index order.
* A zero-length vertical distance (between the two copies of a double node) is in
  no ratio, as division by zero gave in the original.
* Angle tests (T) have no slack: their ties are not on a grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np

from vaserender.core.genotype import Genotypes
from vaserender.core.points import ZERO_TOLERANCE, CharacteristicPoints, characteristic_points, edge_scale, ordered_nodes, turns
from vaserender.core.profile import HEIGHT, MIN_RADIUS, Profiles, profiles

GOLDEN = (1 + 5**0.5) / 2
RATIOS_MODIFIED = (1 / GOLDEN, 1.0, GOLDEN)
RATIOS_ORIGINAL = (0.5, 1.0, 2.0)
EPSILON = 0.1
ZETA = 0.1
#: Ratio tests count ties: ``|k l1 / l2 - 1| <= EPSILON + TIE_SLACK`` (SPEC M1).
TIE_SLACK = 1e-9
#: An inner node must be wider than both ends by more than this to count (M4).
WIDTH_TOLERANCE = 1e-9
#: Version of the measure definition. 1: the first release (shared Birkhoff counters,
#: unit-edge tangents, centre of mass one node off). 2: SPEC as revised (issue 13).
MEASURE_VERSION = 2

STYLE_MEASURES = (
    "birkhoff_modified",
    "birkhoff_original",
    "curvature_signed",
    "curvature_abs",
    "inflection_spacing",
    "max_width_inside",
    "few_points",
    "product_of_distances",
    "smoothness",
)
ORIENTATION_MEASURES = ("end_angles", "balance", "balance_unweighted", "centre_of_mass")
MEASURE_NAMES = STYLE_MEASURES + ORIENTATION_MEASURES
#: Batches are processed in chunks of this many vases to bound memory.
CHUNK = 8192


def measures(
    genotypes: Genotypes,
    *,
    height: float = HEIGHT,
    min_radius: float = MIN_RADIUS,
    epsilon: float = EPSILON,
    zeta: float = ZETA,
) -> dict[str, np.ndarray]:
    """All measures of a batch of genotypes: name -> ``(n,)`` float64 (and ``n_points``)."""
    parts = [
        profile_measures(
            profiles(genotypes[i : i + CHUNK], height=height, min_radius=min_radius),
            height=height,
            epsilon=epsilon,
            zeta=zeta,
        )
        for i in range(0, max(len(genotypes), 1), CHUNK)
    ]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def profile_measures(
    profiles: Profiles, *, height: float = HEIGHT, epsilon: float = EPSILON, zeta: float = ZETA
) -> dict[str, np.ndarray]:
    """All measures of 50-node profiles, arrays ``(n, 50)``: name -> ``(n,)``."""
    pts = characteristic_points(profiles)
    r, h = profiles.radius, profiles.height
    n_points = pts.n_points.astype(np.float64)
    # Birkhoff's order: every point with multiplicity; M5 and M8: each node once.
    listed, listed_valid = pts.listed()
    listed_width = np.take_along_axis(r, listed, axis=1)
    listed_level = np.take_along_axis(h, listed, axis=1)
    index, valid = ordered_nodes(pts.any)
    width = np.take_along_axis(r, index, axis=1)
    level = np.take_along_axis(h, index, axis=1)

    tangents = _tangent_relations(r, h, listed, listed_valid, zeta)
    relations_golden = _length_relations(listed_width, listed_level, listed_valid, RATIOS_MODIFIED, epsilon).sum(axis=1)
    relations_half = _length_relations(listed_width, listed_level, listed_valid, RATIOS_ORIGINAL, epsilon).sum(axis=1)
    curvature = _curvature(r, h)
    balance_weight = np.where(index >= 25, index - 24, -(25 - index)) * valid
    return {
        "birkhoff_modified": (relations_golden + tangents) / np.exp(n_points - 3),
        "birkhoff_original": (relations_half + tangents) / (2 * n_points),
        "curvature_signed": curvature.sum(axis=1),
        "curvature_abs": np.abs(curvature).sum(axis=1),
        "inflection_spacing": _inflection_spacing(h, pts, height),
        "max_width_inside": _max_width_inside(r),
        "few_points": 12 - 2 * n_points,
        "product_of_distances": _product_of_distances(width, level, valid),
        "smoothness": (~profiles.corner.any(axis=1)).astype(np.float64),
        "end_angles": _end_angles(r, h),
        "balance": (balance_weight * width).sum(axis=1),
        "balance_unweighted": balance_weight.sum(axis=1).astype(np.float64),
        "centre_of_mass": _centre_of_mass(r, h),
        "n_points": n_points,
    }


def birkhoff_terms(
    profiles: Profiles, *, ratios: tuple[float, ...], epsilon: float = EPSILON, zeta: float = ZETA
) -> dict[str, np.ndarray]:
    """Birkhoff's capped order terms of 50-node profiles: ``H, V, HV, T`` -> ``(n,)`` float.

    ``O = H + V + HV + T`` (each already capped at 4, 4, 2, 4); ``ratios`` is
    :data:`RATIOS_MODIFIED` or :data:`RATIOS_ORIGINAL`.
    """
    listed, valid = characteristic_points(profiles).listed()
    r, h = profiles.radius, profiles.height
    width, level = np.take_along_axis(r, listed, axis=1), np.take_along_axis(h, listed, axis=1)
    lengths = _length_relations(width, level, valid, ratios, epsilon)
    return {"H": lengths[:, 0], "V": lengths[:, 1], "HV": lengths[:, 2], "T": _tangent_relations(r, h, listed, valid, zeta)}


def _in_ratio(a: np.ndarray, b: np.ndarray, ratios: tuple[float, ...], epsilon: float) -> np.ndarray:
    """Elementwise: ``|k a / b - 1| <= epsilon`` (plus :data:`TIE_SLACK`) for some ``k`` in ``ratios``.

    A zero ``b`` (a double node's zero distance, or padding) is in no ratio.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        q = a / b
    return np.logical_or.reduce([np.abs(k * q - 1) <= epsilon + TIE_SLACK for k in ratios])


@dataclass(frozen=True, kw_only=True)
class _RelationPlan:
    """Candidate relations in visiting order, each between two counted members.

    ``first``/``second``: ``(R,)`` member ids; ``group``: ``(R,)`` which cap applies.
    Counters are segmented cumulative sums: ``order`` lists, member by member, the
    relations that involve the member (``(2R,)``, ascending within a member);
    ``segment_start`` gives, for each entry, the position where its member's run
    begins; ``at_first``/``at_second`` locate relation ``r`` in its two members' runs.
    """

    first: np.ndarray
    second: np.ndarray
    group: np.ndarray
    order: np.ndarray
    segment_start: np.ndarray
    at_first: np.ndarray
    at_second: np.ndarray


def _plan(first: list[int], second: list[int], group: list[int]) -> _RelationPlan:
    a, b = np.array(first, dtype=np.int64), np.array(second, dtype=np.int64)
    r = len(a)
    member = np.concatenate([a, b])
    relation = np.concatenate([np.arange(r), np.arange(r)])
    order = np.lexsort((relation, member))  # by member, then visiting order
    sorted_member = member[order]
    run_start = np.flatnonzero(np.r_[True, sorted_member[1:] != sorted_member[:-1]])
    segment_start = run_start[np.searchsorted(run_start, np.arange(2 * r), side="right") - 1]
    position = np.empty(2 * r, dtype=np.int64)
    position[order] = np.arange(2 * r)
    return _RelationPlan(first=a, second=b, group=np.array(group), order=relation[order],
                         segment_start=segment_start, at_first=position[:r], at_second=position[r:])


def _independent(matched: np.ndarray, plan: _RelationPlan, groups: int) -> np.ndarray:
    """Count matched relations whose two members' counters are both at most 2 after it.

    Every match bumps both counters, counted or not (SPEC §4). Returns ``(n, groups)``.
    """
    # Relations along axis 0: the running sums then add whole contiguous rows.
    flags = np.ascontiguousarray(matched.T)
    runs = flags[plan.order].astype(np.int16)
    total = np.cumsum(runs, axis=0)
    counter = total - total[plan.segment_start] + runs[plan.segment_start]
    counted = flags & (counter[plan.at_first] <= 2) & (counter[plan.at_second] <= 2)
    return np.stack([counted[plan.group == g].sum(axis=0) for g in range(groups)], axis=1)


@lru_cache(maxsize=32)
def _length_plan(p: int) -> tuple[_RelationPlan, dict[str, np.ndarray]]:
    """H, V and HV relations among ``p`` points; each type has its own counters (SPEC M1).

    Members of type ``g``: widths ``g * s + (0..p-1)``, then one per vertical distance
    ``(a, b)``, ``a < b``, so no counter is shared between types.
    """
    pairs = list(combinations(range(p), 2))
    stride = p + len(pairs)
    distance = {pair: p + i for i, pair in enumerate(pairs)}
    first, second, group, idx = [], [], [], {k: [] for k in ("ha", "hb", "vj", "vi", "vk", "wi", "da", "db")}
    for a, b in pairs:  # H: two widths
        first.append(a), second.append(b), group.append(0)
        idx["ha"].append(a), idx["hb"].append(b)
    for j, i, k in combinations(range(p), 3):  # V: distance (j, i) with (i, k)
        first.append(stride + distance[j, i]), second.append(stride + distance[i, k]), group.append(1)
        idx["vj"].append(j), idx["vi"].append(i), idx["vk"].append(k)
    for i in range(p):  # HV: width i with a distance that starts or ends at i
        for other in range(p):
            if other != i:
                key = (min(i, other), max(i, other))
                first.append(2 * stride + i), second.append(2 * stride + distance[key]), group.append(2)
                idx["wi"].append(i), idx["da"].append(key[0]), idx["db"].append(key[1])
    return _plan(first, second, group), {k: np.array(v, dtype=np.int64) for k, v in idx.items()}


def _length_relations(width, level, valid, ratios, epsilon) -> np.ndarray:
    """``(n, 3)``: ``min(H,4), min(V,4), min(HV,2)`` for each vase; inputs ``(n, p)``."""
    n, p = width.shape
    if p < 2:
        return np.zeros((n, 3))
    plan, i = _length_plan(p)
    h_match = valid[:, i["ha"]] & valid[:, i["hb"]] & _in_ratio(width[:, i["ha"]], width[:, i["hb"]], ratios, epsilon)
    v_ok = valid[:, i["vj"]] & valid[:, i["vi"]] & valid[:, i["vk"]]
    v_match = v_ok & _in_ratio(level[:, i["vi"]] - level[:, i["vj"]], level[:, i["vk"]] - level[:, i["vi"]], ratios, epsilon)
    hv_ok = valid[:, i["da"]] & valid[:, i["db"]]
    hv_match = hv_ok & _in_ratio(width[:, i["wi"]], level[:, i["db"]] - level[:, i["da"]], ratios, epsilon)
    counts = _independent(np.concatenate([h_match, v_match, hv_match], axis=1), plan, 3)
    return np.minimum(counts, [4, 4, 2]).astype(np.float64)


@lru_cache(maxsize=32)
def _pair_plan(p: int) -> _RelationPlan:
    """Tangent pairs ``(a, b)``, ``a < b``, with one counter per tangent."""
    pairs = list(combinations(range(p), 2))
    return _plan([a for a, _ in pairs], [b for _, b in pairs], [0] * len(pairs))


def _tangent_relations(r, h, index, valid, zeta) -> np.ndarray:
    """``min(T, 4)``, ``(n,)``: parallel/perpendicular tangent pairs plus axis crossings.

    Pairs keep one counter per tangent; crossings (no counter) run over every ``(i, j)``,
    ``j = i`` included. The tangent at an inner point is the mean of its two raw edge
    vectors, at an end the end edge.
    """
    n, m = r.shape
    p = index.shape[1]
    dr, dh = np.diff(r, axis=1), np.diff(h, axis=1)  # raw edges, (n, m-1)
    lower = np.maximum(index - 1, 0)  # edge below each point (the end edge at node 0)
    upper = np.minimum(index, m - 2)  # edge above (the end edge at the rim)
    inner = (index > 0) & (index < m - 1)
    take = lambda a, i: np.take_along_axis(a, i, axis=1)  # noqa: E731
    tr = np.where(inner, (take(dr, lower) + take(dr, upper)) / 2, np.where(index == 0, take(dr, upper), take(dr, lower)))
    th = np.where(inner, (take(dh, lower) + take(dh, upper)) / 2, np.where(index == 0, take(dh, upper), take(dh, lower)))
    norm = np.hypot(tr, th)
    tr, th = tr / norm, th / norm  # (n, p) unit tangents
    vertical = np.abs(tr) <= np.sin(zeta)  # within zeta of the height axis
    cos_zeta, sin_zeta = np.cos(zeta), np.sin(zeta)

    pairs = np.zeros(n, dtype=np.int64)
    if p >= 2:
        plan = _pair_plan(p)
        a, b = plan.first, plan.second
        cos = np.abs(tr[:, a] * tr[:, b] + th[:, a] * th[:, b])  # cos of the angle between lines
        parallel = (cos >= cos_zeta) & ~vertical[:, a] & ~vertical[:, b]
        perpendicular = cos <= sin_zeta
        matched = valid[:, a] & valid[:, b] & (parallel | perpendicular)
        pairs = _independent(matched, plan, 1)[:, 0]

    width = np.take_along_axis(r, index, axis=1)
    level = np.take_along_axis(h, index, axis=1)
    # From the axis at the height of point j to point i: (width_i, level_i - level_j), every j.
    rise = level[:, :, None] - level[:, None, :]
    cos = (tr[:, :, None] * width[:, :, None] + th[:, :, None] * rise) / np.hypot(width[:, :, None], rise)
    crossing = np.abs(cos) >= cos_zeta
    crossing &= valid[:, :, None] & valid[:, None, :]
    return np.minimum(pairs + crossing.sum(axis=(1, 2)), 4).astype(np.float64)


def _curvature(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``(n, m-2)`` signed discrete curvature at inner nodes, ``2 sin θ / |a + b|``."""
    dr, dh = np.diff(r, axis=1), np.diff(h, axis=1)
    length = np.hypot(dr, dh)
    cross = turns(dr, dh)
    chord = np.hypot(dr[:, :-1] + dr[:, 1:], dh[:, :-1] + dh[:, 1:])
    # Rounding on a straight run has no sign (the same zero test as the points, SPEC §3).
    cross = np.where(np.abs(cross) <= ZERO_TOLERANCE * edge_scale(dr, dh) ** 2, 0.0, cross)
    return 2 * cross / (length[:, :-1] * length[:, 1:] * chord)


def _inflection_spacing(h: np.ndarray, pts: CharacteristicPoints, height: float) -> np.ndarray:
    """Smallest height gap between consecutive inflections/corners, else the full height."""
    mask = pts.inflection | pts.corner
    index, valid = ordered_nodes(mask)
    if index.shape[1] < 2:
        return np.full(h.shape[0], float(height))
    level = np.take_along_axis(h, index, axis=1)
    gaps = np.where(valid[:, 1:], np.diff(level, axis=1), np.inf)
    smallest = gaps.min(axis=1)
    return np.where(np.isfinite(smallest), smallest, float(height))


def _max_width_inside(r: np.ndarray) -> np.ndarray:
    """1 where an inner node is wider than both ends (beyond rounding), else 0."""
    ends = np.maximum(r[:, 0], r[:, -1])
    return (r[:, 1:-1].max(axis=1) > ends + WIDTH_TOLERANCE).astype(np.float64)


def _product_of_distances(width, level, valid) -> np.ndarray:
    """``Π(dh / max dh) + Π(dr / max dr)`` over consecutive points; ``(n,)``."""
    if width.shape[1] < 2:
        return np.zeros(width.shape[0])
    pair = valid[:, 1:]
    total = np.zeros(width.shape[0])
    for d in (np.diff(level, axis=1), np.abs(np.diff(width, axis=1))):
        d = np.where(pair, d, 0.0)
        biggest = d.max(axis=1, keepdims=True)
        safe = np.where(biggest > 0, biggest, 1.0)
        term = np.where(pair, d / safe, 1.0).prod(axis=1)
        total += np.where(biggest[:, 0] > 0, term, 0.0)
    return total


def _end_angles(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``acos`` of the radial part of the unit bottom edge minus that of the top edge."""
    cb = (r[:, 0] - r[:, 1]) / np.hypot(r[:, 0] - r[:, 1], h[:, 0] - h[:, 1])
    ct = (r[:, -1] - r[:, -2]) / np.hypot(r[:, -1] - r[:, -2], h[:, -1] - h[:, -2])
    return np.arccos(np.clip(cb, -1, 1)) - np.arccos(np.clip(ct, -1, 1))


def _centre_of_mass(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """M9 = ``(f* - 1) - 25``, ``f*`` the first node (1-based) with ``V(f*) >= V_total / 2``.

    ``V(f)`` is the trapezium-rule volume from node 1 up to node ``f``; ``(n,)``.
    """
    slab = np.pi * (r[:, :-1] ** 2 + r[:, 1:] ** 2) * np.diff(h, axis=1) / 2  # (n, m-1)
    below = np.concatenate([np.zeros((r.shape[0], 1)), np.cumsum(slab, axis=1)], axis=1)  # V(1..m)
    first = np.argmax(below >= below[:, -1:] / 2, axis=1)  # 0-based f*, i.e. f* - 1
    return (first - 25).astype(np.float64)
