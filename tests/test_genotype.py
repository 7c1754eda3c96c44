import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vaserender.core.genotype import BREAK_HIGH, BREAK_LOW, GenotypeError, Genotypes, from_records, sample

from conftest import make


def genotypes_strategy(max_size=8):
    gene = st.floats(-4, 4, allow_nan=False)
    brk = [st.one_of(st.just(0), st.integers(int(lo), int(hi))) for lo, hi in zip(BREAK_LOW, BREAK_HIGH)]
    one = st.tuples(st.lists(gene, min_size=5, max_size=5), st.tuples(*brk))
    return st.lists(one, min_size=1, max_size=max_size).map(
        lambda rows: Genotypes(x=np.array([r[0] for r in rows]), breaks=np.array([r[1] for r in rows]))
    )


def test_sample_shapes_and_break_statistics(rng):
    g = sample(rng, 20000)
    assert g.x.shape == (20000, 5) and g.breaks.shape == (20000, 3)
    assert abs(g.x.mean()) < 0.02 and abs(g.x.std() - 1) < 0.02
    present = g.breaks != 0
    assert np.allclose(present.mean(axis=0), 0.2, atol=0.01)
    for k in range(3):
        values = g.breaks[present[:, k], k]
        assert values.min() == BREAK_LOW[k] and values.max() == BREAK_HIGH[k]


def test_sample_is_reproducible():
    a = sample(np.random.default_rng(7), 10)
    b = sample(np.random.default_rng(7), 10)
    assert a == b and a.ids() == b.ids()


@given(genotypes_strategy())
def test_flip_twice_is_identity(g):
    assert g.flip().flip() == g


def test_flip_mirrors_breaks():
    g = make([1, 2, 3, 4, 5], (5, 20, 40))
    f = g.flip()
    assert f.x.tolist() == [[5, 4, 3, 2, 1]]
    assert f.breaks.tolist() == [[11, 31, 46]]
    assert make([0] * 5, (0, 18, 0)).flip().breaks.tolist() == [[0, 33, 0]]


def test_ids_are_stable_and_content_based():
    g = make([0.1, 0.2, 0.3, 0.4, 0.5], (0, 20, 0))
    assert g.ids() == make([0.1, 0.2, 0.3, 0.4, 0.5], (0, 20, 0)).ids()
    assert g.ids() != make([0.1, 0.2, 0.3, 0.4, 0.5], (0, 21, 0)).ids()
    assert g.ids() != g.flip().ids()
    assert len(g.ids()[0]) == 12


@pytest.mark.parametrize(
    "record, message",
    [
        ({"x": [1, 2, 3, 4], "breaks": [0, 0, 0]}, "field 'x' must be a list of 5"),
        ({"x": [1, 2, 3, 4, "a"], "breaks": [0, 0, 0]}, "field 'x[4]' must be a number"),
        ({"x": [1, 2, float("nan"), 4, 5], "breaks": [0, 0, 0]}, "field 'x[2]' must be finite"),
        ({"x": [1, 2, 3, 4, 5], "breaks": [0, 1, 0]}, "field 'breaks[1]' = 1 is out of range"),
        ({"x": [1, 2, 3, 4, 5], "breaks": [18, 0, 0]}, "field 'breaks[0]' = 18 is out of range"),
        ({"x": [1, 2, 3, 4, 5], "breaks": [0, 0, 2.5]}, "field 'breaks[2]' must be an integer"),
        ({"x": [1, 2, 3, 4, 5]}, "field 'breaks' is missing"),
        ({"breaks": [0, 0, 0]}, "field 'x' is missing"),
        ({"x": [1, 2, True, 4, 5], "breaks": [0, 0, 0]}, "field 'x[2]' must be a number"),
    ],
)
def test_from_records_names_record_and_field(record, message):
    good = {"x": [0, 0, 0, 0, 0], "breaks": [0, 0, 0]}
    with pytest.raises(GenotypeError) as err:
        from_records([good, record])
    assert err.value.index == 1 and message in str(err.value)
    assert str(err.value).startswith("genotype 1: ") and err.value.field in message


def test_array_validation():
    with pytest.raises(GenotypeError, match="shape"):
        Genotypes(x=np.zeros((2, 4)), breaks=np.zeros((2, 3), int))
    with pytest.raises(GenotypeError, match=r"genotype 1: field 'x\[3\]' must be finite"):
        Genotypes(x=np.array([[0.0] * 5, [0, 0, 0, np.inf, 0]]), breaks=np.zeros((2, 3), int))
    with pytest.raises(GenotypeError, match=r"genotype 0: field 'breaks\[2\]' = 50"):
        Genotypes(x=np.zeros((1, 5)), breaks=np.array([[0, 0, 50]]))


def test_genotypes_are_built_by_keyword():
    with pytest.raises(TypeError):
        Genotypes(np.zeros((1, 5)), np.zeros((1, 3), int))
