import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from scipy.stats import chi2_contingency

import reference_measures as ref
from vaserender.cli import main
from vaserender.core.calibration import DEFAULT_COUNT, DEFAULT_SEED, standardisation_table, viable_sample
from vaserender.core.genotype import Genotypes, sample
from vaserender.core.measures import (MEASURE_NAMES, MEASURE_VERSION, ORIENTATION_MEASURES, RATIOS_ORIGINAL,
                                      birkhoff_terms, measures, profile_measures)
from vaserender.core.points import CharacteristicPoints, characteristic_points
from vaserender.core.profile import Profiles, profiles
from vaserender.core.scores import WeightsError, standardisation_from_mapping
from vaserender.io import STANDARDISATION_FILE, load_standardisation

from conftest import make
from test_genotype import genotypes_strategy

STYLE_INVARIANT = ("n_points", "smoothness", "curvature_signed", "curvature_abs", "few_points", "max_width_inside")


def one(g):
    return {k: float(v[0]) for k, v in measures(g).items()}


def polyline(knots) -> Profiles:
    """A hand-built 50-node profile: straight segments between ``(node, radius)`` knots.

    Inner knots are corners and every segment is straight, so the characteristic points
    are exactly the knots. Node k sits at height 5 k / 49.
    """
    nodes, radii = zip(*knots)
    corner = np.zeros((1, 50), bool)
    corner[0, list(nodes[1:-1])] = True
    return Profiles(radius=np.interp(np.arange(50), nodes, radii)[None], height=np.linspace(0, 5, 50)[None],
                    corner=corner, edge_degree=np.ones((1, 49), np.int64), subdivisions=1)


def literal(p: Profiles, i: int = 0):
    corners = set(np.flatnonzero(p.corner[i]).tolist())
    return ref.measures(p.radius[i].tolist(), p.height[i].tolist(), corners, p.edge_degree[i].tolist())


def test_cylinder():
    m = one(make([1, 1, 1, 1, 1]))
    assert m["n_points"] == 2
    assert m["curvature_signed"] == 0 and m["curvature_abs"] == 0
    assert m["inflection_spacing"] == 5.0
    assert m["max_width_inside"] == 0 and m["smoothness"] == 1
    assert m["end_angles"] == pytest.approx(0.0, abs=1e-12)
    assert m["balance"] == pytest.approx(0.0, abs=1e-12) and m["balance_unweighted"] == 0
    assert m["product_of_distances"] == 1.0  # heights evenly spaced; no radius change
    # V(f) = c (f - 1): half of V(50) = 49 c is first reached at f* = 26, so M9 = 25 - 25.
    assert m["centre_of_mass"] == 0.0
    assert m["few_points"] == 8


def test_cone_widening_upwards():
    m = one(make([0, 1, 2, 3, 4]))  # radius 0.5 at the base to 4.5 at the rim, a straight line
    assert m["n_points"] == 2 and m["curvature_abs"] == pytest.approx(0.0, abs=1e-9)
    slope = math.atan2(5.0, 4.0)  # angle of the side to the ground
    assert m["end_angles"] == pytest.approx(math.pi - 2 * slope)
    # Node k (0-based) has r_k = u_k / 49 with u_k = 24.5 + 4 k, so V(f) is proportional to
    # sum_{k < f-1} (u_k^2 + u_{k+1}^2). The total is 1,784,604.5, half 892,302.25; the sum
    # is 853,238.5 up to node 38 (1-based) and 914,147 up to node 39: f* = 39, M9 = 38 - 25.
    assert m["centre_of_mass"] == 13.0
    assert m["balance"] == pytest.approx(25 * 4.5 - 25 * 0.5)
    assert m["product_of_distances"] == 2.0


def test_cone_narrowing_upwards():
    m = one(make([4, 3, 2, 1, 0]))
    # The same slabs from the other end: V(12) = 870,457.5 < 892,302.25 <= V(13) = 931,366
    # (same units as above), so f* = 13 and M9 = 12 - 25: the exact negative of the upward cone.
    assert m["centre_of_mass"] == -13.0
    assert m["end_angles"] == pytest.approx(-(math.pi - 2 * math.atan2(5.0, 4.0)))


def test_centre_of_mass_of_a_waisted_vase_against_the_formula():
    # Wide at the base, narrow above: most of the volume is low, so f* is below the middle.
    p = profiles(make([3, -2, 0, 0, 0]))
    r, h = p.radius[0], p.height[0]
    slabs = [math.pi * (r[k] ** 2 + r[k + 1] ** 2) * (h[k + 1] - h[k]) / 2 for k in range(49)]
    below = np.concatenate([[0.0], np.cumsum(slabs)])
    f_star = int(np.flatnonzero(below >= below[-1] / 2)[0]) + 1  # 1-based
    assert below[f_star - 2] < below[-1] / 2 <= below[f_star - 1]
    assert profile_measures(p)["centre_of_mass"][0] == (f_star - 1) - 25 < 0


def test_hand_built_bump_has_known_points():
    # R(t) = 6 t^2 (1-t)^2: widest at t = 1/2, inflections at t = 1/2 ± sqrt(3)/6.
    g = make([0, 0, 1, 0, 0])
    pts = characteristic_points(profiles(g))
    assert np.flatnonzero(pts.end[0]).tolist() == [0, 49]
    # A symmetric bump has one zero edge (24 -> 25); the point is the node after the last
    # signed edge, node 24 (0-based).
    assert np.flatnonzero(pts.vertical_tangent[0]).tolist() == [24]
    t = 0.5 - math.sqrt(3) / 6
    assert np.flatnonzero(pts.inflection[0]).tolist() == [math.floor(t * 49), math.floor((1 - t) * 49)]
    assert not pts.corner.any()
    m = one(g)
    assert m["n_points"] == 5 and m["max_width_inside"] == 1
    assert m["inflection_spacing"] == pytest.approx(profiles(g).height[0, 38] - profiles(g).height[0, 10])


def test_a_double_node_is_listed_twice():
    z = np.zeros((1, 50), bool)
    end, both = z.copy(), z.copy()
    end[0, [0, 49]] = True
    both[0, 20] = True
    pts = CharacteristicPoints(end=end, vertical_tangent=both, inflection=both, corner=z)
    index, valid = pts.listed()
    assert index[0].tolist() == [0, 20, 20, 49] and valid.all()
    assert pts.n_points.tolist() == [4]


def test_birkhoff_counters_are_per_relation_type():
    # Points at nodes 0, 10, 30, 49, all of width 1, heights 0, 50/49, 150/49, 5.
    # H (ratio set {1/2, 1, 2}): all 6 width pairs match; visited (0,1) (0,2) (0,3) (1,2)
    #   (1,3) (2,3), the counters allow (0,1), (0,2), (1,2): H = 3, every width counter ends at 3.
    # V: (d01, d12) = (50, 100)/49, ratio 1/2 exact; (d12, d23) = (100, 95)/49, 1.053 ~ 1;
    #   (d01, d13) = 0.256 and (d02, d23) = 1.58 are in no ratio: V = 2.
    # HV with its own counters: width 0 with d01 (1 / 1.0204 = 0.98 ~ 1), width 1 with d01,
    #   ... more match: HV = min(., 2) = 2. With counters shared with H every width is
    #   already at 3, so no HV relation would count (HV = 0, O = 5).
    # T: every tangent is vertical (no parallels, no perpendiculars), and no line along the
    #   axis direction meets the axis: T = 0.
    p = polyline([(0, 1.0), (10, 1.0), (30, 1.0), (49, 1.0)])
    terms = {k: float(v[0]) for k, v in birkhoff_terms(p, ratios=RATIOS_ORIGINAL).items()}
    assert terms == {"H": 3.0, "V": 2.0, "HV": 2.0, "T": 0.0}
    assert profile_measures(p)["birkhoff_original"][0] == pytest.approx(7 / 8)  # O / (2 N), N = 4
    assert literal(p)["birkhoff_original"] == pytest.approx(7 / 8)


def test_tangents_are_the_mean_of_raw_edges():
    # Points 0, 27, 49; edges dR = -1.1/27 below node 27, +1.9/22 above; dH = 5/49 = 0.102041.
    # Raw mean at node 27: (0.022811, 0.102041), 0.2199 rad from the axis. The vector from the
    # axis at height 0 to point 27, (0.8, 2.755102), is 0.2826 rad from it: 0.0627 <= ζ, a
    # crossing. The mean of the unit edges, (0.13762, 0.84601), is 0.1613 rad from the axis:
    # 0.1213 > ζ, no crossing. The base tangent (-0.040741, 0.102041) crosses the axis near the
    # rim's height (0.0167 from the vector (1.9, -5)) under either rule. Nothing else: T = 2.
    p = polyline([(0, 1.9), (27, 0.8), (49, 2.7)])
    assert birkhoff_terms(p, ratios=RATIOS_ORIGINAL)["T"][0] == 2.0


def test_axis_crossing_includes_the_point_itself():
    # Points 0, 48, 49; the top edge (-1.4, 0.102041) is 0.0728 rad from horizontal, so the
    # rim's tangent crosses the axis at the rim's own height (j = i): one crossing. The raw
    # tangent at 48, (-0.670833, 0.102041), is 0.1510 from horizontal: parallel to the rim's
    # (0.0782 apart, neither vertical), one pair. Without j = i, T would be 1.
    p = polyline([(0, 0.6), (48, 3.4), (49, 2.0)])
    assert birkhoff_terms(p, ratios=RATIOS_ORIGINAL)["T"][0] == 2.0


def test_ratio_ties_count():
    # Points at nodes 0, 9, 19, 49 of width 1. V compares d01 = 9 (units of 5/49) with
    # d12 = 10: |9/10 - 1| = 0.1 = ε exactly, which floating point puts just above ε. The other
    # triples, 9:30, 19:30 and 10:30, are in no ratio. With the slack V = 1, without it 0.
    p = polyline([(0, 1.0), (9, 1.0), (19, 1.0), (49, 1.0)])
    h = p.height[0]
    assert abs((h[9] - h[0]) / (h[19] - h[9]) - 1) > 0.1  # floating point alone would refuse it
    assert birkhoff_terms(p, ratios=RATIOS_ORIGINAL)["V"][0] == 1.0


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
    rng = np.random.default_rng(3)
    smooth = Genotypes(x=rng.standard_normal((300, 5)), breaks=np.zeros((300, 3), np.int64))
    g = Genotypes.concatenate([sample(rng, 300), smooth])
    batch = measures(g)
    prof = profiles(g)
    doubles = 0
    for i in range(len(g)):
        expected = literal(prof, i)
        for k, v in expected.items():
            assert batch[k][i] == pytest.approx(v, rel=1e-9, abs=1e-9), (i, k)
        pts = ref.points(prof.radius[i].tolist(), prof.height[i].tolist(),
                         set(np.flatnonzero(prof.corner[i]).tolist()), prof.edge_degree[i].tolist())
        doubles += bool(pts[1] & pts[2])
    assert doubles > 0  # the sample exercises nodes of two types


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
    # M9 of the flipped genotype is the exact negative (no slab sum lands exactly on half).
    assert np.array_equal(up["centre_of_mass"], -down["centre_of_mass"])


#: N of the original's 30 random smooth 5-point forms (SPEC §10).
ORIGINAL_N = {3: 6, 4: 3, 5: 14, 6: 6, 7: 1}


def test_n_distribution_matches_the_original_thirty_forms():
    # 2,000 random smooth vases against the original's 30, as a 2 x 4 contingency table. N is
    # pooled into {<=3}, {4}, {5}, {>=6} so that every expected count in the original's row is
    # at least 4 (with 30 forms, N = 2 and N = 7 alone expect under 2). At the 5 % level the
    # test rejects "both samples come from one distribution"; with this seed p = 0.55
    # (ours: 498, 326, 856, 320).
    rng = np.random.default_rng(2012)
    g = Genotypes(x=rng.standard_normal((2000, 5)), breaks=np.zeros((2000, 3), np.int64))
    n = measures(g)["n_points"]
    ours = [np.sum(n <= 3), np.sum(n == 4), np.sum(n == 5), np.sum(n >= 6)]
    theirs = [ORIGINAL_N[3], ORIGINAL_N[4], ORIGINAL_N[5], ORIGINAL_N[6] + ORIGINAL_N[7]]
    statistic, p, dof, expected = chi2_contingency([ours, theirs])
    assert dof == 3 and expected[1].min() >= 4
    assert p > 0.05, (ours, p)


def test_shipped_standardisation_is_the_output_of_calibrate(tmp_path):
    out = tmp_path / "table.json"
    result = CliRunner().invoke(main, ["calibrate", "-o", str(out)])
    assert result.exit_code == 0, result.output
    fresh, shipped = json.loads(out.read_text()), json.loads(STANDARDISATION_FILE.read_text())
    fresh.pop("software"), shipped.pop("software")
    assert fresh == shipped
    table = load_standardisation()
    assert table.measure_version == MEASURE_VERSION == 2
    assert table.info["seed"] == DEFAULT_SEED and table.info["genotypes"] == DEFAULT_COUNT


def test_standardisation_table_over_viable_vases_in_both_views():
    table = standardisation_table(count=2000, seed=5)
    g, drawn = viable_sample(np.random.default_rng(5), 2000)
    assert len(g) == 2000 and (profiles(g).max_radius <= 2).all() and drawn == table.info["drawn"] > 2000
    raw = measures(g)
    for k in MEASURE_NAMES:
        if k in ORIENTATION_MEASURES:  # the inverted view negates: mean 0, std the root mean square
            assert table.mean[k] == 0.0
            assert table.std[k] == pytest.approx(np.sqrt(np.mean(raw[k] ** 2)), rel=1e-12), k
        else:  # the inverted view repeats the style values
            assert table.mean[k] == pytest.approx(raw[k].mean(), rel=1e-12), k
            assert table.std[k] == pytest.approx(raw[k].std() or 1.0, rel=1e-12), k


def test_standardisation_knows_its_measure_version():
    entry = {k: {"mean": 0.0, "std": 1.0} for k in MEASURE_NAMES}
    assert standardisation_from_mapping({"measures": entry}, name="old").measure_version == 1
    assert standardisation_from_mapping({"measure_version": 2, "measures": entry}, name="new").measure_version == 2
    with pytest.raises(WeightsError, match="measure_version"):
        standardisation_from_mapping({"measure_version": "2", "measures": entry}, name="bad")
