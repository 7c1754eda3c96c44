"""``vaserender bench render``: presets against the naive Mitsuba recipe in each studio, as JSON."""

from __future__ import annotations

import json

import click


@click.command("render")
@click.option("--size", default=512, show_default=True, type=click.IntRange(8, 4096), help="Image side in pixels.")
@click.option("--studio", "studios", default="catalogue,thesis,silhouette", show_default=True,
              help="Comma-separated studio names or .toml paths.")
@click.option("--vases", default=20, show_default=True, type=click.IntRange(2, 100000), help="Random vases timed.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0), help="Seed of the random vases.")
@click.option("--references", default=3, show_default=True, type=click.IntRange(0),
              help="Vases that get a reference image for the PSNR (0: no PSNR).")
@click.option("--reference-spp", default=4096, show_default=True, type=click.IntRange(128),
              help="Samples per pixel of each reference: a multiple of 128 (two halves of passes of 64).")
@click.option("--presets", default="draft,standard,fine,final", show_default=True, help="Comma-separated presets.")
@click.option("--no-naive", is_flag=True, help="Skip the naive recipe.")
@click.option("--memory", default="50,500", show_default=True,
              help="Comma-separated render counts at which resident memory is read ('' to skip).")
@click.option("--memory-size", default=None, type=click.IntRange(8, 4096), help="Image side for the memory run.")
@click.option("--candidates", is_flag=True, help="Also time the candidate settings the presets were chosen from.")
@click.option("--cache", "cache", default=None, type=click.Path(file_okay=False),
              help="Folder where reference images are kept and reused (default: ~/.cache/vaserender/references).")
@click.option("--no-cache", is_flag=True, help="Render the references afresh and keep nothing.")
@click.option("--blender", "blender", default=None, metavar="PYTHON",
              help="Also compare Blender Cycles, run under this interpreter with bpy (`make blender`: "
                   ".venv-blender/bin/python).")
@click.option("--blender-size", default=256, show_default=True, type=click.IntRange(8, 4096),
              help="Image side of the Cycles comparison.")
@click.option("--blender-vases", default=3, show_default=True, type=click.IntRange(2, 100),
              help="Vases in the Cycles comparison (the first is its warm-up).")
@click.option("--blender-reference-spp", default=1024, show_default=True, type=click.IntRange(4),
              help="Samples of Cycles' own reference (two halves).")
@click.option("--sheet", default=None, type=click.Path(dir_okay=False),
              help="Write the crop sheet here (PNG: reference, each preset and its FLIP map, per vase).")
@click.option("--contrast", "contrast_vases", default=0, show_default=True, type=click.IntRange(0),
              help="Also measure figure-ground contrast over this many random viable vases (standard preset).")
@click.option("--contrast-size", default=256, show_default=True, type=click.IntRange(16, 4096),
              help="Image side of the contrast run.")
@click.option("--threads", default=2, show_default=True, type=click.IntRange(1, 1024), help="Render threads.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None, help="Also write the JSON here.")
def render(size: int, studios: str, vases: int, seed: int, references: int, reference_spp: int, presets: str,
           no_naive: bool, memory: str, memory_size: int | None, candidates: bool, cache: str | None,
           no_cache: bool, blender: str | None, blender_size: int, blender_vases: int, blender_reference_spp: int,
           sheet: str | None, contrast_vases: int, contrast_size: int, threads: int, output: str | None) -> None:
    """Time the quality presets against the naive recipe in each studio and print JSON.

    Seconds per image include the mesh, the render, denoising and the PNG on disk.
    PSNR (with the reference's own noise taken out) and FLIP (mean, 99th percentile)
    are of the tone-mapped image against a REFERENCE_SPP reference; the contrast is the
    luminance step across the vase's outline. "summary" has one row per studio and preset.

    \b
    Example:
      vaserender bench render --size 512 --vases 20 --references 3 --sheet sheet.png --contrast 200
      vaserender bench render --size 256 --reference-spp 1024 --candidates --memory ''
      vaserender bench render --blender .venv-blender/bin/python --blender-size 256
    """
    from pathlib import Path

    from vaserender.bench.render import default_cache_dir, run
    from vaserender.io import write_json
    from vaserender.render.mitsuba import RendererUnavailable
    from vaserender.render.studio import load_qualities, load_studio
    from vaserender.cli.common import UsageError
    from vaserender.errors import ParameterError

    studio_names = [s.strip() for s in studios.split(",") if s.strip()]
    if not studio_names:
        raise UsageError("--studio names no studio")
    for studio in studio_names:
        load_studio(studio)
    names = [p.strip() for p in presets.split(",") if p.strip()]
    known = load_qualities()
    for name in names:
        if name not in known:
            raise UsageError(f"unknown quality {name!r}; available: {', '.join(known)}")
    try:
        checkpoints = tuple(int(v) for v in memory.split(",") if v.strip())
    except ValueError:
        raise UsageError(f"--memory must be comma-separated integers, got {memory!r}") from None
    from vaserender.bench.render import check_reference_spp

    try:
        check_reference_spp(reference_spp)
    except ParameterError as err:
        raise UsageError(f"--reference-spp: {err}") from None
    if blender:
        from vaserender.bench.cycles import check_python, check_studio

        try:
            check_studio(load_studio(studio_names[0]))
            check_python(blender)
        except (RuntimeError, ParameterError) as err:
            raise UsageError(f"--blender: {err}") from None
    try:
        report = run(size=size, studios=studio_names, vases=vases, seed=seed, references=references,
                     reference_spp=reference_spp, presets=names, naive=not no_naive, memory=checkpoints,
                     memory_size=memory_size, candidates=candidates, threads=threads,
                     blender=blender, blender_size=blender_size, blender_vases=blender_vases,
                     blender_reference_spp=blender_reference_spp, sheet=Path(sheet) if sheet else None,
                     contrast_vases=contrast_vases, contrast_size=contrast_size,
                     cache_dir=None if no_cache else Path(cache) if cache else default_cache_dir(),
                     progress=lambda msg: click.echo(f"bench render: {msg}", err=True))
    except RendererUnavailable as err:
        raise UsageError(str(err)) from None
    if output:
        write_json(output, report)
    click.echo(json.dumps(report, indent=2))
