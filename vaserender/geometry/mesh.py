"""Vase geometry (SPEC §2, §7): profiles → 2D wall sections → revolved triangle meshes.

Everything lives in the ``(r, z)`` half-plane first: a vase is its outline revolved
about the ``+z`` axis, base on ``z = 0``. Two kinds of geometry are built:

* the **skin**: the open outer surface of revolution of the profile (the original's
  look, SPEC §2);
* the **solid**: a closed wall section revolved into a watertight vase. The section
  is the set of points inside the outline that lie within ``wall`` of the outer skin
  (so the inner skin is the exact inward offset, with self-crossings at sharp or
  tight convex bends removed and round joins at inward corners), cut at the rim by
  the normal line at the top node and capped there by a half-disc (the rounded rim),
  joined with a solid base of thickness ``base`` and, optionally, minus a foot-ring
  recess under the base.

Meshes carry per-vertex normals that are smooth except at sharp section vertices
(profile corners and bends above :data:`SHARP_ANGLE`), where the vertex is duplicated
so each side keeps its own normal. Meshes built for printing have no duplicates.

No file I/O happens here; see :mod:`vaserender.io` for writing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from vaserender.core.genotype import Genotypes
from vaserender.errors import MeshError
from vaserender.core.profile import HEIGHT, MIN_RADIUS, PRINT_MIN_RADIUS, profiles

#: Turning angle (radians) above which a section vertex gets split normals.
SHARP_ANGLE = math.radians(30.0)
#: Wall, base and rim of the render solid, in model units (profile height 5).
RENDER_WALL = 0.08
RENDER_BASE = 0.12


@dataclass(frozen=True, kw_only=True, eq=False)
class Section:
    """Closed wall section of one vase in the ``(r, z)`` half-plane.

    Attributes:
        points: ``(k, 2)`` boundary vertices ``(r, z)``, counter-clockwise, not repeated
            at the end; vertices on the axis have ``r == 0`` exactly.
        sharp: ``(k,)`` bool, True where normals are split (corners).
        outer: ``(m, 2)`` the outer skin polyline (the profile), base to rim.
        wall: requested wall thickness (same units as the points).
        base: base thickness.
        foot_depth: depth of the foot-ring recess (0 for a flat base).
        foot_radius: outer radius of the recess (0 for a flat base).
    """

    points: np.ndarray
    sharp: np.ndarray
    outer: np.ndarray
    wall: float
    base: float
    foot_depth: float
    foot_radius: float


# --------------------------------------------------------------------------- revolve


def revolve(
    points: np.ndarray, sharp: np.ndarray, *, segments: int, closed: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Revolve a 2D polyline about the ``z`` axis into a triangle mesh.

    Args:
        points: ``(k, 2)`` vertices ``(r, z)`` with ``r >= 0``; for ``closed`` a
            counter-clockwise ring (its outward side becomes the outside of the mesh),
            else an open polyline whose right-hand side (``(dz, -dr)``) faces out.
        sharp: ``(k,)`` bool; a sharp vertex is duplicated so each adjacent edge keeps
            its own normal. Vertices with ``r == 0`` become a single pole vertex.
        segments: number of steps around the axis (>= 3).
        closed: whether the ring closes from the last vertex back to the first.

    Returns:
        ``vertices (v, 3)``, ``faces (f, 3)`` int64 wound outward, ``normals (v, 3)``.
    """
    points = np.asarray(points, dtype=np.float64)
    sharp = np.asarray(sharp, dtype=bool)
    k = len(points)
    if segments < 3:
        raise ValueError(f"segments must be >= 3, got {segments}")
    if points.ndim != 2 or points.shape[1] != 2 or k < 2 or sharp.shape != (k,):
        raise ValueError(f"points must be (k, 2) with k >= 2 and sharp (k,), got {points.shape}, {sharp.shape}")
    n_edges = k if closed else k - 1
    a = np.arange(n_edges)
    b = (a + 1) % k
    d = points[b] - points[a]
    length = np.hypot(d[:, 0], d[:, 1])
    length[length == 0] = 1.0
    edge_normal = np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]  # (e, 2)

    # Normals at vertices from the edges before and after each vertex.
    before = np.full((k, 2), np.nan)
    after = np.full((k, 2), np.nan)
    after[a] = edge_normal
    before[b] = edge_normal
    if not closed:
        before[0] = after[0]
        after[-1] = before[-1]
    smooth = before + after  # a cusp (opposite edges) falls back to the edge after it
    norm = np.hypot(smooth[:, 0], smooth[:, 1])
    degenerate = norm < 1e-9
    smooth[degenerate] = after[degenerate]
    norm[degenerate] = 1.0
    smooth /= norm[:, None]
    split = sharp.copy()
    on_axis = points[:, 0] == 0.0
    split &= ~on_axis

    # Expanded 2D vertex list: one entry per vertex, two for split ones (before, after).
    copies = np.where(split, 2, 1)
    first = np.concatenate([[0], np.cumsum(copies)[:-1]])
    n2 = int(copies.sum())
    pos2 = np.repeat(points, copies, axis=0)
    nrm2 = np.repeat(smooth, copies, axis=0)
    pole2 = np.repeat(on_axis, copies)
    nrm2[first[split]] = before[split]
    nrm2[first[split] + 1] = after[split]
    edge_start = first[a] + split[a]  # the "after" copy of the start vertex
    edge_end = first[b]  # the "before" copy of the end vertex

    # 3D vertices: a ring of ``segments`` per off-axis 2D vertex, then one per pole.
    rings = ~pole2
    n_ring = int(rings.sum())
    base = np.empty(n2, dtype=np.int64)
    base[rings] = np.arange(n_ring) * segments
    base[pole2] = n_ring * segments + np.arange(n2 - n_ring)
    theta = np.arange(segments) * (2.0 * np.pi / segments)
    cos, sin = np.cos(theta), np.sin(theta)
    vertices = np.empty((n_ring * segments + n2 - n_ring, 3))
    normals = np.empty_like(vertices)
    for out, src in ((vertices, pos2), (normals, nrm2)):
        block = out[: n_ring * segments].reshape(n_ring, segments, 3)
        np.multiply(src[rings, 0:1], cos, out=block[:, :, 0])
        np.multiply(src[rings, 0:1], sin, out=block[:, :, 1])
        block[:, :, 2] = src[rings, 1:2]
    vertices[n_ring * segments :] = 0.0
    vertices[n_ring * segments :, 2] = pos2[pole2, 1]
    normals[n_ring * segments :] = 0.0
    normals[n_ring * segments :, 2] = np.where(nrm2[pole2, 1] < 0, -1.0, 1.0)

    j = np.arange(segments)
    j1 = np.roll(j, -1)
    s, e = edge_start, edge_end
    ps, pe = pole2[s], pole2[e]
    quad = ~ps & ~pe
    fan_in = ps & ~pe  # starts on the axis
    fan_out = ~ps & pe  # ends on the axis
    nq, ni, no = int(quad.sum()), int(fan_in.sum()), int(fan_out.sum())
    faces = np.empty((segments * (2 * nq + ni + no), 3), dtype=np.int64)
    # Quads: two triangles (s_j, s_j+1, e_j) and (s_j+1, e_j+1, e_j) per step.
    offset = np.stack([np.stack([j, j1, j], -1), np.stack([j1, j1, j], -1)], axis=1)  # (segments, 2, 3)
    on_end = np.array([[0, 0, 1], [0, 1, 1]], dtype=np.int64)
    bs, be = base[s[quad]], base[e[quad]]
    block = faces[: 2 * nq * segments].reshape(nq, segments, 2, 3)
    np.multiply((be - bs)[:, None, None, None], on_end, out=block)
    block += bs[:, None, None, None]
    block += offset
    start = 2 * nq * segments
    block = faces[start : start + ni * segments].reshape(ni, segments, 3)
    bs, be = base[s[fan_in]][:, None], base[e[fan_in]][:, None]
    block[:, :, 0] = bs
    block[:, :, 1] = be + j1
    block[:, :, 2] = be + j
    start += ni * segments
    block = faces[start:].reshape(no, segments, 3)
    bs, be = base[s[fan_out]][:, None], base[e[fan_out]][:, None]
    block[:, :, 0] = bs + j
    block[:, :, 1] = bs + j1
    block[:, :, 2] = be
    return vertices, faces, normals


def _trimesh(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)
    # Set after construction so trimesh keeps them (they are cached against the arrays).
    mesh.vertex_normals = normals
    return mesh


# --------------------------------------------------------------------------- section


def _turning(points: np.ndarray) -> np.ndarray:
    """``(k,)`` absolute turning angle at each vertex of a closed ring."""
    d_in = points - np.roll(points, 1, axis=0)
    d_out = np.roll(points, -1, axis=0) - points
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    dot = (d_in * d_out).sum(axis=1)
    return np.abs(np.arctan2(cross, dot))


def section(
    radius: np.ndarray,
    height: np.ndarray,
    corner: np.ndarray,
    *,
    wall: float,
    base: float,
    foot_width: float = 0.0,
    foot_depth: float = 0.0,
    rim_points: int = 16,
    quad_segs: int = 8,
    segments: int | None = None,
    offset: float | None = None,
) -> Section:
    """The closed wall section of one vase (SPEC §7), in the units of the profile.

    Args:
        radius, height: ``(m,)`` outer profile, base (``height[0] == 0``) to rim.
        corner: ``(m,)`` bool, profile corners (kept sharp).
        wall: wall thickness, measured along the normal of the outer skin.
        base: thickness of the solid base (the cavity floor is at ``z = base``).
        foot_width: radial width of the foot ring (the lip the vase stands on).
        foot_depth: depth of the recess inside the foot ring (0: a flat base).
        rim_points: vertices on the rounded rim (a half-circle of diameter ``wall``).
        quad_segs: vertices per quarter circle in offset joins.
        segments: if given, the wall is widened by ``1 / cos(pi / segments)`` so the
            faceted mesh, revolved with that many segments, is still ``wall`` thick.
        offset: the distance actually used for the inward offset (default: ``wall``
            widened for the polygonal arcs and ``segments``); the rim stays ``wall``.

    Raises:
        MeshError: the wall or base does not fit the vase.
    """
    import shapely
    from shapely.geometry import LineString, Polygon

    r = np.asarray(radius, dtype=np.float64)
    z = np.asarray(height, dtype=np.float64)
    corner = np.asarray(corner, dtype=bool)
    if not wall > 0 or not base > 0:
        raise MeshError(f"wall and base must be positive, got {wall}, {base}")
    if foot_depth < 0 or foot_width < 0:
        raise MeshError(f"foot ring width and depth must be >= 0, got {foot_width}, {foot_depth}")
    top = float(z[-1])
    if base + wall >= top:
        raise MeshError(f"base ({base:g}) plus wall ({wall:g}) must be lower than the vase ({top:g})")
    if foot_depth > 0 and base - foot_depth < wall:
        raise MeshError(
            f"base ({base:g}) must be at least the wall ({wall:g}) plus the foot-ring depth ({foot_depth:g})"
        )
    if wall >= r[-1]:
        raise MeshError(f"wall ({wall:g}) is too thick for the rim radius ({r[-1]:g})")
    outer = np.stack([r, z], axis=1)
    # Buffers are polygons inscribed in the true arcs: widen so chords keep the wall.
    widen = 1.0 / math.cos(math.pi / (4 * quad_segs))
    if segments:
        widen /= math.cos(math.pi / segments)
    w_buf = wall * widen if offset is None else float(offset)

    p_top = outer[-1]
    t = outer[-1] - outer[-2]
    t /= np.hypot(*t)
    n_in = np.array([-t[1], t[0]])  # inward normal at the rim (towards the wall)
    reach = 4.0 * (top + r.max())
    if float((p_top + wall * n_in)[0]) <= 0 or float((p_top + 2 * wall * t)[0]) <= 0:
        raise MeshError(f"wall ({wall:g}) is too thick for the rim radius ({r[-1]:g})")
    # Inside of the outline, extended past the rim (a short step along the tangent, then up).
    ext = p_top + 2 * wall * t
    body = Polygon(np.vstack([[[0.0, 0.0]], outer, [ext, [ext[0], top + reach], [0.0, top + reach]]]))
    band = LineString(outer).buffer(w_buf, quad_segs=quad_segs, join_style="round", cap_style="round")

    # The rim: cut along the normal line at the top node, capped by a half-disc.
    q_top = p_top + wall * n_in
    centre = p_top + 0.5 * wall * n_in
    phi = np.linspace(0.0, np.pi, rim_points + 2)[1:-1]
    arc = centre + 0.5 * wall * (-np.cos(phi)[:, None] * n_in + np.sin(phi)[:, None] * t)
    # ``arc`` runs from p_top (phi = 0) to q_top (phi = pi), bulging along t.
    # Remove the band's round cap beyond the rim (a square just past the normal line).
    side = 2.0 * w_buf
    beyond = Polygon([p_top - side * n_in, p_top + side * n_in,
                      p_top + side * n_in + 2 * side * t, p_top - side * n_in + 2 * side * t])
    # Overlap the cut slightly so the union joins without a numerical sliver.
    back = 1e-3 * wall * t
    rim = Polygon(np.vstack([[p_top - back, p_top], arc, [q_top, q_top - back]]))
    wall_part = shapely.difference(shapely.intersection(body, band), beyond)
    wall_part = shapely.union(wall_part, rim)
    half = shapely.box(0.0, -1.0, reach, reach)
    slab = shapely.intersection(body, shapely.box(0.0, -1.0, reach, base))
    shape = shapely.union(wall_part, slab)
    foot_radius = 0.0
    if foot_depth > 0:
        # The recess stays ``foot_width`` inside the outline everywhere up to the floor,
        # so a base that flares out does not leave its rim as a loose ring.
        foot_radius = float(np.interp(np.linspace(0.0, base, 64), z, r).min()) - foot_width
        if foot_radius <= 0:
            raise MeshError(f"foot ring ({foot_width:g}) is wider than the base radius ({r[0]:g})")
        shape = shapely.difference(shape, shapely.box(-1.0, -1.0, foot_radius, foot_depth))
    shape = shapely.intersection(shape, half)
    if shape.geom_type == "MultiPolygon":
        parts = sorted(shape.geoms, key=lambda g: g.area, reverse=True)
        if parts[1].area > 1e-6 * parts[0].area:
            raise MeshError("the wall section falls apart into several pieces; try a thinner wall")
        shape = parts[0]
    if shape.geom_type != "Polygon" or shape.is_empty:
        raise MeshError(f"could not build a wall section ({shape.geom_type})")
    if len(shape.interiors):
        raise MeshError("the wall closes the vase's cavity (a neck narrower than the wall); try a thinner wall")
    shape = shapely.set_precision(shape, 0.0)
    shape = shapely.geometry.polygon.orient(shape, 1.0)
    pts = np.asarray(shape.exterior.coords)[:-1].copy()
    # Snap the axis and drop repeated vertices.
    pts[np.abs(pts[:, 0]) < 1e-9 * reach, 0] = 0.0
    keep = np.hypot(*(pts - np.roll(pts, 1, axis=0)).T) > 1e-12 * reach
    pts = pts[keep]
    axis = pts[:, 0] == 0.0
    # The section may touch the axis only along one run (the centre of the base).
    runs = np.count_nonzero(axis & ~np.roll(axis, 1))
    if runs != 1:
        raise MeshError("the wall closes the vase's cavity (a neck narrower than the wall); try a thinner wall")

    sharp = _turning(pts) > SHARP_ANGLE
    corner_pts = outer[corner]
    if len(corner_pts):
        dist = np.abs(pts[:, None, :] - corner_pts[None, :, :]).max(axis=2).min(axis=1)
        sharp |= dist < 1e-9 * reach

    return Section(points=pts, sharp=sharp, outer=outer, wall=float(wall), base=float(base),
                   foot_depth=float(foot_depth), foot_radius=foot_radius)


# --------------------------------------------------------------------------- measuring


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(k,)`` distance from each of ``points (k, 2)`` to the nearest of segments ``a, b (m, 2)``."""
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    dd = dx * dx + dy * dy
    dd[dd == 0] = 1.0
    out = np.empty(len(points))
    chunk = max(1, 200_000 // max(len(a), 1))
    for start in range(0, len(points), chunk):
        px = points[start : start + chunk, 0:1] - a[:, 0]  # (c, m)
        py = points[start : start + chunk, 1:2] - a[:, 1]
        u = np.clip((px * dx + py * dy) / dd, 0.0, 1.0)
        px -= u * dx
        py -= u * dy
        out[start : start + chunk] = np.sqrt((px * px + py * py).min(axis=1))
    return out


def inner_skin(section: Section) -> np.ndarray:
    """``(k,)`` bool: section vertices on the inner skin or cavity floor.

    These are the vertices not on the outer skin, the rounded rim, the axis, or the
    underside of the base (below the cavity floor).
    """
    pts = section.points
    outer = section.outer
    on_outer = point_segment_distance(pts, outer[:-1], outer[1:]) < 1e-6 * section.wall
    t = outer[-1] - outer[-2]
    t = t / np.hypot(*t)
    scale = float(np.abs(pts).max())
    on_cap = (pts - outer[-1]) @ t > -1e-9 * scale
    on_axis = pts[:, 0] == 0.0
    above_base = pts[:, 1] > section.base - 1e-9 * scale
    return ~on_outer & ~on_cap & ~on_axis & above_base


def min_wall(section: Section) -> float:
    """Smallest distance from the inner skin (vertices and edges) to the outer skin polyline.

    Measured on the section, exactly for polylines: the minimum over inner vertices to
    outer edges and outer vertices to inner edges (the two never cross; checked).
    """
    import shapely

    pts = section.points
    outer = section.outer
    inner = inner_skin(section)
    if not inner.any():
        return 0.0
    k = len(pts)
    e = np.flatnonzero(inner & np.roll(inner, -1))
    best = point_segment_distance(pts[inner], outer[:-1], outer[1:]).min()
    if len(e):
        best = min(best, point_segment_distance(outer, pts[e], pts[(e + 1) % k]).min())
        lines = shapely.multilinestrings(list(np.stack([pts[e], pts[(e + 1) % k]], axis=1)))
        if shapely.intersects(lines, shapely.linestrings(outer)):
            return 0.0
    return float(best)


# --------------------------------------------------------------------------- render


def render_mesh(
    genotypes: Genotypes,
    index: int,
    *,
    kind: str = "solid",
    segments: int = 192,
    subdivisions: int = 8,
) -> trimesh.Trimesh:
    """A render mesh of vase ``index``, in model units (height 5, base on ``z = 0``, axis ``+z``).

    Args:
        genotypes: the batch.
        index: which vase.
        kind: ``"skin"``, the open outer surface of revolution (the original's look),
            or ``"solid"``, a closed vase with a :data:`RENDER_WALL` wall, rounded rim
            and flat :data:`RENDER_BASE` base.
        segments: steps around the axis.
        subdivisions: profile samples per interval of the 50-node profile.

    Returns:
        A ``trimesh.Trimesh`` wound outward whose ``vertex_normals`` are smooth except
        at corners, where vertices are duplicated (so ``is_watertight`` is False for
        the solid; ``merge_vertices(merge_norm=True)`` joins them).
    """
    if kind not in ("skin", "solid"):
        raise ValueError(f"kind must be 'skin' or 'solid', got {kind!r}")
    n = len(genotypes)
    if not -n <= index < n:
        raise IndexError(f"index {index} out of range for {n} genotypes")
    prof = profiles(genotypes[index], height=HEIGHT, min_radius=MIN_RADIUS, subdivisions=subdivisions)
    return _render_from_profile(prof.radius[0], prof.height[0], prof.corner[0], kind=kind, segments=segments)


def render_meshes(
    genotypes: Genotypes, *, kind: str = "solid", segments: int = 192, subdivisions: int = 8
):
    """Yield :func:`render_mesh` for every vase of the batch (profiles evaluated once)."""
    if kind not in ("skin", "solid"):
        raise ValueError(f"kind must be 'skin' or 'solid', got {kind!r}")
    prof = profiles(genotypes, height=HEIGHT, min_radius=MIN_RADIUS, subdivisions=subdivisions)
    for i in range(len(genotypes)):
        yield _render_from_profile(prof.radius[i], prof.height[i], prof.corner[i], kind=kind, segments=segments)


def simplify(points: np.ndarray, sharp: np.ndarray, *, tolerance: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Drop polyline vertices within ``tolerance`` of the rest (Douglas–Peucker).

    Sharp vertices and the ends of an open polyline are always kept, so corners stay
    exact. Returns the kept ``points (j, 2)`` and their ``sharp (j,)`` flags.
    """
    import shapely

    if tolerance <= 0:
        return points, sharp
    k = len(points)
    anchors = np.flatnonzero(sharp)
    if not closed:
        anchors = np.union1d(anchors, [0, k - 1])
    elif len(anchors) == 0:
        anchors = np.array([0])
    keep = np.zeros(k, dtype=bool)
    keep[anchors] = True
    stops = np.append(anchors[1:], anchors[0] + k if closed else anchors[-1])
    for a, b in zip(anchors, stops):
        if b - a < 2:
            continue
        idx = np.arange(a, b + 1) % k
        kept = shapely.get_coordinates(shapely.simplify(shapely.linestrings(points[idx]), tolerance))
        # The simplified line is a subsequence of the input: find which vertices stayed.
        run = points[idx]
        keep[idx] |= np.isin(run[:, 0] + 1j * run[:, 1], kept[:, 0] + 1j * kept[:, 1])
    return points[keep], sharp[keep]


def _render_from_profile(r, z, corner, *, kind: str, segments: int, tolerance: float = 1e-4) -> trimesh.Trimesh:
    if kind == "skin":
        pts, sharp = simplify(np.stack([r, z], axis=1), corner, tolerance=tolerance, closed=False)
        v, f, nrm = revolve(pts, sharp, segments=segments, closed=False)
    else:
        sec = section(r, z, corner, wall=RENDER_WALL, base=RENDER_BASE, rim_points=12, quad_segs=4)
        pts, sharp = simplify(sec.points, sec.sharp, tolerance=tolerance, closed=True)
        v, f, nrm = revolve(pts, sharp, segments=segments, closed=True)
    return _trimesh(v, f, nrm)


# --------------------------------------------------------------------------- printable

#: Defaults of the printable solid, in millimetres (SPEC §7).
PRINT_HEIGHT_MM = 150.0
PRINT_WALL_MM = 3.0
PRINT_BASE_MM = 5.0
PRINT_FOOT_DEPTH_MM = 1.5
PRINT_SEGMENTS = 128


@dataclass(frozen=True, kw_only=True, eq=False)
class PrintableSolid:
    """A watertight vase for printing, in millimetres (base on ``z = 0``, axis ``+z``).

    Attributes:
        mesh: the closed, outward-wound triangle mesh.
        section: its wall section (the revolved polygon), in mm.
        scale: millimetres per model unit of the profile.
        segments: steps around the axis used to revolve the section.
    """

    mesh: trimesh.Trimesh
    section: Section
    scale: float
    segments: int


def printable_section(
    radius: np.ndarray,
    height: np.ndarray,
    corner: np.ndarray,
    *,
    height_mm: float = PRINT_HEIGHT_MM,
    wall_mm: float = PRINT_WALL_MM,
    base_mm: float = PRINT_BASE_MM,
    foot_width_mm: float | None = None,
    foot_depth_mm: float = PRINT_FOOT_DEPTH_MM,
    segments: int = PRINT_SEGMENTS,
) -> tuple[Section, float]:
    """The wall section of one printable vase, in mm, and its scale (mm per model unit).

    The profile (model units, ``(m,)`` arrays) is scaled so the finished solid,
    rounded rim included, is ``height_mm`` tall. **Our choice** for the foot ring:
    ``foot_width_mm`` defaults to twice the wall; the recess is ``foot_depth_mm`` deep.

    Raises:
        MeshError: a parameter is out of range, or the wall does not fit the vase.
    """
    for name, value in (("height_mm", height_mm), ("wall_mm", wall_mm), ("base_mm", base_mm)):
        if not (math.isfinite(value) and value > 0):
            raise MeshError(f"{name} must be a positive number, got {value}")
    if not (math.isfinite(foot_depth_mm) and foot_depth_mm >= 0):
        raise MeshError(f"foot_depth_mm must be >= 0, got {foot_depth_mm}")
    foot_width = 2.0 * wall_mm if foot_width_mm is None else float(foot_width_mm)
    r = np.asarray(radius, dtype=np.float64)
    z = np.asarray(height, dtype=np.float64)
    profile_height = float(z[-1] - z[0])
    # The rounded rim rises (wall / 2)(1 + t_r) above the top node (t: unit tangent there).
    t = np.array([r[-1] - r[-2], z[-1] - z[-2]])
    t /= np.hypot(*t)
    overshoot = 0.5 * wall_mm * (1.0 + t[0])
    scale = (height_mm - overshoot) / profile_height
    if scale <= 0:
        raise MeshError(f"height_mm ({height_mm:g}) is too small for a {wall_mm:g} mm wall")
    quad_segs = 8
    facet = math.cos(math.pi / segments)
    offset = wall_mm / (math.cos(math.pi / (4 * quad_segs)) * facet)
    for _ in range(6):
        sec = section(
            r * scale, (z - z[0]) * scale, corner,
            wall=wall_mm, base=base_mm, foot_width=foot_width, foot_depth=foot_depth_mm,
            rim_points=24, quad_segs=quad_segs, offset=offset,
        )
        top = float(sec.points[:, 1].max())
        achieved = min_wall(sec) * facet
        height_ok = abs(top - height_mm) <= 1e-9 * height_mm
        if height_ok and achieved >= wall_mm:
            break
        if not height_ok:
            scale *= (height_mm - (top - profile_height * scale)) / (profile_height * scale)
        if achieved < wall_mm:
            # Offsets are built from polygonal arcs: widen by what was measured short.
            offset *= wall_mm / max(achieved, 1e-3 * wall_mm) * (1.0 + 1e-6)
    return sec, float(scale)


def printable_mesh(
    genotypes: Genotypes,
    index: int,
    *,
    height_mm: float = PRINT_HEIGHT_MM,
    wall_mm: float = PRINT_WALL_MM,
    base_mm: float = PRINT_BASE_MM,
    foot_width_mm: float | None = None,
    foot_depth_mm: float = PRINT_FOOT_DEPTH_MM,
    segments: int = PRINT_SEGMENTS,
    subdivisions: int = 8,
) -> PrintableSolid:
    """The printable solid of vase ``index`` (SPEC §7): profile with ``min_radius`` 0.75,
    a ``wall_mm`` wall along the normal, a rounded rim, a ``base_mm`` base with a foot
    ring, scaled to ``height_mm``. See :func:`printable_section` for the parameters.
    """
    n = len(genotypes)
    if not -n <= index < n:
        raise IndexError(f"index {index} out of range for {n} genotypes")
    if segments < 16:
        raise MeshError(f"segments must be >= 16 for a printable solid, got {segments}")
    prof = profiles(genotypes[index], height=HEIGHT, min_radius=PRINT_MIN_RADIUS, subdivisions=subdivisions)
    sec, scale = printable_section(
        prof.radius[0], prof.height[0], prof.corner[0],
        height_mm=height_mm, wall_mm=wall_mm, base_mm=base_mm,
        foot_width_mm=foot_width_mm, foot_depth_mm=foot_depth_mm, segments=segments,
    )
    # No split normals: a printable mesh shares every vertex, so it is watertight.
    v, f, _ = revolve(sec.points, np.zeros(len(sec.points), dtype=bool), segments=segments, closed=True)
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False, validate=False)
    return PrintableSolid(mesh=mesh, section=sec, scale=scale, segments=int(segments))


__all__ = [
    "PRINT_BASE_MM",
    "PRINT_FOOT_DEPTH_MM",
    "PRINT_HEIGHT_MM",
    "PRINT_SEGMENTS",
    "PRINT_WALL_MM",
    "PrintableSolid",
    "printable_mesh",
    "printable_section",
    "inner_skin",
    "min_wall",
    "point_segment_distance",
    "simplify",
    "MeshError",
    "RENDER_BASE",
    "RENDER_WALL",
    "SHARP_ANGLE",
    "Section",
    "render_mesh",
    "render_meshes",
    "revolve",
    "section",
]
