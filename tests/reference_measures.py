"""A literal, one-vase-at-a-time reading of SPEC §3–4 in plain Python.

It shares no code with ``vaserender.core.points`` or ``vaserender.core.measures``: the tests
compare the vectorised batch code against it, vase by vase. Lists are 0-based; the
comments quote SPEC's 1-based indices.
"""

from __future__ import annotations

import math
from itertools import combinations

GOLDEN = (1 + 5**0.5) / 2
ZERO = 1e-10  # SPEC §3, relative to the vase's longest edge (squared for turns)
SLACK = 1e-9  # SPEC M1: ties count


def _sgn(v, tol):
    return 0 if abs(v) <= tol else (1 if v > 0 else -1)


def _changes(values, usable, segment, tol):
    """Signed entries a (in order) whose sign differs from the next signed one, same segment."""
    out = []
    last = None  # (index, sign, segment) of the last signed entry
    for e, v in enumerate(values):
        if not usable[e]:
            continue
        sg = _sgn(v, tol)
        if sg == 0:
            continue
        if last is not None and last[2] == segment[e] and last[1] != sg:
            out.append(last[0])
        last = (e, sg, segment[e])
    return out


def points(R, H, corners, degree):
    """Return (end, vertical, inflection, corner) as sets of 0-based nodes.

    ``corners``: set of break nodes; ``degree``: per-edge Bézier degree (list of 49).
    """
    m = len(R)
    dR = [R[k + 1] - R[k] for k in range(m - 1)]
    dH = [H[k + 1] - H[k] for k in range(m - 1)]
    longest = max(math.hypot(a, b) for a, b in zip(dR, dH))
    segment, s = [], 0
    for e in range(m - 1):  # edge e runs from node e to e + 1; a corner at e starts a segment
        if e in corners:
            s += 1
        segment.append(s)
    # Vertical tangent: change between signed edges a < b -> the node after edge a.
    usable = [degree[e] >= 2 for e in range(m - 1)]
    vertical = {a + 1 for a in _changes(dR, usable, segment, ZERO * longest)}
    # Inflection: cross_k is the turn at inner node k + 1 (0-based: turn t at node t + 1);
    # a change between signed turns a < b -> the node of turn a.
    cross = [dR[t] * dH[t + 1] - dH[t] * dR[t + 1] for t in range(m - 2)]
    usable = [degree[t + 1] >= 2 and (t + 1) not in corners for t in range(m - 2)]
    inflection = {a + 1 for a in _changes(cross, usable, segment[1:], ZERO * longest**2)}
    return {0, m - 1}, vertical, inflection, set(corners)


def _ratio(l1, l2, ks, eps):
    if l2 == 0:
        return False
    return any(abs(k * l1 / l2 - 1) <= eps + SLACK for k in ks)


def _tangent(R, H, c):
    """Mean of the two raw edge vectors at an inner node; the end edge at the ends."""
    m = len(R)
    edge = lambda k: (R[k + 1] - R[k], H[k + 1] - H[k])  # noqa: E731
    if c == 0:
        return edge(0)
    if c == m - 1:
        return edge(m - 2)
    a, b = edge(c - 1), edge(c)
    return ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)


def _angle(u, v):
    cos = (u[0] * v[0] + u[1] * v[1]) / (math.hypot(*u) * math.hypot(*v))
    return math.acos(max(-1.0, min(1.0, cos)))


def birkhoff_order(R, H, nodes, ks, eps=0.1, zeta=0.1):
    """Birkhoff's order O over the characteristic points ``nodes`` (height order, with repeats)."""
    return sum(birkhoff_terms(R, H, nodes, ks, eps, zeta).values())


def birkhoff_terms(R, H, nodes, ks, eps=0.1, zeta=0.1):
    """The capped terms {H, V, HV, T} of Birkhoff's order (SPEC M1)."""
    w = [R[c] for c in nodes]
    h = [H[c] for c in nodes]
    p = len(nodes)

    def independent(candidates):
        """Count matching relations (visited in order) whose two counters are then <= 2."""
        counter, total = {}, 0
        for a, b in candidates:
            counter[a] = counter.get(a, 0) + 1
            counter[b] = counter.get(b, 0) + 1
            total += counter[a] <= 2 and counter[b] <= 2
        return total

    H_ = independent(((a,), (b,)) for a, b in combinations(range(p), 2) if _ratio(w[a], w[b], ks, eps))
    V_ = independent(
        ((j, i), (i, k)) for j, i, k in combinations(range(p), 3) if _ratio(h[i] - h[j], h[k] - h[i], ks, eps)
    )
    HV = independent(
        ((i,), tuple(sorted((i, o)))) for i in range(p) for o in range(p)
        if o != i and _ratio(w[i], abs(h[o] - h[i]), ks, eps)
    )
    t = [_tangent(R, H, c) for c in nodes]
    axis = (0.0, 1.0)
    vertical = [min(_angle(x, axis), math.pi - _angle(x, axis)) <= zeta for x in t]
    related = []
    for a, b in combinations(range(p), 2):
        angle = _angle(t[a], t[b])
        angle = min(angle, math.pi - angle)  # between the two lines
        if (angle <= zeta and not vertical[a] and not vertical[b]) or abs(angle - math.pi / 2) <= zeta:
            related.append((a, b))
    T = independent(related)
    for i in range(p):
        for j in range(p):  # every j, including j = i
            angle = _angle(t[i], (w[i], h[i] - h[j]))
            T += angle <= zeta or angle >= math.pi - zeta
    return {"H": min(H_, 4), "V": min(V_, 4), "HV": min(HV, 2), "T": min(T, 4)}


def centre_of_mass(R, H):
    """SPEC M9: (f* - 1) - 25, f* the first node (1-based) with V(f*) >= V_total / 2."""
    def V(f):  # trapezium volume from node 1 to node f (1-based)
        return sum(math.pi * (R[k] ** 2 + R[k + 1] ** 2) * (H[k + 1] - H[k]) / 2 for k in range(f - 1))

    total = V(len(R))
    f_star = next(f for f in range(1, len(R) + 1) if V(f) >= total / 2)
    return (f_star - 1) - 25


def measures(R, H, corners, degree, height=5.0):
    end, vertical, inflection, corner = points(R, H, corners, degree)
    n_points = len(end) + len(vertical) + len(inflection) + len(corner)
    listed = sorted(list(end) + list(vertical) + list(inflection) + list(corner))
    nodes = sorted(end | vertical | inflection | corner)
    out = {"n_points": n_points}
    out["birkhoff_modified"] = birkhoff_order(R, H, listed, (1 / GOLDEN, 1, GOLDEN)) / math.exp(n_points - 3)
    out["birkhoff_original"] = birkhoff_order(R, H, listed, (0.5, 1, 2)) / (2 * n_points)
    kappa = []
    longest = max(math.hypot(R[k + 1] - R[k], H[k + 1] - H[k]) for k in range(len(R) - 1))
    for k in range(1, len(R) - 1):
        a = (R[k] - R[k - 1], H[k] - H[k - 1])
        b = (R[k + 1] - R[k], H[k + 1] - H[k])
        cross = a[0] * b[1] - a[1] * b[0]
        sin_theta = abs(cross) / (math.hypot(*a) * math.hypot(*b))
        kappa.append(_sgn(cross, ZERO * longest**2) * 2 * sin_theta / math.hypot(a[0] + b[0], a[1] + b[1]))
    out["curvature_signed"] = sum(kappa)
    out["curvature_abs"] = sum(abs(v) for v in kappa)
    marks = sorted(inflection | corner)
    out["inflection_spacing"] = (
        min(H[b] - H[a] for a, b in zip(marks, marks[1:])) if len(marks) >= 2 else height
    )
    out["max_width_inside"] = 1.0 if max(R[1:-1]) > max(R[0], R[-1]) + 1e-9 else 0.0
    out["few_points"] = 12 - 2 * n_points
    dh = [H[b] - H[a] for a, b in zip(nodes, nodes[1:])]
    dr = [abs(R[b] - R[a]) for a, b in zip(nodes, nodes[1:])]
    out["product_of_distances"] = sum(
        math.prod(d / max(ds) for d in ds) if max(ds) > 0 else 0.0 for ds in (dh, dr)
    )
    out["smoothness"] = 0.0 if corner else 1.0
    bottom = (R[0] - R[1]) / math.hypot(R[0] - R[1], H[0] - H[1])
    top = (R[-1] - R[-2]) / math.hypot(R[-1] - R[-2], H[-1] - H[-2])
    out["end_angles"] = math.acos(bottom) - math.acos(top)
    out["balance"] = sum((c + 1 - 25) * R[c] if c + 1 > 25 else -(26 - (c + 1)) * R[c] for c in nodes)
    out["balance_unweighted"] = sum((c + 1 - 25) if c + 1 > 25 else -(26 - (c + 1)) for c in nodes)
    out["centre_of_mass"] = centre_of_mass(R, H)
    return out
