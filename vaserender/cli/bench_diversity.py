"""``vaserender bench diversity``: the final-method GA against a MAP-Elites archive."""

from __future__ import annotations

import json
from pathlib import Path

import click

from vaserender.cli.outputs import check_sheets_folder, write_sheets
from vaserender.cli.common import int_list, name_list

#: The GA baselines, as in :data:`vaserender.bench.diversity.BASELINES` (kept here so
#: that ``--help`` needs no numerical imports).
BASELINES = ("population", "runs")


@click.command()
@click.option("--seeds", default="1,2,3,4,5", show_default=True, help="Comma-separated distinct seeds; one comparison per baseline each.")
@click.option("-k", "--count", type=click.IntRange(2, 1000), default=10, show_default=True, help="Vases per set.")
@click.option("--threshold", type=click.FloatRange(0), default=10.0, show_default=True,
              help="Orientation-invariant D: the MAP-Elites set's selection threshold, and the distance "
                   "below which two vases count as one design.")
@click.option("--generations", type=click.IntRange(1, 100_000), default=100, show_default=True, help="Generations of each GA run.")
@click.option("--emitter", type=click.Choice(["iso_line", "gaussian", "cma_me"]), default="iso_line", show_default=True)
@click.option("--descriptors", default=None, help="MAP-Elites behaviour descriptors, comma-separated [default: bulge,taper].")
@click.option("--baseline", "baselines", multiple=True, type=click.Choice(BASELINES),
              help="GA baseline(s) to compare against; default both. "
                   "population: top vases of one run; runs: the best vase of each of --count runs.")
@click.option("--sheets", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Folder for a contact sheet of every set compared (seed, baseline, method).")
def diversity(seeds: str, count: int, threshold: float, generations: int, emitter: str, descriptors: str | None,
              baselines: tuple[str, ...], sheets: Path | None) -> None:
    """Fitness and diversity of 10 vases: final-method GA against a MAP-Elites archive.

    \b
    Example:
      vaserender bench diversity --seeds 1,2,3
      vaserender bench diversity --baseline runs --seeds 1,2,3,4,5,6,7,8,9,10 --sheets outputs/diversity
    """
    from vaserender.bench.diversity import bench_diversity, check_inputs

    seed_list = int_list(seeds, "--seeds")
    options = {"emitter": emitter}
    if descriptors is not None:
        options["descriptors"] = name_list(descriptors)
    baselines = baselines or BASELINES
    check_inputs(seeds=seed_list, count=count, generations=generations, map_elites=options, baselines=baselines)
    if sheets is not None:
        check_sheets_folder(sheets)
    report, pictures = bench_diversity(seeds=seed_list, count=count, threshold=threshold, generations=generations,
                                       map_elites=options, baselines=baselines, sheets=sheets is not None)
    if sheets is not None:
        report["sheets"] = {"folder": str(sheets), "files": sorted(pictures)}
    text = json.dumps(report, indent=2, allow_nan=False)
    if sheets is not None:
        write_sheets(sheets, pictures)
    click.echo(text)
