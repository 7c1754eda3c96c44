import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vaserender.search import diversity as dv
from vaserender.search.ga import select as ga_select
from vaserender.core.genotype import sample


def radii(rng, n, nodes=50):
    return 0.5 + 1.5 * rng.random((n, nodes))


def test_pairwise_difference_is_spec_l1_and_symmetric(rng):
    r = radii(rng, 7)
    d = dv.pairwise_difference(r)
    assert d.shape == (7, 7)
    assert np.allclose(d, d.T) and np.allclose(np.diag(d), 0)
    assert d[2, 5] == pytest.approx(np.abs(r[2] - r[5]).sum())
    other = radii(rng, 3)
    assert dv.pairwise_difference(r, other)[4, 1] == pytest.approx(np.abs(r[4] - other[1]).sum())


def test_invariant_difference_ignores_orientation(rng):
    r = radii(rng, 4)
    flipped = r[:, ::-1]
    assert np.allclose(np.diag(dv.pairwise_difference(r, flipped, invariant=True)), 0)
    assert (dv.pairwise_difference(r, flipped) > 0).all()
    assert (dv.pairwise_difference(r, invariant=True) <= dv.pairwise_difference(r) + 1e-12).all()


def test_mean_pairwise_difference_by_hand():
    r = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])  # D: 1, 3, 2
    assert dv.mean_pairwise_difference(r) == pytest.approx(2.0)
    assert dv.mean_pairwise_difference(r[:1]) == 0.0


def test_distinct_designs_counts_close_pairs_as_one():
    base = np.full((1, 50), 1.0)
    # Three clusters, 0.1 apart inside (D = 5) and 1.0 apart between (D = 50).
    r = np.concatenate([base, base + 0.1, base + 1.0, base + 1.1, base + 0.5, base + 0.52])
    assert dv.distinct_designs(r, threshold=10) == 3
    assert dv.distinct_designs(r, threshold=1) == 6
    assert dv.distinct_designs(r, threshold=0) == 6
    # Identical copies are one design at any positive threshold.
    assert dv.distinct_designs(np.repeat(base, 5, axis=0), threshold=1e-9) == 1


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), count=st.integers(1, 15),
       threshold=st.floats(0, 30), invariant=st.booleans())
def test_selection_never_returns_two_designs_closer_than_threshold(seed, n, count, threshold, invariant):
    rng = np.random.default_rng(seed)
    r = dv.radii_of(sample(rng, n))
    score = rng.normal(size=n)
    picked = dv.select_diverse(r, score, count=count, threshold=threshold, invariant=invariant)
    assert 1 <= len(picked) <= min(count, n)
    assert len(set(picked.tolist())) == len(picked)
    assert picked[0] == np.argmax(score)
    d = dv.pairwise_difference(r[picked], invariant=invariant)
    assert (d[np.triu_indices(len(picked), 1)] >= threshold).all()
    assert (np.diff(score[picked]) <= 0).all()  # best first
    # Maximal: every vase left out is closer than the threshold to a picked one.
    if len(picked) < count:
        rest = np.setdiff1d(np.arange(n), picked)
        if rest.size:
            assert (dv.pairwise_difference(r[rest], r[picked], invariant=invariant).min(axis=1) < threshold).all()


def test_selection_prefers_the_better_of_two_similar_vases(rng):
    r = radii(rng, 3)
    r[1] = r[0] + 0.01  # D = 0.5 from vase 0
    picked = dv.select_diverse(r, np.array([1.0, 2.0, 0.5]), count=3, threshold=1.0)
    assert picked.tolist() == [1, 2]


def test_selection_differs_from_the_ga_penalty(rng):
    # The GA's select may return near-duplicates; select_diverse never does.
    r = np.concatenate([np.full((5, 50), 1.0) + 0.001 * np.arange(5)[:, None], radii(rng, 5)])
    score = np.r_[np.full(5, 10.0), np.zeros(5)]
    ga = ga_select(score, r, count=5, threshold=10, rule="scaled")
    assert len(set(ga.tolist()) & set(range(5))) > 1
    assert len(set(dv.select_diverse(r, score, count=5, threshold=10).tolist()) & set(range(5))) == 1


def test_coverage_and_cells():
    ranges, cells = np.array([[0.0, 1.0], [-2.0, 2.0]]), np.array([4, 2])
    d = np.array([[0.1, -1.0], [0.15, -1.5], [0.9, 1.0], [5.0, 9.0]])  # last one clips into the corner
    assert dv.cell_index(d, ranges=ranges, cells=cells).tolist() == [0, 0, 7, 7]
    assert dv.coverage(d, ranges=ranges, cells=cells) == pytest.approx(2 / 8)
    assert dv.coverage(np.zeros((0, 2)), ranges=ranges, cells=cells) == 0.0


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: dv.pairwise_difference(np.zeros(50)), "radii must have shape"),
        (lambda: dv.pairwise_difference(np.full((2, 50), np.nan)), "finite"),
        (lambda: dv.select_diverse(np.zeros((3, 50)), np.zeros(2), count=1), r"score must have shape \(3,\)"),
        (lambda: dv.select_diverse(np.zeros((3, 50)), np.zeros(3), count=0), "count must be >= 1"),
        (lambda: dv.distinct_designs(np.zeros((3, 50)), threshold=-1), "threshold must be >= 0"),
        (lambda: dv.coverage(np.zeros((3, 3)), ranges=[[0, 1], [0, 1]], cells=[2, 2]), r"shape \(n, 2\)"),
        (lambda: dv.coverage(np.zeros((3, 2)), ranges=[[0, 1], [1, 1]], cells=[2, 2]), "low < high"),
    ],
)
def test_bad_input_is_a_clear_error(call, message):
    with pytest.raises(ValueError, match=message):
        call()
