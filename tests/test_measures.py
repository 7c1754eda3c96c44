import math

import numpy as np
import pytest
from hypothesis import given, settings

import reference_measures as ref
from vaserender.core.genotype import sample
from vaserender.core.measures import MEASURE_NAMES, measures
from vaserender.core.points import characteristic_points
from vaserender.core.profile import profiles

from conftest import make
from test_genotype import genotypes_strategy

STYLE_INVARIANT = ("n_points", "smoothness", "curvature_signed", "curvature_abs", "few_points", "max_width_inside")


def one(g):
    return {k: float(v[0]) for k, v in measures(g).items()}


def test_cylinder():
    m = one(make([1, 1, 1, 1, 1]))
    assert m["n_points"] == 2
    assert m["curvature_signed"] == 0 and m["curvature_abs"] == 0
    assert m["inflection_spacing"] == 5.0
    assert m["max_width_inside"] == 0 and m["smoothness"] == 1
    assert m["end_angles"] == pytest.approx(0.0, abs=1e-12)
    assert m["balance"] == pytest.approx(0.0, abs=1e-12) and m["balance_unweighted"] == 0
    assert m["product_of_distances"] == 1.0  # heights evenly spaced; no radius change
    # Half the volume is reached at node 25 of 1..50, the node at mid height (SPEC: (k*-1)-25).
    assert m["centre_of_mass"] == -1.0
    assert m["few_points"] == 8


def test_cone_widening_upwards():
    m = one(make([0, 1, 2, 3, 4]))  # radius 0.5 at the base to 4.5 at the rim, a straight line
    assert m["n_points"] == 2 and m["curvature_abs"] == pytest.approx(0.0, abs=1e-9)
    slope = math.atan2(5.0, 4.0)  # angle of the side to the ground
    assert m["end_angles"] == pytest.approx(math.pi - 2 * slope)
    # Centre of mass of a frustum r(z) = 0.5 + 0.8 z: half the volume lies below z*.
    vol = lambda z: ((0.5 + 0.8 * z) ** 3 - 0.5**3) / (3 * 0.8)  # noqa: E731
    lo, hi = 0.0, 5.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if vol(mid) < vol(5.0) / 2 else (lo, mid)
    node = lo / 5 * 49  # 0-based node position of the half-volume height
    assert abs(m["centre_of_mass"] - (math.ceil(node) - 25)) <= 1
    assert m["centre_of_mass"] > 10  # strongly top-heavy
    assert m["balance"] == pytest.approx(25 * 4.5 - 25 * 0.5)
    assert m["product_of_distances"] == 2.0


def test_hand_built_bump_has_known_points():
    # R(t) = 6 t^2 (1-t)^2: widest at t = 1/2, inflections at t = 1/2 ± sqrt(3)/6.
    g = make([0, 0, 1, 0, 0])
    pts = characteristic_points(profiles(g))
    assert np.flatnonzero(pts.end[0]).tolist() == [0, 49]
    assert np.flatnonzero(pts.vertical_tangent[0]).tolist() == [25]
    t = 0.5 - math.sqrt(3) / 6
    assert np.flatnonzero(pts.inflection[0]).tolist() == [math.floor(t * 49), math.floor((1 - t) * 49)]
    assert not pts.corner.any()
    m = one(g)
    assert m["n_points"] == 5 and m["max_width_inside"] == 1
    assert m["inflection_spacing"] == pytest.approx(profiles(g).height[0, 38] - profiles(g).height[0, 10])


def test_every_break_and_cone_and_cylinder_are_finite():
    cases = [make([1] * 5), make([0, 1, 2, 3, 4]), make([0, 1.5, -1, 2, 0.3], (10, 25, 40)),
             make([5, -5, 5, -5, 5], (2, 18, 34)), make([0] * 5, (17, 33, 49))]
    for g in cases:
        for k, v in measures(g).items():
            assert np.isfinite(v).all(), k
    m = one(make([0, 1.5, -1, 2, 0.3], (10, 25, 40)))
    assert m["smoothness"] == 0
    assert m["n_points"] == 5  # ends + three corners; straight segments have no other points


@given(genotypes_strategy(max_size=16))
@settings(max_examples=80, deadline=None)
def test_measures_finite(g):
    m = measures(g)
    assert set(MEASURE_NAMES) <= set(m)
    for k, v in m.items():
        assert v.shape == (len(g),) and np.isfinite(v).all(), k


def test_batch_matches_literal_reference_implementation():
    g = sample(np.random.default_rng(3), 300)
    batch = measures(g)
    prof = profiles(g)
    for i in range(len(g)):
        corners = set(np.flatnonzero(prof.corner[i]).tolist())
        expected = ref.measures(prof.radius[i].tolist(), prof.height[i].tolist(), corners, prof.edge_degree[i].tolist())
        for k, v in expected.items():
            assert batch[k][i] == pytest.approx(v, rel=1e-9, abs=1e-9), (i, k)


@given(genotypes_strategy(max_size=16))
@settings(max_examples=80, deadline=None)
def test_flip_invariants(g):
    up, down = measures(g), measures(g.flip())
    for k in STYLE_INVARIANT:
        assert np.allclose(up[k], down[k], atol=1e-9), k
    assert np.allclose(up["end_angles"], -down["end_angles"], atol=1e-9)
    # Inflections sit on the node below the turn, so a flip moves each by one node;
    # the rest of the point set mirrors exactly, unless a run of exactly equal radii
    # or a perfectly straight run (no sign) makes the placement one-sided.
    prof = profiles(g)
    p_up, p_down = characteristic_points(prof), characteristic_points(profiles(g.flip()))
    dr, dh = np.diff(prof.radius, axis=1), np.diff(prof.height, axis=1)
    cross = dr[:, :-1] * dh[:, 1:] - dh[:, :-1] * dr[:, 1:]
    signed = (np.abs(dr) > 1e-9).all(axis=1) & (np.abs(cross) > 1e-12).all(axis=1)
    assert np.array_equal(p_up.corner, p_down.corner[:, ::-1])
    assert np.array_equal(p_up.vertical_tangent[signed], p_down.vertical_tangent[signed, ::-1])
    infl_up, infl_down = p_up.inflection, p_down.inflection[:, ::-1]
    shifted = np.zeros_like(infl_down)
    shifted[:, :-1] = infl_down[:, 1:]
    assert np.array_equal(infl_up[signed], shifted[signed])
    plain = ~p_up.inflection.any(axis=1) & signed
    for k in ("inflection_spacing", "product_of_distances"):
        assert np.allclose(up[k][plain], down[k][plain], atol=1e-9), k
    for k in ("balance", "balance_unweighted"):
        assert np.allclose(up[k][plain], -down[k][plain], atol=1e-9), k
    # SPEC's (k* - 1) - 25 is antisymmetric up to an offset: -1, or -2 when half falls on a node.
    assert np.isin(up["centre_of_mass"] + down["centre_of_mass"], [-2.0, -1.0]).all()
