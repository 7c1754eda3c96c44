"""``vaserender mesh``: render meshes or printable solids of every vase of a genotype file."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import click

from vaserender.cli.common import UsageError, os_error_message

FORMATS = ("stl", "ply", "obj", "glb")
_SAFE_ID = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9._-]*$")


@click.command("mesh")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the mesh files (created if missing); one file per vase, named by its id.")
@click.option("--printable", is_flag=True,
              help="Watertight solid for 3D printing or ceramics, in millimetres, with a validation report.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="stl", show_default=True, help="File format.")
@click.option("--kind", type=click.Choice(["solid", "skin"]), default="solid", show_default=True,
              help="Render mesh (without --printable): thin-walled solid, or the open outer skin.")
@click.option("--height-mm", type=float, default=150.0, show_default=True,
              help="Printable: overall height of the vase.")
@click.option("--wall-mm", type=float, default=3.0, show_default=True, help="Printable: wall thickness.")
@click.option("--base-mm", type=float, default=5.0, show_default=True, help="Printable: base thickness.")
@click.option("--foot-depth-mm", type=float, default=1.5, show_default=True,
              help="Printable: depth of the recess inside the foot ring (0 for a flat base).")
@click.option("--segments", type=click.IntRange(16, 4096), default=None,
              help="Steps around the axis [default: 128 printable, 192 render].")
@click.option("--check", is_flag=True,
              help="Printable: fail (exit 1, write nothing) if any solid is not a valid, thick-enough solid.")
def mesh(file: Path, output: Path, printable: bool, fmt: str, kind: str, height_mm: float, wall_mm: float,
         base_mm: float, foot_depth_mm: float, segments: int | None, check: bool) -> None:
    """Write a mesh of every vase in FILE (JSONL or Parquet genotypes).

    Without --printable: render meshes in model units (height 5, base on z = 0).
    With --printable: closed solids scaled to --height-mm (STL, PLY and OBJ in
    millimetres; GLB in metres, as glTF requires) and, per vase, ID.json with the
    validation report (watertight, winding, volume, area, sizes, minimum wall
    achieved, base contact diameter, overhang warning).

    \b
    Example:
      vaserender sample -n 5 --seed 1 -o outputs/vases.jsonl
      vaserender mesh outputs/vases.jsonl -o outputs/stl --printable --height-mm 150 --wall-mm 3 --check
    """
    import json

    import numpy as np

    from vaserender.io import read_genotypes, staged_files, to_jsonable, write_bytes
    from vaserender.geometry.mesh import MeshError, printable_mesh, render_mesh
    from vaserender.geometry.checks import report

    if check and not printable:
        raise UsageError("--check validates printable solids; add --printable")
    if output.exists() and not output.is_dir():
        raise UsageError(f"output {output} exists and is not a folder")
    ids, genotypes = read_genotypes(file)
    for gid in ids:
        if not _SAFE_ID.match(gid):
            raise UsageError(f"{file}: id {gid!r} cannot be used as a file name (letters, digits, '.', '_', '-')")
    n = len(genotypes)
    failures: list[str] = []
    worst_wall = np.inf
    warned = 0
    try:
        with staged_files(output) as stage:
            with click.progressbar(range(n), label="meshing", file=sys.stderr,
                                   show_pos=True) as bar:
                for i in bar:
                    gid = ids[i]
                    try:
                        if printable:
                            solid = printable_mesh(
                                genotypes, i, height_mm=height_mm, wall_mm=wall_mm, base_mm=base_mm,
                                foot_depth_mm=foot_depth_mm, segments=segments or 128,
                            )
                            rep = {"id": gid, **report(solid, wall_mm=wall_mm)}
                            worst_wall = min(worst_wall, rep["wall_ratio"])
                            warned += bool(rep["warnings"])
                            if rep["problems"]:
                                failures.append(f"{gid}: " + "; ".join(rep["problems"]))
                            text = json.dumps(to_jsonable(rep), indent=2, allow_nan=False) + "\n"
                            write_bytes(stage / f"{gid}.json", text.encode("utf-8"))
                            out_mesh = solid.mesh
                            if fmt == "glb":
                                out_mesh = out_mesh.copy()
                                out_mesh.apply_scale(1e-3)
                        else:
                            out_mesh = render_mesh(genotypes, i, kind=kind, segments=segments or 192)
                    except MeshError as err:
                        raise UsageError(f"{file}, vase {gid}: {err}") from None
                    data = out_mesh.export(file_type=fmt)
                    if isinstance(data, str):
                        data = data.encode("utf-8")
                    write_bytes(stage / f"{gid}.{fmt}", data)
                if check and failures:
                    raise UsageError(
                        f"{len(failures)} of {n} solids failed the check (nothing written):\n  " + "\n  ".join(failures)
                    )
    except OSError as err:
        raise UsageError(f"cannot write the meshes: {os_error_message(err)}") from None
    what = "printable solids" if printable else f"{kind} meshes"
    click.echo(f"wrote {n} {what} ({fmt}) to {output}")
    if printable:
        click.echo(f"thinnest wall {worst_wall * wall_mm:.3f} mm ({worst_wall:.4f} of {wall_mm:g} mm); "
                   f"{warned} with an overhang warning; {len(failures)} with problems")
