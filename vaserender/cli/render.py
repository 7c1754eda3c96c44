"""``vaserender render``: studio images of every vase of a genotype file."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import click

from vaserender.cli.common import UsageError

#: Image sides ``render`` accepts, as the README states and ``dataset build`` checks (the renderer allows smaller).
SIZE_RANGE = (16, 4096)
ORIENTATION_CHOICES = {"both": ("upright", "inverted"), "upright": ("upright",), "inverted": ("inverted",)}


def _check_writable(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".vaserender-probe.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"output folder {out} is not writable ({err.strerror})") from None


@click.command("render")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the images (created if missing).")
@click.option("--studio", default="catalogue", show_default=True,
              help="Studio name in scenes/ (catalogue, thesis, silhouette, ...) or a path to a studio .toml.")
@click.option("--quality", default="standard", show_default=True, help="Quality preset: draft, standard, fine or final (scenes/quality.toml).")
@click.option("--size", default=512, show_default=True, type=int, help="Image side in pixels.")
@click.option("--exr", is_flag=True, help="Also write a linear EXR with mask, depth, normal and albedo channels.")
@click.option("--orientations", type=click.Choice(list(ORIENTATION_CHOICES)), default="both", show_default=True,
              help="Which way up each vase is rendered; each orientation is its own image.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="Job seed: vase i of FILE (counting from 0) gets the render seeds of item i of a "
                   "`dataset build` job with this seed.")
@click.option("--threads", default=None, type=click.IntRange(1, 1024),
              help="Render threads (fixed for reproducible pixels). Default: all cores.")
@click.option("--kind", "mesh_kind", type=click.Choice(["solid", "skin"]), default="solid", show_default=True,
              help="Mesh: thin-walled solid vase, or the open outer skin of the original.")
def render(file: Path, output: Path, studio: str, quality: str, size: int, exr: bool, orientations: str,
           seed: int, threads: int | None, mesh_kind: str) -> None:
    """Render studio images of every vase in FILE (JSONL or Parquet genotypes).

    Images are named by vase id and orientation (ID_upright.png, ID_inverted.png);
    ids are letters, digits, '-' and '_'. Each PNG carries the vase id, orientation,
    genotype, studio, quality settings, size, seed and software versions in its text
    chunks. A summary goes to OUTPUT/render.json.

    Seeds: vase i of FILE (counting from 0) is rendered with the seeds of item i of a
    `dataset build` job with the same --seed. The dataset's vases in item order,
    rendered with its seed, studio, quality and size, give its PNGs byte for byte.

    \b
    Example:
      vaserender sample -n 10 --seed 1 -o outputs/vases.jsonl
      vaserender render outputs/vases.jsonl -o outputs/images --studio thesis --quality draft --size 256
    """
    from vaserender.io import FOLDER_ERRNOS, read_genotypes, staged_files, write_json
    from vaserender.render.pipeline import job_vases
    from vaserender.render.studio import load_quality, load_studio, size_warning

    # Validate everything before rendering anything.
    if not SIZE_RANGE[0] <= size <= SIZE_RANGE[1]:
        raise UsageError(f"--size must be from {SIZE_RANGE[0]} to {SIZE_RANGE[1]} pixels, got {size}")
    the_studio = load_studio(studio)
    the_quality = load_quality(quality)
    if (warning := size_warning(the_quality, size, the_studio)) is not None:
        click.echo(f"warning: {warning}", err=True)
    ids, genotypes = read_genotypes(file)
    vases = job_vases(ids, genotypes, job_seed=seed)
    _check_writable(output)

    from vaserender.render.mitsuba import Renderer, RendererUnavailable
    from vaserender.render.pipeline import render_to_files, renderer_function

    try:
        renderer = Renderer(the_studio, the_quality, size=size, threads=threads, mesh_kind=mesh_kind)
    except RendererUnavailable as err:
        raise UsageError(str(err)) from None

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    wanted = ORIENTATION_CHOICES[orientations]
    total = len(vases) * len(wanted)
    written: list[dict] = []
    failed: list[dict] = []
    start = time.perf_counter()
    columns = (
        TextColumn("[bold]rendering"), BarColumn(), MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]}"), TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(), TimeRemainingColumn(),
    )
    # Staged inside the output folder: the images and render.json appear together, or (a full disk) not at all.
    with renderer, Progress(*columns, console=Console(stderr=True)) as progress, \
            staged_files(output, within=True) as stage:
        task = progress.add_task("render", total=total, failed=0, rate="")
        images = render_to_files(renderer_function(renderer), vases, stage, orientations=wanted, exr=exr)
        for done, image in enumerate(images, start=1):
            entry = {"id": image.vase.vase_id, "orientation": image.orientation, "seed": image.seed}
            if isinstance(image.error, OSError) and image.error.errno in FOLDER_ERRNOS:
                images.close()
                raise image.error  # every later image would meet it too
            if image.error is None:
                written.append({**entry, "files": {f.path: f.sha256 for f in image.files}})
            else:
                failed.append({**entry, "error": f"{type(image.error).__name__}: {image.error}"})
            rate = done / max(time.perf_counter() - start, 1e-9)
            progress.update(task, advance=1, failed=len(failed), rate=f"{rate:.2f} img/s")
        write_json(stage / "render.json", {
            "file": str(file), "studio": the_studio.to_dict(), "studio_digest": the_studio.digest(),
            "quality": renderer.settings(), "seed": seed, "software": renderer.versions,
            "images": written, "failed": failed,
        })
    elapsed = time.perf_counter() - start
    click.echo(f"wrote {len(written)} images of {len(vases)} vases to {output} "
               f"({elapsed:.1f} s, {elapsed / max(total, 1):.2f} s/image)")
    if failed:
        for f in failed[:10]:
            click.echo(f"failed: {f['id']} {f['orientation']}: {f['error']}", err=True)
        raise UsageError(f"{len(failed)} of {total} images failed; see {output / 'render.json'}")
