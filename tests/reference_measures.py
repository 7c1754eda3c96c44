"""A literal, one-vase-at-a-time reading of SPEC §3–4 in plain Python.

It shares no code with ``vaserender.core.points`` or ``vaserender.core.measures``: the tests
compare the vectorised batch code against it, vase by vase.
"""

from __future__ import annotations

import math
from itertools import combinations

GOLDEN = (1 + 5**0.5) / 2
TOL_R, TOL_TURN = 1e-9, 1e-12


def _sgn(v, tol):
    return 0 if abs(v) <= tol else (1 if v > 0 else -1)


def points(R, H, corners, degree):
    """Return (end, vertical, inflection, corner) as sets of 0-based nodes.

    ``corners``: set of break nodes; ``degree``: per-edge Bézier degree (list of 49).
    """
    m = len(R)
    dR = [R[k + 1] - R[k] for k in range(m - 1)]
    dH = [H[k + 1] - H[k] for k in range(m - 1)]
    segment = []
    s = 0
    for e in range(m - 1):
        if e in corners:
            s += 1
        segment.append(s)
    vertical = set()
    last = None  # (sign, segment) of the last non-zero edge
    for e in range(m - 1):
        if degree[e] < 2:
            continue
        sg = _sgn(dR[e], TOL_R)
        if sg == 0:
            continue
        if last is not None and last[1] == segment[e] and last[0] != sg:
            vertical.add(e)
        last = (sg, segment[e])
    inflection = set()
    last = None
    for j in range(1, m - 1):  # turn at inner node j
        if j in corners or degree[j] < 2:
            continue
        cross = dR[j - 1] * dH[j] - dH[j - 1] * dR[j]
        sg = _sgn(cross, TOL_TURN)
        if sg == 0:
            continue
        if last is not None and last[1] == segment[j] and last[0] != sg:
            inflection.add(j - 1)
        last = (sg, segment[j])
    return {0, m - 1}, vertical, inflection, set(corners)


def _ratio(l1, l2, ks, eps):
    return any(abs(k * l1 / l2 - 1) <= eps for k in ks)


def birkhoff_order(R, H, nodes, ks, eps=0.1, zeta=0.1):
    """Birkhoff's order O over distinct characteristic nodes (sorted), per SPEC §4."""
    w = [R[c] for c in nodes]
    h = [H[c] for c in nodes]
    p = len(nodes)
    counter = {}

    def relate(a, b):
        counter[a] = counter.get(a, 0) + 1
        counter[b] = counter.get(b, 0) + 1
        return counter[a] <= 2 and counter[b] <= 2

    H_ = sum(relate(("w", a), ("w", b)) for a, b in combinations(range(p), 2) if _ratio(w[a], w[b], ks, eps))
    V_ = 0
    for j, i, k in combinations(range(p), 3):
        if _ratio(h[i] - h[j], h[k] - h[i], ks, eps):
            V_ += relate(("d", j, i), ("d", i, k))
    HV = 0
    for i in range(p):
        for o in range(p):
            if o != i:
                a, b = min(i, o), max(i, o)
                if _ratio(w[i], h[b] - h[a], ks, eps):
                    HV += relate(("w", i), ("d", a, b))
    # Tangents: mean of the two unit edges at inner nodes, the end edge at the ends.
    m = len(R)

    def unit(k):
        dr, dh = R[k + 1] - R[k], H[k + 1] - H[k]
        n = math.hypot(dr, dh)
        return dr / n, dh / n

    tangents = []
    for c in nodes:
        if c == 0:
            t = unit(0)
        elif c == m - 1:
            t = unit(m - 2)
        else:
            a, b = unit(c - 1), unit(c)
            t = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        n = math.hypot(*t)
        tangents.append((t[0] / n, t[1] / n))
    vertical = [abs(t[0]) <= math.sin(zeta) for t in tangents]
    tcount = {}
    T = 0
    for a, b in combinations(range(p), 2):
        cos = min(1.0, abs(tangents[a][0] * tangents[b][0] + tangents[a][1] * tangents[b][1]))
        angle = math.acos(cos)
        par = angle <= zeta and not vertical[a] and not vertical[b]
        perp = abs(angle - math.pi / 2) <= zeta
        if par or perp:
            tcount[a] = tcount.get(a, 0) + 1
            tcount[b] = tcount.get(b, 0) + 1
            T += tcount[a] <= 2 and tcount[b] <= 2
    for i in range(p):
        for j in range(p):
            if i == j:
                continue
            v = (w[i], h[i] - h[j])
            cos = (tangents[i][0] * v[0] + tangents[i][1] * v[1]) / math.hypot(*v)
            angle = math.acos(max(-1.0, min(1.0, cos)))
            if angle <= zeta or angle >= math.pi - zeta:
                T += 1
    return min(H_, 4) + min(V_, 4) + min(HV, 2) + min(T, 4)


def measures(R, H, corners, degree, height=5.0):
    end, vertical, inflection, corner = points(R, H, corners, degree)
    n_points = len(end) + len(vertical) + len(inflection) + len(corner)
    nodes = sorted(end | vertical | inflection | corner)
    out = {"n_points": n_points}
    out["birkhoff_modified"] = birkhoff_order(R, H, nodes, (1 / GOLDEN, 1, GOLDEN)) / math.exp(n_points - 3)
    out["birkhoff_original"] = birkhoff_order(R, H, nodes, (0.5, 1, 2)) / (2 * n_points)
    kappa = []
    for k in range(1, len(R) - 1):
        a = (R[k] - R[k - 1], H[k] - H[k - 1])
        b = (R[k + 1] - R[k], H[k + 1] - H[k])
        cross = a[0] * b[1] - a[1] * b[0]
        sin_theta = abs(cross) / (math.hypot(*a) * math.hypot(*b))
        sign = 1 if cross > 0 else (-1 if cross < 0 else 0)
        kappa.append(sign * 2 * sin_theta / math.hypot(a[0] + b[0], a[1] + b[1]))
    out["curvature_signed"] = sum(kappa)
    out["curvature_abs"] = sum(abs(v) for v in kappa)
    marks = sorted(inflection | corner)
    out["inflection_spacing"] = (
        min(H[b] - H[a] for a, b in zip(marks, marks[1:])) if len(marks) >= 2 else height
    )
    out["few_points"] = 12 - 2 * n_points
    dh = [H[b] - H[a] for a, b in zip(nodes, nodes[1:])]
    dr = [abs(R[b] - R[a]) for a, b in zip(nodes, nodes[1:])]
    out["product_of_distances"] = sum(
        math.prod(d / max(ds) for d in ds) if max(ds) > 0 else 0.0 for ds in (dh, dr)
    )
    out["smoothness"] = 0.0 if corner else 1.0
    out["balance"] = sum((c + 1 - 25) * R[c] if c + 1 > 25 else -(26 - (c + 1)) * R[c] for c in nodes)
    out["balance_unweighted"] = sum((c + 1 - 25) if c + 1 > 25 else -(26 - (c + 1)) for c in nodes)
    return out
