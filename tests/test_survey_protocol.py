"""SPEC §8: designs, scoring, and the simulation that validates the protocol."""

import numpy as np
import pytest

from vaserender.survey.design import adaptive_choose, balanced_design
from vaserender.survey.kit_web import web_session
from vaserender.survey.prng import SessionRandom
from vaserender.survey.protocol import SimulationParams, simulate, spearman_rows, tally


def test_tally_scores_as_spec():
    trials = np.array([[0, 1, 2, 3], [0, 1, 2, 4]])
    out = tally(trials=trials, chosen=np.array([0, 3]), n_items=5)
    assert out["shown"].tolist() == [2, 2, 2, 1, 1]
    assert out["points"].tolist() == [2, -2, -2, -1, 3]
    assert out["score"].tolist() == pytest.approx([2 / 3, -2 / 3, -2 / 3, -0.5, 1.5])


def test_balanced_design_is_balanced_and_mixes_partners():
    rng = np.random.default_rng(0)
    d = balanced_design(n_items=24, n_trials=30, rng=rng)
    assert d.shape == (30, 4)
    assert all(len(set(row)) == 4 for row in d)
    counts = np.bincount(d.ravel(), minlength=24)
    assert counts.max() - counts.min() <= 1
    pairs = {}
    for row in d:
        for a in row:
            for b in row:
                if a < b:
                    pairs[(a, b)] = pairs.get((a, b), 0) + 1
    assert max(pairs.values()) <= 2  # partners vary: no pair meets more than twice in 30 trials
    positions = np.array([np.argsort(row) for row in d])
    assert len({tuple(p) for p in positions}) > 5  # screen positions shuffled


def test_adaptive_choose_takes_fewest_tested_and_similar_points():
    random = SessionRandom(1)
    points = np.array([0, 10, 11, 12, -9, 13, 40, 0.0])
    tests = np.array([5, 0, 5, 5, 5, 5, 5, 5.0])
    seen = set()
    for _ in range(40):
        pick = adaptive_choose(points=points, tests=tests, random=random)
        assert pick[0] == 1 and len(set(pick)) == 4
        assert set(pick) <= {1, 2, 3, 5}  # the 4 nearest in points: window q = 3
        seen.add(tuple(pick[1:]))
    assert len(seen) > 1  # the 3 others are drawn, not always the same order


def test_adaptive_choose_widens_the_window_and_breaks_anchor_ties_at_random():
    # Anchor candidates 0 and 4 (1 test each). Around 0 (points 0) the 4th nearest is
    # 3 away (items 0, 1, 2, 3); around 4 (points 20) it is 4 away (4, 5, 6, 7).
    points = np.array([0, 1, -2, 3, 20, 24, 17, 22, 9.0])
    tests = np.array([1, 2, 2, 2, 1, 2, 2, 2, 2.0])
    random = SessionRandom(5)
    anchors = set()
    for _ in range(40):
        pick = adaptive_choose(points=points, tests=tests, random=random)
        anchors.add(int(pick[0]))
        assert set(pick) == ({0, 1, 2, 3} if pick[0] == 0 else {4, 5, 6, 7})
    assert anchors == {0, 4}


def test_session_random_is_the_documented_recipe():
    # Frozen outputs of the integer recipe in vaserender.survey.prng (and survey.js).
    r = SessionRandom(0)
    assert [r.next_u32() for _ in range(4)] == [1684164658, 3653269916, 2939563536, 2141751570]
    r = SessionRandom(99)
    assert r.below(1000003) == 81433 and r.below(7) == 3
    assert r.shuffle(range(10)) == [6, 4, 9, 2, 1, 3, 0, 7, 8, 5]
    assert r.draw(range(10), 4) == [4, 8, 2, 5]
    assert SessionRandom(2**32 - 1).below(1000003) == 919712
    with pytest.raises(ValueError, match="unsigned 32-bit"):
        SessionRandom(2**32)


def test_session_random_spreads_its_draws_evenly():
    r = SessionRandom(2024)
    orders = [tuple(r.shuffle(range(4))) for _ in range(24_000)]
    counts = np.array(list({o: orders.count(o) for o in set(orders)}.values()))
    assert len(counts) == 24 and counts.min() > 850 and counts.max() < 1150  # 1000 each expected
    draws = np.array([r.draw(range(6), 2) for _ in range(30_000)])
    assert (draws[:, 0] != draws[:, 1]).all()
    assert np.abs(np.bincount(draws.ravel(), minlength=6) - 10_000).max() < 400


def test_simulated_run_is_the_web_session_without_checks():
    truth = np.random.default_rng(6).normal(size=12)
    result = simulate(truth, params=SimulationParams(runs=3), rng=np.random.default_rng(8))
    config = {"items": [{"id": str(i)} for i in range(12)], "design": "adaptive", "attention": [], "balanced": []}
    for r in range(3):
        screens = web_session({**config, "trials": int(result.trials[r])}, seed=int(result.seeds[r]),
                              choose=lambda s: int(np.argmax(truth[list(s.items)])))
        shown, won = np.array([s.items for s in screens]), np.array([s.chosen for s in screens])
        assert tally(trials=shown, chosen=won, n_items=12)["score"] == pytest.approx(result.scores[r], abs=0)


def test_spearman_rows_matches_scipy():
    from scipy.stats import spearmanr

    rng = np.random.default_rng(2)
    s, t = rng.normal(size=(3, 30)), rng.normal(size=30)
    s[0, :5] = 1.0  # ties
    assert spearman_rows(s, t) == pytest.approx([spearmanr(r, t).statistic for r in s])


def test_simulation_recovers_a_known_ranking():
    truth = np.random.default_rng(3).normal(size=60)
    result = simulate(truth, params=SimulationParams(runs=80), rng=np.random.default_rng(4))
    assert result.reached.all()
    assert result.spearman.min() > 0.8
    assert np.median(result.spearman) > 0.88
    # a participant who chooses at random recovers nothing
    noisy = simulate(truth, params=SimulationParams(runs=20, noise=1e6, max_trials=400), rng=np.random.default_rng(5))
    assert abs(np.median(noisy.spearman)) < 0.3


def test_simulation_is_reproducible():
    truth = np.arange(20.0)
    a = simulate(truth, params=SimulationParams(runs=5), rng=np.random.default_rng(9))
    b = simulate(truth, params=SimulationParams(runs=5), rng=np.random.default_rng(9))
    assert np.array_equal(a.scores, b.scores)
