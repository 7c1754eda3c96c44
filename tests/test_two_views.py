"""One vase, two views, one record (SPEC §4), exactly, on every record the core and search make.

Within a record the inverted view has the same style values, bit for bit, and the
exact negatives of the orientation values; with the shipped table (orientation means
0) the orientation scores are exact negatives too, and ``prefers_upright`` says which
view has the higher one.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vaserender import io
from vaserender.core.evaluate import Evaluation, evaluate
from vaserender.core.genotype import BREAK_HIGH, BREAK_LOW, Genotypes
from vaserender.core.measures import MEASURE_VERSION, ORIENTATION_MEASURES, STYLE_MEASURES
from vaserender.core.scores import FINAL, FIRST
from vaserender.search.ga import EvolutionParams, evolve
from vaserender.search.map_elites import MapElitesParams, map_elites

TABLE = io.load_standardisation()


def genotype_batches(min_size=1, max_size=6):
    """Batches of genotypes, with and without breaks: 5 finite genes, breaks in range."""
    gene = st.floats(-4, 4, allow_nan=False, allow_infinity=False)
    brk = st.tuples(*[st.one_of(st.just(0), st.integers(int(lo), int(hi))) for lo, hi in zip(BREAK_LOW, BREAK_HIGH)])
    one = st.tuples(st.lists(gene, min_size=5, max_size=5), brk)
    return st.lists(one, min_size=min_size, max_size=max_size).map(
        lambda rows: Genotypes(x=np.array([r[0] for r in rows], dtype=float),
                               breaks=np.array([r[1] for r in rows], dtype=np.int64)))


def assert_two_views(e: Evaluation) -> None:
    up, down = e.upright, e.inverted
    for k in STYLE_MEASURES:
        assert np.array_equal(up.raw[k], down.raw[k]), k
        assert np.array_equal(up.standardised[k], down.standardised[k]), k
    for k in ORIENTATION_MEASURES:
        assert np.array_equal(down.raw[k], -np.asarray(up.raw[k])), k
        assert np.array_equal(down.standardised[k], -np.asarray(up.standardised[k])), k
    assert np.array_equal(up.style, down.style)
    assert np.array_equal(down.orientation, -up.orientation)
    assert np.array_equal(e.prefers_upright, up.orientation >= 0)


def assert_records(e: Evaluation, ids) -> None:
    for row, o in zip(e.records(ids), e.upright.orientation):
        assert row["measure_version"] == MEASURE_VERSION
        assert row["orientation_score"] == float(o) and row["orientation_score_inverted"] == -float(o)
        assert row["preferred_orientation"] == ("upright" if o >= 0 else "inverted")


@settings(max_examples=60, deadline=None)
@given(genotype_batches(), st.sampled_from([FINAL, FIRST]))
def test_evaluate_gives_one_record_in_two_exact_views(g, weights):
    e = evaluate(g, weights=weights, standardisation=TABLE)
    assert_two_views(e)
    assert_records(e, g.ids())
    assert_two_views(e[np.arange(len(g))[::-1]])
    assert_two_views(Evaluation.concatenate([e, e]))


@settings(max_examples=60, deadline=None)
@given(genotype_batches(), st.data())
def test_a_turned_record_swaps_its_views_and_keeps_its_style(g, data):
    e = evaluate(g, weights=FINAL, standardisation=TABLE)
    which = np.array(data.draw(st.lists(st.booleans(), min_size=len(g), max_size=len(g))))
    t = e.turned(which)
    assert_two_views(t)
    assert np.array_equal(t.upright.style, e.upright.style)
    assert np.array_equal(t.upright.orientation, np.where(which, -e.upright.orientation, e.upright.orientation))
    assert np.array_equal(t.prefers_upright, np.where(which, e.upright.orientation <= 0, e.prefers_upright))
    flipped = e.profiles.flip()
    assert np.array_equal(t.profiles.radius, np.where(which[:, None], flipped.radius, e.profiles.radius))
    assert_records(t, g.ids())
    back = t.turned(which)
    assert np.array_equal(back.upright.orientation, e.upright.orientation)
    assert np.array_equal(back.profiles.radius, e.profiles.radius)


@settings(max_examples=25, deadline=None)
@given(genotype_batches(min_size=2, max_size=5), st.integers(0, 2**32 - 1), st.sampled_from(["final", "first"]))
def test_an_evolved_population_carries_exact_two_view_records(g, seed, method):
    # Every member of the pool with O < 0 is turned over (final method), so records are turned often.
    params = EvolutionParams(method=method, population=len(g), generations=2, orientation_flip=1.0)
    r = evolve(np.random.default_rng(seed), params=params, weights=FINAL, standardisation=TABLE, initial=g)
    assert_two_views(r.evaluation)
    assert_records(r.evaluation, r.population.ids())
    assert np.array_equal(r.fitness, r.evaluation.fitness(method))
    if method == "final":
        assert (r.evaluation.upright.orientation >= 0).all()  # orientation_flip 1: every O < 0 was turned


def test_a_map_elites_archive_carries_exact_two_view_records():
    params = MapElitesParams(iterations=4, batch_size=10, emitters=2, orientation_flip=1.0)
    result = map_elites(np.random.default_rng(3), params=params, weights=FINAL, standardisation=TABLE)
    assert len(result.elites) > 0
    assert_two_views(result.evaluation)
    assert_records(result.evaluation, result.elites.ids())
