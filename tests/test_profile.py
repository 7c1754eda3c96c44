import numpy as np
import pytest
from hypothesis import given, settings

from vaserender.core.profile import HEIGHT, profiles

from conftest import make
from test_genotype import genotypes_strategy


def test_no_breaks_gives_uniform_heights_and_bernstein_radii():
    x = [0.3, -1.0, 2.0, 0.5, 1.5]
    p = profiles(make(x))
    t = np.linspace(0, 1, 50)
    bern = sum(c * (1 - t) ** (4 - i) * t**i * xi for i, (c, xi) in enumerate(zip([1, 4, 6, 4, 1], x)))
    expected = bern - bern.min() + 0.5
    assert np.allclose(p.height[0], np.linspace(0, HEIGHT, 50))
    assert np.allclose(p.radius[0], expected)
    assert p.radius.min() == pytest.approx(0.5)
    assert not p.corner.any() and (p.edge_degree == 4).all()


def test_break_puts_corner_at_its_node_and_splits_segments():
    g = make([1.0, 2.0, 0.0, -1.0, 3.0], (0, 20, 0))
    p = profiles(g)
    assert np.flatnonzero(p.corner[0]).tolist() == [19]
    assert p.height[0, 19] == pytest.approx(HEIGHT * 19 / 49)
    # The curve passes through control points 1, 3 (the corner) and 5: radii differ as the genes do.
    assert p.radius[0, 19] - p.radius[0, 0] == pytest.approx(0.0 - 1.0)
    assert p.radius[0, 49] - p.radius[0, 0] == pytest.approx(3.0 - 1.0)
    lower, upper = p.edge_degree[0, :19], p.edge_degree[0, 19:]
    assert (lower == 2).all() and (upper == 2).all()


def test_all_breaks_make_straight_segments():
    g = make([0.0, 1.5, -1.0, 2.0, 0.3], (10, 25, 40))
    p = profiles(g)
    assert (p.edge_degree == 1).all()
    second = np.diff(p.radius[0], 2)
    inner = np.ones(48, bool)
    inner[[8, 23, 38]] = False  # second differences that straddle a corner
    assert np.allclose(second[inner], 0, atol=1e-12)


@given(genotypes_strategy())
@settings(max_examples=60, deadline=None)
def test_fine_profile_passes_through_the_50_nodes(g):
    coarse = profiles(g)
    fine = profiles(g, subdivisions=6)
    assert fine.radius.shape[1] == 49 * 6 + 1
    assert np.allclose(fine.height[:, ::6], coarse.height, atol=1e-12)
    assert (np.diff(fine.height, axis=1) > 0).all()
    assert np.array_equal(fine.corner[:, ::6], coarse.corner)
    # The fine minimum can fall between nodes; away from it the shape is the same.
    offset = fine.radius[:, ::6] - coarse.radius
    assert np.allclose(offset, offset[:, :1], atol=1e-12)


def test_min_radius_parameter():
    p = profiles(make([0, 1, 2, 1, 0]), min_radius=0.75)
    assert p.radius.min() == pytest.approx(0.75)


def test_profile_flip_matches_flipped_genotype():
    g = make([0.2, 1.1, -0.4, 0.9, -1.3], (7, 0, 44))
    assert np.allclose(profiles(g).flip().radius, profiles(g.flip()).radius)
    assert np.allclose(profiles(g).flip().height, profiles(g.flip()).height)


def test_profiles_are_built_by_keyword():
    p = profiles(make([0, 1, 2, 1, 0]))
    with pytest.raises(TypeError):
        type(p)(p.radius, p.height, p.corner, p.edge_degree, 1)
