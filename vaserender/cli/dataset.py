"""``vaserender dataset build|verify``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

from vaserender.cli.common import UsageError, name_list


@click.group()
def dataset() -> None:
    """Build datasets of rendered vases, and verify them.

    \b
    Example:
      vaserender dataset build --random 100 --evolved 40 --control scenes/control.jsonl \\
          --studio catalogue --quality draft --size 256 --seed 1 -o outputs/ds
      vaserender dataset verify outputs/ds
    """


@dataset.command()
@click.argument("config", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True, help="Dataset folder (created, or resumed).")
@click.option("--random", "n_random", type=click.IntRange(1), help="Random vases.")
@click.option("--evolved", "n_evolved", type=click.IntRange(1), help="Vases from final-method evolution runs.")
@click.option("--birkhoff", "n_birkhoff", type=click.IntRange(1), help="Vases from Birkhoff-only evolution runs.")
@click.option("--map-elites", "n_map_elites", type=click.IntRange(1), help="Diverse vases from a MAP-Elites archive.")
@click.option("--control", type=click.Path(dir_okay=False, path_type=Path), help="A fixed control set (e.g. scenes/control.jsonl).")
@click.option("--genotypes", type=click.Path(dir_okay=False, path_type=Path), help="A genotype file of your own.")
@click.option("--studio", help="Studio name or .toml file (default catalogue).")
@click.option("--quality", help="draft, standard, fine or final (default standard).")
@click.option("--size", type=int, help="Image side in pixels (default 512).")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), help="Job seed (default 0).")
@click.option("--weights", "weights_spec", help="Weights for the scores in the tables (default final).")
@click.option("--formats", "formats", help="Output formats, comma-separated (default imagefolder,parquet; also webdataset, exr, aov-png; a wrong name lists them all).")
@click.option("--shard-size", "shard_size", help="WebDataset shard size: images per shard (default 1000) or a size such as 64MB.")
@click.option("--exr/--no-exr", default=None, help="Add (or drop) the exr format: linear EXR files with AOVs.")
@click.option("--webdataset/--no-webdataset", default=None, help="Add (or drop) the webdataset format: tar shards.")
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True, help="Embedded worker processes (cores are shared between them).")
@click.option("--scheduler", help="Run on a Dask cluster, e.g. tcp://10.0.0.5:8786.")
@click.option("--retries", type=click.IntRange(0, 20), default=2, show_default=True, help="Retries of a failing item.")
@click.option("--recycle-after", type=click.IntRange(0), default=0, show_default=True, help="Rebuild a worker's renderer after this many items (0: never).")
@click.option("--wait", is_flag=True, help="If another build holds the folder, wait for it instead of stopping.")
@click.option("--worker-timeout", type=click.FloatRange(1), default=60, show_default=True, help="Seconds a Dask cluster may be without workers.")
@click.option("--stall-timeout", type=click.FloatRange(0), default=3600, show_default=True, help="Give up when no item finishes for this many seconds (0: never).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def build(config, output, n_random, n_evolved, n_birkhoff, n_map_elites, control, genotypes, studio, quality, size,
          seed, weights_spec, formats, shard_size, exr, webdataset, workers, scheduler, retries, recycle_after, wait,
          worker_timeout, stall_timeout, quiet) -> None:
    """Build a dataset from CONFIG.toml and/or flags; run it again to resume.

    Items are vases, each rendered upright and inverted. Everything is checked
    before anything is written. A folder that holds a different job is refused, and
    one that another build is writing too (unless --wait); an interrupted build
    (Ctrl-C, SIGTERM, SIGHUP, a kill) resumes where it stopped. Exit codes: 3 the
    dataset was built but some items failed (failed.jsonl); 130/143/129 stopped by
    SIGINT/SIGTERM/SIGHUP.
    """
    from vaserender.data.build import build as run_build, load_spec, send_dask_logs_to

    sources = []
    for kind, count in (("random", n_random), ("evolved", n_evolved), ("birkhoff", n_birkhoff), ("map-elites", n_map_elites)):
        if count:
            sources.append({"kind": kind, "count": count})
    for kind, path in (("control", control), ("file", genotypes)):
        if path:
            sources.append({"kind": kind, "path": str(path)})
    overrides = {k: v for k, v in (("studio", studio), ("quality", quality), ("size", size), ("seed", seed),
                                   ("weights", weights_spec), ("exr", exr), ("webdataset", webdataset),
                                   ("shard_size", shard_size)) if v is not None}
    if formats is not None:
        overrides["formats"] = list(name_list(formats))
    if sources:
        overrides["sources"] = sources
    if config is None and not sources:
        raise UsageError("give a CONFIG.toml or at least one source (--random, --evolved, --birkhoff, --map-elites, --control, --genotypes)")
    spec = load_spec(config, overrides, base=Path.cwd())
    from vaserender.render.studio import load_quality, load_studio, size_warning

    if (warning := size_warning(load_quality(spec.quality), spec.size, load_studio(spec.studio))) is not None:
        click.echo(f"warning: {warning}", err=True)
    if scheduler is not None:
        send_dask_logs_to(output / "job.log")
    report = run_build(spec, output, base=Path.cwd(), workers=workers, scheduler=scheduler, retries=retries,
                       recycle_after=recycle_after, progress=not quiet, wait=math.inf if wait else None,
                       worker_timeout=worker_timeout, stall_seconds=stall_timeout)
    rate = 2 * report.rendered / report.wall_seconds if report.wall_seconds else 0.0
    click.echo(f"dataset {spec.hash} in {output}: {report.counts['vases']} vases, {report.counts['images']} images "
               f"({report.rendered} rendered, {report.reused} already done, {len(report.failed)} failed; "
               f"{report.wall_seconds:.1f} s, {rate:.2f} images/s)")
    if report.failed:
        click.echo(f"{len(report.failed)} items failed; see {output / 'failed.jsonl'}", err=True)
        raise SystemExit(3)


@dataset.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def verify(folder: Path, as_json: bool) -> None:
    """Check every file against the checksum manifest, and the counts and schema.

    \b
    Example:
      vaserender dataset verify outputs/ds
    """
    from vaserender.data.verify import verify as check

    if not folder.is_dir():
        raise UsageError(f"{folder}: no such folder")
    problems = check(folder)
    if as_json:
        click.echo(json.dumps({"folder": str(folder), "ok": not problems, "problems": problems}, indent=2))
    elif problems:
        click.echo(f"{folder}: {len(problems)} problems", err=True)
        for p in problems:
            click.echo(f"  {p}", err=True)
    else:
        click.echo(f"{folder}: OK")
    if problems:
        raise SystemExit(1)
