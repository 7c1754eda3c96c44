import json

import numpy as np
import pytest

from vaserender import io
from vaserender.core.evaluate import assess
from vaserender.core.genotype import sample
from vaserender.core.measures import MEASURE_NAMES, MEASURE_VERSION, ORIENTATION_MEASURES, measures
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
    # A vase whose rim flares and whose mass sits high is preferred upright; flipped, inverted.
    g = make([0.0, -0.5, 0.0, 1.0, 1.8])
    up = assess(g, weights=FINAL, standardisation=table)
    down = assess(g.flip(), weights=FINAL, standardisation=table)
    assert up.prefers_upright[0] and not down.prefers_upright[0]
    assert up.orientation[0] == pytest.approx(down.orientation_inverted[0])
