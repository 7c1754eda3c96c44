"""``vaserender render``: studio images of every vase of a genotype file."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import click

from vaserender.cli.common import UsageError

ORIENTATION_CHOICES = {"both": ("upright", "inverted"), "upright": ("upright",), "inverted": ("inverted",)}


def image_seed(seed: int, index: int, orientation: str) -> int:
    """The seed of one image, derived from the job seed, the vase index and the orientation."""
    import numpy as np

    o = ("upright", "inverted").index(orientation)
    return int(np.random.SeedSequence([seed, index, o]).generate_state(1, dtype=np.uint32)[0])


def image_name(vase_id: str, orientation: str) -> str:
    """File stem of an image: the vase id and the orientation (``3fa2c1b07d9e_upright``)."""
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in vase_id)
    return f"{safe}_{orientation}"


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
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**32 - 1),
              help="Job seed; each image's seed derives from it, the vase index and the orientation.")
@click.option("--threads", default=None, type=click.IntRange(1, 1024),
              help="Render threads (fixed for reproducible pixels). Default: all cores.")
@click.option("--kind", "mesh_kind", type=click.Choice(["solid", "skin"]), default="solid", show_default=True,
              help="Mesh: thin-walled solid vase, or the open outer skin of the original.")
def render(file: Path, output: Path, studio: str, quality: str, size: int, exr: bool, orientations: str,
           seed: int, threads: int | None, mesh_kind: str) -> None:
    """Render studio images of every vase in FILE (JSONL or Parquet genotypes).

    Images are named by vase id and orientation (ID_upright.png, ID_inverted.png);
    each PNG carries the studio, quality settings, seed and software versions in its
    text chunks. A summary goes to OUTPUT/render.json.

    \b
    Example:
      vaserender sample -n 10 --seed 1 -o outputs/vases.jsonl
      vaserender render outputs/vases.jsonl -o outputs/images --studio thesis --quality draft --size 256
    """
    from vaserender.io import read_genotypes, write_json
    from vaserender.render.mitsuba import MAX_SIZE, MIN_SIZE
    from vaserender.render.studio import load_quality, load_studio

    # Validate everything before rendering anything.
    if not MIN_SIZE <= size <= MAX_SIZE:
        raise UsageError(f"--size must be from {MIN_SIZE} to {MAX_SIZE} pixels, got {size}")
    the_studio = load_studio(studio)
    the_quality = load_quality(quality)
    ids, genotypes = read_genotypes(file)
    _check_writable(output)

    from vaserender.render.images import write_exr, write_png
    from vaserender.render.mitsuba import Renderer, RendererUnavailable

    try:
        renderer = Renderer(the_studio, the_quality, size=size, threads=threads, mesh_kind=mesh_kind)
    except RendererUnavailable as err:
        raise UsageError(str(err)) from None

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    wanted = ORIENTATION_CHOICES[orientations]
    jobs = [(i, o) for i in range(len(genotypes)) for o in wanted]
    console = Console(stderr=True)
    written: list[dict] = []
    failed: list[dict] = []
    start = time.perf_counter()
    columns = (
        TextColumn("[bold]rendering"), BarColumn(), MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]}"), TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(), TimeRemainingColumn(),
    )
    # Files are written by one background thread while the next image renders.
    from concurrent.futures import Future, ThreadPoolExecutor

    def save(img, name: str) -> list[str]:
        files = [write_png(output / f"{name}.png", img, alpha=the_studio.alpha == "object").name]
        if exr:
            files.append(write_exr(output / f"{name}.exr", img).name)
        return files

    pending: list[tuple[Future, dict]] = []

    def collect(block: bool) -> None:
        while pending and (block or pending[0][0].done()):
            future, entry = pending.pop(0)
            try:
                entry["files"] = future.result()
                written.append(entry)
            except Exception as err:  # noqa: BLE001
                failed.append({"id": entry["id"], "orientation": entry["orientation"],
                               "error": f"{type(err).__name__}: {err}"})

    with renderer, ThreadPoolExecutor(max_workers=1) as writer, Progress(*columns, console=console) as progress:
        task = progress.add_task("render", total=len(jobs), failed=0, rate="")
        for done, (index, orientation) in enumerate(jobs, start=1):
            try:
                img = renderer.render(genotypes, index, orientation=orientation,
                                      seed=image_seed(seed, index, orientation), aovs=exr)
                img.metadata["id"] = ids[index]
                entry = {"id": ids[index], "orientation": orientation, "seed": img.metadata["seed"]}
                pending.append((writer.submit(save, img, image_name(ids[index], orientation)), entry))
                while len(pending) >= 3:  # bound the images held in memory
                    pending[0][0].exception()  # waits for the oldest write
                    collect(block=False)
            except Exception as err:  # noqa: BLE001 - one bad vase must not stop the job
                failed.append({"id": ids[index], "orientation": orientation, "error": f"{type(err).__name__}: {err}"})
            collect(block=False)
            rate = done / max(time.perf_counter() - start, 1e-9)
            progress.update(task, advance=1, failed=len(failed), rate=f"{rate:.2f} img/s")
        collect(block=True)

    write_json(output / "render.json", {
        "file": str(file), "studio": the_studio.to_dict(), "studio_digest": the_studio.digest(),
        "quality": renderer.settings(), "seed": seed, "software": renderer.versions,
        "images": written, "failed": failed,
    })
    elapsed = time.perf_counter() - start
    click.echo(f"wrote {len(written)} images of {len(genotypes)} vases to {output} "
               f"({elapsed:.1f} s, {elapsed / max(len(jobs), 1):.2f} s/image)")
    if failed:
        for f in failed[:10]:
            click.echo(f"failed: {f['id']} {f['orientation']}: {f['error']}", err=True)
        raise UsageError(f"{len(failed)} of {len(jobs)} images failed; see {output / 'render.json'}")
