"""Tests of vaserender.geometry.mesh and vaserender.geometry.checks (render meshes, printable solids)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from vaserender.core.genotype import BREAK_HIGH, BREAK_LOW, Genotypes, sample
from vaserender.geometry.mesh import (
    RENDER_WALL,
    MeshError,
    point_segment_distance,
    printable_mesh,
    render_mesh,
    render_meshes,
    revolve,
    section,
)
from vaserender.geometry.checks import report, signed_volume, topology
from vaserender.core.profile import PRINT_MIN_RADIUS, profiles


def one(x, breaks=(0, 0, 0)) -> Genotypes:
    return Genotypes(x=np.array([x], dtype=float), breaks=np.array([breaks]))


CYLINDER = one([1.0, 1.0, 1.0, 1.0, 1.0])
CORNERED = one([0.3, -1.2, 0.8, -0.5, 0.9], (10, 25, 40))


def revolution_area(r: np.ndarray, z: np.ndarray) -> float:
    """Area of the surface of revolution of a polyline (sum of frustum areas)."""
    return float(np.sum(np.pi * (r[1:] + r[:-1]) * np.hypot(np.diff(r), np.diff(z))))


# ----------------------------------------------------------------- render meshes


def test_skin_area_matches_the_surface_of_revolution():
    g = Genotypes.concatenate([sample(np.random.default_rng(11), 6), CORNERED])
    fine = profiles(g, subdivisions=64)
    for i in range(len(g)):
        skin = render_mesh(g, i, kind="skin")
        expected = revolution_area(fine.radius[i], fine.height[i])
        assert skin.area == pytest.approx(expected, rel=5e-3)


def test_skin_is_open_and_faces_outward():
    skin = render_mesh(CORNERED, 0, kind="skin")
    assert not skin.is_watertight  # open at base and rim, like the original
    assert skin.is_winding_consistent
    # Face normals point away from the axis wherever the surface is not flat.
    c = skin.triangles_center
    radial = c[:, :2] / np.linalg.norm(c[:, :2], axis=1, keepdims=True)
    assert (np.einsum("ij,ij->i", skin.face_normals[:, :2], radial) > 0).all()
    z = skin.vertices[:, 2]
    assert z.min() == pytest.approx(0.0) and z.max() == pytest.approx(5.0)
    r = np.hypot(skin.vertices[:, 0], skin.vertices[:, 1])
    assert r.min() == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("kind", ["skin", "solid"])
def test_vertex_normals_are_unit_and_agree_with_faces(kind):
    for m in render_meshes(Genotypes.concatenate([CORNERED, sample(np.random.default_rng(5), 4)]), kind=kind):
        n = m.vertex_normals
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
        dots = np.einsum("fkj,fj->fk", n[m.faces], m.face_normals)
        assert dots.min() > 0.0


def test_corners_are_sharp_elsewhere_smooth():
    m = render_mesh(CORNERED, 0, kind="skin", segments=64)
    rounded = np.round(m.vertices, 9)
    _, inverse, counts = np.unique(rounded, axis=0, return_inverse=True, return_counts=True)
    dup = counts[inverse.ravel()] > 1
    # Three breaks: three rings of duplicated vertices, with different normals.
    assert dup.sum() == 3 * 2 * 64
    z_dup = np.unique(np.round(m.vertices[dup, 2], 9))
    expected = 5.0 * (np.array([10, 25, 40]) - 1) / 49
    assert np.allclose(z_dup, expected)
    idx = np.flatnonzero(dup)
    order = np.lexsort(rounded[idx].T)
    a, b = idx[order[0::2]], idx[order[1::2]]
    assert (np.einsum("ij,ij->i", m.vertex_normals[a], m.vertex_normals[b]) < 0.9999).all()
    smooth = render_mesh(one([0.3, -1.2, 0.8, -0.5, 0.9]), 0, kind="skin", segments=64)
    assert len(np.unique(np.round(smooth.vertices, 9), axis=0)) == len(smooth.vertices)


def test_render_solid_is_closed_once_corners_are_merged():
    g = Genotypes.concatenate([CORNERED, CYLINDER, sample(np.random.default_rng(2), 4)])
    for i, m in enumerate(render_meshes(g, kind="solid", segments=48)):
        merged = m.copy()
        merged.merge_vertices(merge_norm=True, merge_tex=True)
        assert merged.is_watertight, i
        assert merged.is_winding_consistent, i
        assert merged.volume > 0, i
        assert m.bounds[0, 2] == pytest.approx(0.0)
        # Same outline as the skin; only the rounded rim may reach out by half the wall.
        skin = render_mesh(g, i, kind="skin", segments=48)
        r_solid = np.hypot(m.vertices[:, 0], m.vertices[:, 1]).max()
        r_skin = np.hypot(skin.vertices[:, 0], skin.vertices[:, 1]).max()
        assert r_skin * (1 - 1e-9) <= r_solid <= r_skin + RENDER_WALL / 2 + 1e-9


def test_render_mesh_rejects_bad_arguments():
    with pytest.raises(ValueError, match="kind"):
        render_mesh(CYLINDER, 0, kind="hollow")
    with pytest.raises(IndexError):
        render_mesh(CYLINDER, 1)
    with pytest.raises(ValueError, match="segments"):
        render_mesh(CYLINDER, 0, segments=2)


# ----------------------------------------------------------------- helpers


def test_revolve_closed_square_is_a_cylinder():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [0.0, 2.0]])
    v, f, n = revolve(pts, np.zeros(4, dtype=bool), segments=256, closed=True)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert len(v) == 2 * 256 + 2  # two rings, two poles
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(2 * np.pi, rel=1e-3)
    v2, f2, _ = revolve(pts, np.ones(4, dtype=bool), segments=256, closed=True)
    assert len(v2) == 2 * 2 * 256 + 2  # split rings at the corners; poles stay single
    assert signed_volume(v2, f2) == pytest.approx(mesh.volume)


def test_topology_agrees_with_trimesh():
    box = trimesh.creation.box()
    assert topology(box.faces, len(box.vertices)) == (True, True)
    assert signed_volume(box.vertices, box.faces) == pytest.approx(box.volume)
    flipped = box.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert topology(flipped, len(box.vertices)) == (True, False)
    assert topology(box.faces[1:], len(box.vertices))[0] is False


def test_point_segment_distance():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[1.0, 0.0], [1.0, 1.0]])
    p = np.array([[0.5, 2.0], [-3.0, -4.0], [2.0, 0.5], [0.5, 0.0]])
    assert np.allclose(point_segment_distance(p, a, b), [math.hypot(0.5, 1.0), 5.0, 1.0, 0.0])


# ----------------------------------------------------------------- printable


def test_cylinder_volume_is_annulus_plus_base():
    wall, base, depth = 3.0, 5.0, 1.5
    solid = printable_mesh(CYLINDER, 0, height_mm=150, wall_mm=wall, base_mm=base, foot_depth_mm=depth)
    rep = report(solid)
    s = solid.scale
    radius, top = PRINT_MIN_RADIUS * s, 5.0 * s
    foot = radius - 2 * wall  # default foot-ring width: twice the wall
    expected = (
        math.pi * radius**2 * top  # the full cylinder of the outline
        - math.pi * (radius - wall) ** 2 * (top - base)  # minus the cavity above the floor
        + 2 * math.pi * (radius - wall / 2) * (math.pi * wall**2 / 8)  # rounded rim (Pappus)
        - math.pi * foot**2 * depth  # minus the foot-ring recess
    )
    assert rep["volume_ml"] * 1000 == pytest.approx(expected, rel=0.01)
    assert rep["height_mm"] == pytest.approx(150.0, abs=1e-6)
    assert rep["max_width_mm"] == pytest.approx(2 * radius, rel=1e-6)
    assert rep["base_contact_diameter_mm"] == pytest.approx(2 * radius, rel=1e-6)
    assert rep["foot_inner_diameter_mm"] == pytest.approx(2 * foot, rel=1e-6)
    assert rep["base_min_mm"] == pytest.approx(base - depth)
    assert rep["min_wall_mm"] == pytest.approx(wall, rel=0.02) and rep["min_wall_mm"] >= wall
    assert rep["max_overhang_deg"] < 1.0 and not rep["overhang_warning"]
    # Area: outer and inner skins, floor, rim and base roughly as for a cylinder.
    assert rep["surface_area_mm2"] == pytest.approx(
        2 * math.pi * radius * top + 2 * math.pi * (radius - wall) * (top - base) + 2 * math.pi * radius**2,
        rel=0.02,
    )
    assert rep["problems"] == []


def random_genotypes():
    genes = st.lists(st.floats(-3, 3, allow_nan=False), min_size=5, max_size=5)
    brk = st.tuples(*[st.one_of(st.just(0), st.integers(int(lo), int(hi))) for lo, hi in zip(BREAK_LOW, BREAK_HIGH)])
    return st.builds(lambda x, b: one(x, b), genes, brk)


@settings(max_examples=20, deadline=None)
@given(g=random_genotypes(), wall=st.sampled_from([1.5, 3.0, 4.0]))
def test_every_printable_solid_is_valid(g, wall):
    solid = printable_mesh(g, 0, wall_mm=wall, base_mm=wall + 2.0, segments=32, subdivisions=2)
    rep = report(solid, wall_mm=wall)
    assert rep["watertight"] and rep["winding_consistent"], rep
    assert rep["volume_ml"] > 0
    assert rep["min_wall_mm"] >= 0.95 * wall
    assert rep["problems"] == []
    assert rep["height_mm"] == pytest.approx(150.0, abs=1e-6)
    # Independent of our own checks: trimesh agrees.
    assert solid.mesh.is_watertight and solid.mesh.is_winding_consistent
    assert solid.mesh.volume == pytest.approx(rep["volume_ml"] * 1000)


def test_wall_measure_is_honest():
    """A section whose inner skin dips towards the outer skin is measured thinner."""
    prof = profiles(CYLINDER, min_radius=PRINT_MIN_RADIUS, subdivisions=4)
    r, z = prof.radius[0] * 30, prof.height[0] * 30
    sec = section(r, z, prof.corner[0], wall=3.0, base=5.0, offset=2.0)
    from vaserender.geometry.mesh import min_wall

    assert min_wall(sec) == pytest.approx(2.0, rel=1e-3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"wall_mm": 30.0, "base_mm": 40.0}, "too thick|closes|apart|wider"),
        ({"wall_mm": 4.0, "base_mm": 5.0}, "base"),
        ({"wall_mm": -1.0}, "wall_mm"),
        ({"height_mm": float("nan")}, "height_mm"),
        ({"base_mm": 160.0}, "lower than the vase"),
    ],
)
def test_bad_printable_parameters(kwargs, message):
    with pytest.raises(MeshError, match=message):
        printable_mesh(one([0.0, -2.0, 0.0, -2.0, 0.0]), 0, **kwargs)


def test_sharp_outward_corner_offset_is_resolved():
    # A ridge (outward corner) makes the inward offset cross itself; it must be cut.
    g = one([0.0, 0.0, 3.0, 0.0, 0.0], (0, 25, 0))
    solid = printable_mesh(g, 0, segments=64)
    rep = report(solid)
    assert rep["problems"] == [] and rep["min_wall_mm"] >= 3.0
    pts = solid.section.points
    import shapely

    assert shapely.Polygon(pts).is_valid
