import json

import numpy as np
import pytest

from vaserender import io
from vaserender.core.evaluate import Evaluation, evaluate
from vaserender.core.genotype import sample
from vaserender.core.measures import MEASURE_NAMES, MEASURE_VERSION, ORIENTATION_MEASURES, STYLE_MEASURES, measures
from vaserender.core.profile import profiles
from vaserender.core.scores import FINAL, FIRST, Weights, WeightsError, constrained, orientation_score, style_score

from conftest import make


def test_presets_hold_the_published_tables():
    assert FIRST.get("birkhoff_modified") == 0.0486 and FIRST.get("end_angles") == 0.3970
    assert FIRST.get("balance_unweighted") == 0.0859 and FIRST.get("balance") == 0
    assert FINAL.get("birkhoff_original") == 0.2082 and FINAL.get("balance") == 0.1891
    assert FINAL.get("few_points") == 0.1 and FINAL.get("curvature_abs") == 0.0916


def test_unknown_or_bad_weights_are_rejected():
    with pytest.raises(WeightsError, match="unknown measure 'beauty'"):
        Weights(values={"beauty": 1.0})
    with pytest.raises(WeightsError, match="must be finite"):
        Weights(values={"smoothness": float("nan")})
    with pytest.raises(WeightsError, match="must be a number"):
        Weights(values={"smoothness": "high"})


def test_weights_file_round_trip(tmp_path):
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"smoothness": 0.5, "end_angles": -0.25}))
    w = io.load_weights(str(path))
    assert w.to_dict() == {"smoothness": 0.5, "end_angles": -0.25}
    with pytest.raises(io.InputError, match="unknown weights 'nonsense'"):
        io.load_weights("nonsense")
    path.write_text(json.dumps({"smoothnes": 1}))
    with pytest.raises(io.InputError, match="w.json.*unknown measure 'smoothnes'"):
        io.load_weights(str(path))


def test_shipped_standardisation_matches_a_fresh_sample():
    table = io.load_standardisation()
    assert table.info["genotypes"] == 100_000 and table.measure_version == MEASURE_VERSION
    g = sample(np.random.default_rng(99), 40_000)
    g = g[profiles(g).max_radius <= 2]  # SPEC: over vases within the radius limit, both views
    raw = measures(g)
    raw_flip = {k: -v if k in ORIENTATION_MEASURES else v for k, v in raw.items()}
    for k in MEASURE_NAMES:
        both = np.concatenate([raw[k], raw_flip[k]])
        assert both.mean() == pytest.approx(table.mean[k], abs=0.05 * table.std[k]), k
        assert both.std() == pytest.approx(table.std[k], rel=0.05), k


def test_scores_are_weighted_sums_of_standardised_measures():
    table = io.load_standardisation()
    g = sample(np.random.default_rng(4), 50)
    std = table.apply(measures(g))
    s = style_score(std, FINAL)
    expected = sum(FINAL.get(k) * std[k] for k in ("birkhoff_original", "curvature_abs", "inflection_spacing",
                                                  "few_points", "product_of_distances", "smoothness"))
    assert np.allclose(s, expected)
    o = orientation_score(std, FINAL)
    assert np.allclose(o, 0.397 * std["end_angles"] + 0.1891 * std["balance"])


def test_radius_constraint():
    assert constrained(np.array([1.0, 2.0]), np.array([1.9, 2.1])).tolist() == [1.0, -40.0]


def test_preferred_orientation_follows_orientation_scores():
    table = io.load_standardisation()
    # A vase whose rim flares and whose mass sits high is preferred upright; turned over, inverted.
    g = make([0.0, -0.5, 0.0, 1.0, 1.8])
    up = evaluate(g, weights=FINAL, standardisation=table)
    down = up.turned(np.array([True]))
    assert up.prefers_upright[0] and not down.prefers_upright[0]
    assert up.upright.orientation[0] > 0 > up.inverted.orientation[0]
    assert down.upright.orientation[0] == up.inverted.orientation[0]
    assert [r["preferred_orientation"] for r in up.records(["a"]) + down.records(["a"])] == ["upright", "inverted"]


@pytest.fixture(scope="module")
def scored():
    """Random vases, about a third of them with breaks, under table B."""
    g = sample(np.random.default_rng(21), 400)
    assert (g.breaks != 0).any(axis=1).mean() > 0.2
    return g, evaluate(g, weights=FINAL, standardisation=io.load_standardisation())


def test_both_views_share_one_record(scored):
    _, e = scored
    for k in STYLE_MEASURES:
        assert np.array_equal(e.inverted.raw[k], e.upright.raw[k]), k
    for k in ORIENTATION_MEASURES:
        assert np.array_equal(e.inverted.raw[k], -e.upright.raw[k]), k
    assert np.array_equal(e.inverted.style, e.upright.style)
    assert (e.upright.orientation != e.inverted.orientation).any()
    # The upright view is the vase measured as stored, once.
    raw = measures(scored[0])
    assert all(np.allclose(e.upright.raw[k], raw[k]) for k in MEASURE_NAMES)


def test_fitness_of_each_method_and_the_radius_limit(scored):
    _, e = scored
    wide = e.max_radius > 2
    assert wide.any() and not wide.all()
    first, final, birkhoff = (e.fitness(m) for m in ("first", "final", "birkhoff"))
    assert (first[wide] == -40).all() and (final[wide] == -40).all() and (birkhoff[wide] == -40).all()
    assert np.allclose(first[~wide], (e.upright.style + e.upright.orientation)[~wide])
    assert np.array_equal(final[~wide], e.upright.style[~wide])
    assert np.array_equal(birkhoff[~wide], e.upright.raw["birkhoff_modified"][~wide])
    with pytest.raises(ValueError, match="method must be one of"):
        e.fitness("best")


def test_a_turned_record_swaps_its_views_and_mirrors_its_profile(scored):
    g, e = scored
    which = np.arange(len(g)) % 3 == 0
    t = e.turned(which)
    assert np.array_equal(t.upright.orientation[which], e.inverted.orientation[which])
    assert np.array_equal(t.inverted.orientation[which], e.upright.orientation[which])
    assert np.array_equal(t.upright.orientation[~which], e.upright.orientation[~which])
    assert np.array_equal(t.upright.style, e.upright.style) and np.array_equal(t.fitness("final"), e.fitness("final"))
    flipped = profiles(g[which].flip())
    assert np.allclose(t.profiles.radius[which], flipped.radius) and np.allclose(t.profiles.height[which], flipped.height)
    assert np.array_equal(t.profiles.radius[~which], e.profiles.radius[~which])
    assert np.array_equal(t.turned(which).upright.orientation, e.upright.orientation)


def test_rows_and_concatenation_keep_each_vase_with_its_record(scored):
    g, e = scored
    order = np.array([5, 2, 9])
    parts = Evaluation.concatenate([e[order], e[10:12]])
    assert len(parts) == 5
    want = np.r_[order, 10, 11]
    assert np.array_equal(parts.upright.style, e.upright.style[want])
    assert np.array_equal(parts.inverted.raw["balance"], e.inverted.raw["balance"][want])
    assert np.array_equal(parts.profiles.radius, e.profiles.radius[want])
    rows = e[order].records(["a", "b", "c"])
    assert [r["id"] for r in rows] == ["a", "b", "c"]
    assert rows[1]["style_score"] == e.upright.style[2]
    assert rows[1]["orientation_score_inverted"] == e.inverted.orientation[2]
    assert rows[1]["exceeds_max_radius"] == bool(e.max_radius[2] > 2)
