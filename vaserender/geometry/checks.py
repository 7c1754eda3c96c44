"""Validation report of a printable vase (SPEC §7): is it a valid solid, and its sizes.

Topology comes from the triangle mesh; wall thickness, base and overhang are
measured on the revolved wall section, which the mesh reproduces exactly up to the
faceting around the axis (accounted for by a ``cos(pi / segments)`` factor). Nothing
is assumed from the build parameters: every number is measured on the result.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vaserender.geometry.mesh import PrintableSolid, Section, min_wall

#: Steepest printable overhang, degrees from vertical (a warning, not an error).
MAX_OVERHANG_DEG = 45.0


def topology(faces: np.ndarray, n_vertices: int) -> tuple[bool, bool]:
    """``(watertight, winding_consistent)`` of a triangle mesh from its ``faces (f, 3)``.

    Watertight: every undirected edge belongs to exactly two faces. Winding
    consistent: no directed edge repeats (so the two faces at an edge traverse it in
    opposite directions).
    """
    faces = np.asarray(faces, dtype=np.int64)
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    directed = np.unique(a * n_vertices + b, return_counts=True)[1]
    undirected = np.unique(np.minimum(a, b) * n_vertices + np.maximum(a, b), return_counts=True)[1]
    return bool(len(faces) and (undirected == 2).all()), bool((directed == 1).all())


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed triangle mesh; positive when wound outward."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    x0, y0, z0 = v[f[:, 0]].T
    x1, y1, z1 = v[f[:, 1]].T
    x2, y2, z2 = v[f[:, 2]].T
    det = x0 * (y1 * z2 - z1 * y2) - y0 * (x1 * z2 - z1 * x2) + z0 * (x1 * y2 - y1 * x2)
    return float(det.sum() / 6.0)


def overhang_deg(section: Section) -> float:
    """Steepest downward-facing surface above the foot ring, degrees from vertical."""
    pts = section.points
    d = np.roll(pts, -1, axis=0) - pts
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length > 0
    nz = -d[ok, 0] / length[ok]  # z of the outward normal (dz, -dr) / |d|
    mid_z = (pts[ok, 1] + np.roll(pts, -1, axis=0)[ok, 1]) / 2
    wall = mid_z > section.base + 1e-9 * float(np.abs(pts).max())
    down = np.clip(-nz[wall], 0.0, 1.0)
    return float(np.degrees(np.arcsin(down.max()))) if down.size else 0.0


def report(solid: PrintableSolid, *, wall_mm: float | None = None) -> dict[str, Any]:
    """The validation report of one printable solid (all lengths in mm).

    Keys: ``watertight``, ``winding_consistent``, ``volume_ml``, ``surface_area_mm2``,
    ``height_mm``, ``max_width_mm``, ``min_wall_mm`` (measured, faceting included),
    ``requested_wall_mm``, ``wall_ratio``, ``base_min_mm`` (under the foot-ring recess),
    ``base_contact_diameter_mm`` (outer diameter of the ring it stands on),
    ``foot_inner_diameter_mm``, ``max_overhang_deg``, ``overhang_warning`` (steeper than
    :data:`MAX_OVERHANG_DEG`), ``problems`` (list of errors; empty when valid) and
    ``warnings``.
    """
    mesh = solid.mesh
    sec = solid.section
    requested = sec.wall if wall_mm is None else float(wall_mm)
    watertight, winding = topology(mesh.faces, len(mesh.vertices))
    volume = signed_volume(mesh.vertices, mesh.faces)
    wall = min_wall(sec) * math.cos(math.pi / solid.segments)
    pts = sec.points
    axis_z = pts[pts[:, 0] == 0.0, 1]
    ground = pts[np.abs(pts[:, 1]) <= 1e-9 * float(np.abs(pts).max()), 0]
    overhang = overhang_deg(sec)
    problems = []
    if not watertight:
        problems.append("mesh is not watertight")
    if not winding:
        problems.append("face winding is not consistent")
    if not volume > 0:
        problems.append(f"volume is not positive ({volume:g} mm^3)")
    if wall < requested * (1 - 1e-6):
        problems.append(f"wall is {wall:.4g} mm thick somewhere, thinner than the requested {requested:g} mm")
    warnings = []
    if overhang > MAX_OVERHANG_DEG:
        warnings.append(f"overhang of {overhang:.1f} deg from vertical exceeds {MAX_OVERHANG_DEG:g} deg")
    bounds = mesh.bounds
    return {
        "watertight": watertight,
        "winding_consistent": winding,
        "volume_ml": volume / 1000.0,
        "surface_area_mm2": float(mesh.area),
        "height_mm": float(bounds[1, 2] - bounds[0, 2]),
        "max_width_mm": float(2.0 * np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]).max()),
        "min_wall_mm": wall,
        "requested_wall_mm": requested,
        "wall_ratio": wall / requested,
        "base_min_mm": float(axis_z.max() - axis_z.min()) if axis_z.size else 0.0,
        "base_contact_diameter_mm": float(2.0 * ground.max()) if ground.size else 0.0,
        "foot_inner_diameter_mm": float(2.0 * ground.min()) if ground.size else 0.0,
        "max_overhang_deg": overhang,
        "overhang_warning": bool(overhang > MAX_OVERHANG_DEG),
        "scale_mm_per_unit": solid.scale,
        "problems": problems,
        "warnings": warnings,
    }


__all__ = ["MAX_OVERHANG_DEG", "overhang_deg", "report", "signed_volume", "topology"]
