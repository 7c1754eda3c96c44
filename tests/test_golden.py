"""Golden values: numbers that pin what the selection and the labels mean.

* The GA's similarity penalty (SPEC §6) on hand-built pools, under both rules, with
  the penalised scores worked out by hand.
* The labels of a few hand-picked vases under the final weights (SPEC §4–6) and the
  shipped standardisation: frozen in :data:`GOLDEN`, compared with
  :func:`vaserender.core.evaluate.evaluate`, and recomputed from a literal reading of
  SPEC (the measure oracle of ``reference_measures`` and the weighted sums by hand).
* Facts that hold whatever the standardisation table says.

Regenerating :data:`GOLDEN` after a deliberate change to a measure, the weights or the
shipped standardisation table::

    PYTHONPATH=. python tests/test_golden.py

prints the table to paste over :data:`GOLDEN`. Review every changed label (a sign
change of an orientation score, a preferred orientation that flips) before committing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_measures as ref
from vaserender import io
from vaserender.core.evaluate import evaluate
from vaserender.core.genotype import Genotypes, sample
from vaserender.core.profile import profiles
from vaserender.core.scores import FINAL, Standardisation
from vaserender.search.ga import select

# ------------------------------------------------------------------ the GA's penalty
# select() greedily takes the highest score, then lowers the score of every open
# candidate c with D(c, chosen) < threshold, D the L1 distance of the radii:
#   "scaled" (final method):  by (threshold - D) / threshold
#   "linear" (first method):  by  threshold - D


def pool(*positions: float, nodes: int = 1) -> np.ndarray:
    """Radii ``(k, 50)``: all 1.0, plus ``position / nodes`` on the first ``nodes`` nodes.

    So ``D`` between two rows is exactly the difference of their positions.
    """
    radii = np.ones((len(positions), 50))
    radii[:, :nodes] += np.asarray(positions, dtype=float)[:, None] / nodes
    return radii


#            A      B     C     F     G
POSITIONS = (0.0, 2.0, 7.5, 30.0, 31.0)
FITNESS = np.array([10.0, 9.5, 9.0, 7.0, 6.9])
# Distances: A-B 2, A-C 7.5, B-C 5.5, F-G 1; A, B, C are 22.5 or more from F and G.
#
# scaled:  take A (10).  B: 9.5 - (10-2)/10 = 8.7;  C: 9.0 - (10-7.5)/10 = 8.75.
#          take C (8.75). B: 8.7 - (10-5.5)/10 = 8.25.
#          take B (8.25), then F (7.0).                      -> [A, C, B, F]
# linear:  take A (10).  B: 9.5 - 8 = 1.5;  C: 9.0 - 2.5 = 6.5.
#          take F (7.0).  G: 6.9 - (10-1) = -2.1.
#          take C (6.5).  B: 1.5 - (10-5.5) = -3.0.
#          take G (-2.1, above B's -3.0).                     -> [A, F, C, G]
# The final rule keeps near neighbours of the best; the first rule spreads out and
# drops B, the second-best vase, altogether.


@pytest.mark.parametrize("rule, expected", [("scaled", [0, 2, 1, 3]), ("linear", [0, 3, 2, 4])])
def test_the_two_rules_choose_different_members(rule, expected):
    chosen = select(FITNESS, pool(*POSITIONS), count=4, threshold=10.0, rule=rule)
    assert chosen.tolist() == expected


# One chosen vase A (fitness 10, position 0) and a candidate B (fitness 9.5) at
# distance D, spread over 4 nodes (so D is the L1 sum, not the largest or the L2
# difference). A far competitor Z with fitness z is taken second iff z > B's
# penalised score; two competitors just either side of it pin that score.
PENALISED = [
    # rule,    threshold, D,    B after A is taken (by hand)
    ("scaled", 10.0, 2.0, 9.5 - 8.0 / 10),  # 8.7
    ("linear", 10.0, 2.0, 9.5 - 8.0),  # 1.5
    ("scaled", 10.0, 0.0, 9.5 - 1.0),  # an exact duplicate loses the whole unit: 8.5
    ("linear", 10.0, 0.0, 9.5 - 10.0),  # -0.5
    ("scaled", 4.0, 2.0, 9.5 - 2.0 / 4),  # the scale is the threshold, not 10: 9.0
    ("linear", 4.0, 2.0, 9.5 - 2.0),  # 7.5
    ("scaled", 10.0, 9.5, 9.5 - 0.5 / 10),  # just inside: 9.45
    ("scaled", 10.0, 10.0, 9.5),  # exactly at the threshold: untouched
    ("linear", 10.0, 10.0, 9.5),
    ("scaled", 10.0, 12.0, 9.5),  # beyond: neither lowered nor raised
    ("linear", 10.0, 12.0, 9.5),
]


@pytest.mark.parametrize("rule, threshold, distance, penalised", PENALISED)
def test_penalised_score_by_hand(rule, threshold, distance, penalised):
    radii = pool(0.0, distance, 100.0, nodes=4)
    for z, second in ((penalised - 1e-9, 1), (penalised + 1e-9, 2)):
        chosen = select(np.array([10.0, 9.5, z]), radii, count=2, threshold=threshold, rule=rule)
        assert chosen.tolist() == [0, second], (z, chosen)


def test_penalties_add_up_over_chosen_members():
    # A at 0 (10), B at 6 (9.9), X at 3 (9.8): X is 3 from both A and B. F far away.
    # scaled: take A; B: 9.9 - 0.4 = 9.5, X: 9.8 - 0.7 = 9.1. Take B; X: 9.1 - 0.7 = 8.4.
    # With F at 8.5, F comes third; had X lost only one penalty (9.1) it would.
    radii = pool(0.0, 6.0, 3.0, 50.0)
    for f, third in ((8.5, 3), (8.3, 2)):
        chosen = select(np.array([10.0, 9.9, 9.8, f]), radii, count=3, threshold=10.0, rule="scaled")
        assert chosen.tolist() == [0, 1, third]


@pytest.mark.parametrize("rule", ["scaled", "linear"])
def test_a_chosen_member_is_not_taken_again(rule):
    # A dominates: even lowered by its own distance 0 it would stay on top, so only
    # closing it after it is taken keeps the selection a set of distinct vases.
    radii = pool(0.0, 1.0, 2.0, 3.0)
    chosen = select(np.array([100.0, 1.0, 0.9, 0.8]), radii, count=4, threshold=10.0, rule=rule)
    assert sorted(chosen.tolist()) == [0, 1, 2, 3] and chosen[0] == 0


# ------------------------------------------------------------------ golden labels
# SPEC §5 Table B, few_points at its single value 0.1; style measures 1–6, then
# orientation measures 7–9.
TABLE_B_STYLE = {
    "birkhoff_original": 0.2082,
    "curvature_abs": 0.0916,
    "inflection_spacing": 0.1628,
    "few_points": 0.1,
    "product_of_distances": 0.0594,
    "smoothness": 0.3035,
}
TABLE_B_ORIENTATION = {"end_angles": 0.3970, "balance": 0.1891, "centre_of_mass": 0.0}

# name: genes x, breaks, then under FINAL and the shipped standardisation:
# preferred orientation (None: a tie, decided by rounding), style score S, and the
# orientation score O of the upright (as stored) and the inverted view.
# fmt: off
GOLDEN = {
    #  name            x                                             breaks        preferred   S                     O upright               O inverted
    "cylinder":       ([1.0, 1.0, 1.0, 1.0, 1.0],                   (0, 0, 0),    None,       0.5481465046196319,   -4.999820723503208e-16, 4.999820723503208e-16),
    "cone_widening":  ([0.0, 0.25, 0.5, 0.75, 1.0],                 (0, 0, 0),    "upright",  0.48320858623020835,  0.3408045884459604,     -0.3408045884459604),
    "cone_narrowing": ([1.0, 0.75, 0.5, 0.25, 0.0],                 (0, 0, 0),    "inverted", 0.48320858623020835,  -0.3408045884459613,    0.3408045884459613),
    "bump":           ([0.0, 0.0, 1.0, 0.0, 0.0],                   (0, 0, 0),    "inverted", 0.028434288370098287, -0.007846360641033454,  0.007846360641033454),
    "broken":         ([0.2, 0.9, -0.3, 0.6, 0.1],                  (10, 25, 40), "upright",  -0.4781364905705403,  0.02812639711902707,    -0.02812639711902707),
    "random":         ([-0.0219, 0.4959, -1.9108, 0.1471, -0.9069], (0, 0, 0),    "inverted", -0.16792834994355135, -0.43001368532327333,   0.43001368532327333),
}
# fmt: on


def golden_genotypes(names=tuple(GOLDEN)) -> Genotypes:
    return Genotypes(x=np.array([GOLDEN[n][0] for n in names], dtype=float), breaks=np.array([GOLDEN[n][1] for n in names]))


def package_labels(g: Genotypes) -> list[tuple[str | None, float, float, float]]:
    """(preferred, S, O upright, O inverted) of each vase, from evaluate()."""
    e = evaluate(g, weights=FINAL, standardisation=io.load_standardisation())
    rows = []
    for i in range(len(g)):
        up, down = float(e.upright.orientation[i]), float(e.inverted.orientation[i])
        tie = abs(up - down) <= 1e-12
        preferred = None if tie else ("upright" if e.prefers_upright[i] else "inverted")
        rows.append((preferred, float(e.upright.style[i]), up, down))
    return rows


def oracle_end_angles(R: list[float], H: list[float]) -> float:
    """SPEC M7: acos of the radial part of the unit bottom edge minus that of the top edge."""
    bottom = (R[0] - R[1]) / math.hypot(R[0] - R[1], H[0] - H[1])
    top = (R[-1] - R[-2]) / math.hypot(R[-1] - R[-2], H[-1] - H[-2])
    return math.acos(bottom) - math.acos(top)


def oracle_measures(g: Genotypes, i: int) -> dict[str, float]:
    """Raw measures of vase ``i`` from the one-vase oracle (M7 from SPEC where the oracle lacks it)."""
    p = profiles(g)
    R, H = p.radius[i].tolist(), p.height[i].tolist()
    corners = set(np.flatnonzero(p.corner[i]).tolist())
    return {"end_angles": oracle_end_angles(R, H), **ref.measures(R, H, corners, p.edge_degree[i].tolist())}


def oracle_labels(g: Genotypes, i: int, table: Standardisation) -> tuple[str | None, float, float, float]:
    """(preferred, S, O upright, O inverted) by hand: m = (M - mean) / std, S and O weighted sums.

    The inverted view keeps the style values and negates the orientation values (SPEC §4).
    """
    raw = oracle_measures(g, i)

    def m(name: str, sign: float = 1.0) -> float:
        return (sign * raw[name] - table.mean[name]) / table.std[name]

    weighted = {**TABLE_B_STYLE, **TABLE_B_ORIENTATION}
    missing = [k for k, w in weighted.items() if w != 0 and k not in raw]
    assert not missing, f"the oracle lacks weighted measures {missing}"
    style = sum(w * m(k) for k, w in TABLE_B_STYLE.items() if w != 0)
    up = sum(w * m(k) for k, w in TABLE_B_ORIENTATION.items() if w != 0)
    down = sum(w * m(k, -1.0) for k, w in TABLE_B_ORIENTATION.items() if w != 0)
    preferred = None if abs(up - down) <= 1e-12 else ("upright" if up > down else "inverted")
    return preferred, style, up, down


def test_table_b_is_the_final_weight_table():
    assert dict(FINAL.values) == {**TABLE_B_STYLE, **TABLE_B_ORIENTATION}


@pytest.mark.parametrize("name", list(GOLDEN))
def test_golden_labels_are_frozen(name):
    preferred, style, up, down = package_labels(golden_genotypes([name]))[0]
    _, _, want_preferred, want_style, want_up, want_down = GOLDEN[name]
    assert preferred == want_preferred
    assert style == pytest.approx(want_style, rel=1e-9, abs=1e-12)
    assert up == pytest.approx(want_up, rel=1e-9, abs=1e-12)
    assert down == pytest.approx(want_down, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("name", list(GOLDEN))
def test_oracle_agrees_with_the_package(name):
    g = golden_genotypes([name])
    table = io.load_standardisation()
    e = evaluate(g, weights=FINAL, standardisation=table)
    for k, v in oracle_measures(g, 0).items():
        assert float(e.upright.raw[k][0]) == pytest.approx(v, rel=1e-9, abs=1e-9), k
    preferred, style, up, down = oracle_labels(g, 0, table)
    assert package_labels(g)[0][0] == preferred
    assert float(e.upright.style[0]) == pytest.approx(style, rel=1e-9, abs=1e-12)
    assert float(e.upright.orientation[0]) == pytest.approx(up, rel=1e-9, abs=1e-12)
    assert float(e.inverted.orientation[0]) == pytest.approx(down, rel=1e-9, abs=1e-12)


# ------------------------------------------------- facts independent of the table


def centred(table: Standardisation) -> Standardisation:
    """``table`` with the orientation means at 0, as a calibration over both views of every vase gives."""
    mean = {k: (0.0 if k in TABLE_B_ORIENTATION or k == "balance_unweighted" else v) for k, v in table.mean.items()}
    return Standardisation(mean=mean, std=table.std, info=table.info)


def facts_sample() -> Genotypes:
    return Genotypes.concatenate([golden_genotypes(), sample(np.random.default_rng(7), 200)])


def test_the_two_views_share_style_values_exactly():
    g = facts_sample()
    e = evaluate(g, weights=FINAL, standardisation=io.load_standardisation())
    assert np.array_equal(e.upright.style, e.inverted.style)
    for k in TABLE_B_STYLE:
        assert np.array_equal(e.upright.raw[k], e.inverted.raw[k]), k
        assert np.array_equal(e.upright.standardised[k], e.inverted.standardised[k]), k
    for k in (*TABLE_B_ORIENTATION, "balance_unweighted"):
        assert np.array_equal(e.inverted.raw[k], -e.upright.raw[k]), k


def test_preferred_orientation_ignores_the_means_and_follows_a_positive_score():
    # O_up - O_inv = 2 Σ w M / std: the means cancel, so centring the table changes
    # no preferred orientation; with a centred table O_inv = -O_up, so a vase with
    # a positive orientation score prefers upright and one with a negative score not.
    g = facts_sample()
    shipped = evaluate(g, weights=FINAL, standardisation=io.load_standardisation())
    e = evaluate(g, weights=FINAL, standardisation=centred(io.load_standardisation()))
    decided = np.abs(e.upright.orientation) > 1e-12
    assert decided.sum() > 190
    assert np.array_equal(shipped.prefers_upright[decided], e.prefers_upright[decided])
    assert np.allclose(e.inverted.orientation, -e.upright.orientation, rtol=0, atol=1e-12)
    assert np.array_equal(e.prefers_upright[decided], e.upright.orientation[decided] > 0)
    assert e.prefers_upright.any() and not e.prefers_upright.all()


def test_cones_orientation_measures_have_the_signs_of_spec():
    # Widening upward: the base meets the ground at a steep outward angle and the rim
    # flares (M7 > 0), width and volume sit high (M8 > 0, M9 > 0). Narrowing: all < 0.
    # Only the two ends are characteristic points, so the unweighted balance is 0.
    e = evaluate(golden_genotypes(["cone_widening", "cone_narrowing"]), weights=FINAL,
                 standardisation=io.load_standardisation())
    raw = e.upright.raw
    for k in ("end_angles", "balance", "centre_of_mass"):
        assert raw[k][0] > 0 > raw[k][1], k
    assert raw["balance_unweighted"].tolist() == [0.0, 0.0]
    assert e.prefers_upright.tolist() == [True, False]
    assert raw["end_angles"][0] == pytest.approx(math.pi - 2 * math.atan2(5.0, 1.0))  # side slope: 1 wider over 5 up
    assert raw["balance"][0] == pytest.approx(25 * 1.5 - 25 * 0.5)


def test_a_cylinder_has_no_preferred_orientation():
    e = evaluate(golden_genotypes(["cylinder"]), weights=FINAL, standardisation=io.load_standardisation())
    for k in ("end_angles", "balance", "balance_unweighted"):
        assert abs(float(e.upright.raw[k][0])) <= 1e-12, k
    assert float(e.upright.orientation[0]) == pytest.approx(float(e.inverted.orientation[0]), abs=1e-12)


def print_table() -> None:
    """Print :data:`GOLDEN` recomputed by the package, in the layout above."""
    rows = package_labels(golden_genotypes())
    print("GOLDEN = {")
    for name, (preferred, style, up, down) in zip(GOLDEN, rows):
        x, breaks = GOLDEN[name][:2]
        label = "None" if preferred is None else f'"{preferred}"'
        cells = [f'"{name}":', f"({list(x)},", f"{tuple(breaks)},", f"{label},", f"{style!r},", f"{up!r},", f"{down!r}),"]
        widths = [18, 46, 14, 12, 22, 24, 0]
        print("    " + "".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip())
    print("}")


if __name__ == "__main__":
    print_table()
