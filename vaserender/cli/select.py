"""Diverse sets of vases: ``evolve --method map-elites`` and ``select``."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from vaserender.cli.common import UsageError, int_list, name_list

#: GA options of ``evolve`` that mean nothing to a MAP-Elites run.
_GA_ONLY = ("population", "children_per_parent", "generations", "gene_mutation", "break_toggle",
            "break_move", "similarity_threshold", "penalty")


def _check_png(path: Path | None, option: str, output: Path) -> None:
    if path is None:
        return
    if path.suffix.lower() != ".png":
        raise UsageError(f"{option} {path}: must end in .png")
    if path.resolve() == output.resolve():
        raise UsageError(f"{option} {path}: is the same file as the output")


def evolve_map_elites(*, weights_spec, seed, initial, standardisation, output, options, descriptors, cells,
                      emitter, emitters, batch_size, iterations, sigma, plot) -> None:
    """The ``evolve --method map-elites`` branch: run, then write archive, record and plot."""
    import numpy as np

    from vaserender import io
    from vaserender.core.evaluate import assess
    from vaserender.search.ga import EvolutionParams, run_weights
    from vaserender.search.map_elites import DESCRIPTORS, MapElitesParams, map_elites
    from vaserender.plots.archive import heatmap_image
    from vaserender.cli.core import run_record_path

    ctx = click.get_current_context()
    for name in _GA_ONLY:
        if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
            raise UsageError(f"--{name.replace('_', '-')} applies only to the GA methods, not map-elites")
    if initial is not None:
        raise UsageError("--initial applies only to the GA methods, not map-elites")
    _check_png(plot, "--plot", output)
    given = {"emitter": emitter, "emitters": emitters, "batch_size": batch_size, "iterations": iterations, "sigma": sigma}
    kwargs = {k: v for k, v in given.items() if v is not None}
    if descriptors is not None:
        kwargs["descriptors"] = name_list(descriptors)
    if cells is not None:
        kwargs["cells"] = int_list(cells, "--cells")
    try:
        params = MapElitesParams(flip=options["flip"], orientation_flip=options["orientation_flip"], **kwargs)
        draw = EvolutionParams(method="final", few_points_base=options["few_points_base"],
                               few_points_spread=options["few_points_spread"])
    except ValueError as err:
        raise UsageError(str(err)) from None
    weights = io.load_weights(weights_spec or "final")
    table = io.load_standardisation(standardisation)
    rng = np.random.default_rng(seed)
    weights = run_weights(weights, draw, rng)
    start = time.perf_counter()
    result = map_elites(rng, params=params, weights=weights, standardisation=table)
    seconds = time.perf_counter() - start
    if not len(result.elites):
        raise UsageError("the archive holds no valid vase (every one exceeded the maximum radius)")
    scores = assess(result.elites, weights=weights, standardisation=table)
    rows = []
    for row, extra in zip(scores.records(result.elites.ids()), result.records()):
        rows.append({**extra, **{k: v for k, v in row.items() if k != "orientation_score"},
                     "orientation_score": extra["orientation_score"], "source": "map-elites",
                     "method": "map-elites", "seed": seed})
    record = {
        "command": "evolve",
        "seed": seed,
        "method": "map-elites",
        "weights": weights.to_dict(),
        "weights_source": io.load_weights(weights_spec or "final").name,
        "parameters": {**params.to_dict(), "few_points_base": draw.few_points_base,
                       "few_points_spread": draw.few_points_spread},
        "descriptors": [{"name": n, "range": list(r), "cells": c, "description": DESCRIPTORS[n].description}
                        for n, r, c in zip(params.descriptors, params.ranges, params.cells)],
        "archive": {"cells": result.cells, "elites": len(result.elites), "coverage": result.coverage,
                    "qd_score": result.qd_score, "best": float(result.objective[0])},
        "standardisation": str(standardisation) if standardisation else "shipped:" + io.STANDARDISATION_FILE.name,
        "software": {**io.software_versions(), "ribs": _version("ribs")},
        "evaluations": result.evaluations,
        "seconds": round(seconds, 4),
        "history": {k: v.tolist() for k, v in result.history.items()},
        "output": output.name,
        "plot": plot.name if plot else None,
    }
    record_path = run_record_path(output)
    image = None
    if plot is not None:
        names = params.descriptors
        dims = (0, 1) if len(names) > 1 else (0, 0)
        image = heatmap_image(
            result.objective_grid(dims), x_name=names[dims[0]], y_name=names[dims[1]] if len(names) > 1 else "",
            x_range=params.ranges[dims[0]], y_range=params.ranges[dims[1]] if len(names) > 1 else (0.0, 1.0),
            title=f"MAP-Elites seed {seed}: best fitness per cell ({len(result.elites)}/{result.cells} cells)")
    with io.atomic_path(record_path) as tmp_record:
        io.write_json(tmp_record, record)
        _write_rows_and_picture(output, rows, image, plot)
    click.echo(f"filled {len(result.elites)} of {result.cells} cells ({result.coverage:.0%}) with "
               f"{result.evaluations} evaluations in {seconds:.2f} s: best fitness {result.objective[0]:.4f}; "
               f"wrote {output} and {record_path}" + (f" and {plot}" if plot else ""))


def _version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


@click.command()
@click.argument("vase_file", type=click.Path(path_type=Path))
@click.option("-k", "--count", type=click.IntRange(1, 100_000), default=10, show_default=True, help="How many vases to pick.")
@click.option("--threshold", type=click.FloatRange(0), default=10.0, show_default=True, help="No two picked vases are closer than this difference D (SPEC §6).")
@click.option("--weights", "weights_spec", default=None, help="Rank by the style score under these weights (preset or JSON file) instead of each record's 'fitness'.")
@click.option("--invariant/--plain", default=True, show_default=True, help="Compare vases in both orientations (a vase and its upside-down copy are one design) or as given.")
@click.option("--standardisation", type=click.Path(path_type=Path), default=None)
@click.option("--sheet", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Also draw a contact sheet of the picked vases (PNG).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSONL or Parquet of the picked vases, best first.")
def select(vase_file: Path, count: int, threshold: float, weights_spec: str | None, invariant: bool,
           standardisation: Path | None, sheet: Path | None, output: Path) -> None:
    """Pick the K best mutually different vases, e.g. from a MAP-Elites archive.

    Visits vases best first and keeps one when its difference D (SPEC §6) to every
    vase kept so far is at least --threshold, so no two picked vases are closer.
    Picks fewer than K (with a warning) when the file holds fewer distinct designs.

    \b
    Example:
      vaserender select outputs/archive.jsonl -k 10 -o outputs/picked.jsonl --sheet outputs/picked.png
    """
    import numpy as np

    from vaserender.search import diversity
    from vaserender import io
    from vaserender.core.evaluate import assess
    from vaserender.errors import InputError
    from vaserender.plots.archive import contact_sheet_image
    from vaserender.core.scores import constrained
    from vaserender.cli.core import _check_output

    _check_output(output)
    _check_png(sheet, "--sheet", output)
    ids, genotypes = io.read_genotypes(vase_file)
    records = io.read_records(vase_file)
    lines = [rec.pop("__line__", i + 1) for i, rec in enumerate(records)]
    if weights_spec is not None:
        weights = io.load_weights(weights_spec)
        scored = assess(genotypes, weights=weights, standardisation=io.load_standardisation(standardisation))
        score = constrained(scored.style, scored.max_radius)
    else:
        values = []
        for rec, line in zip(records, lines):
            v = rec.get("fitness")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise InputError(f"{vase_file}, line {line}: field 'fitness' must be a finite number "
                                 f"(or pass --weights to score the vases), got {v!r}")
            values.append(float(v))
        score = np.array(values)
    radii = diversity.radii_of(genotypes)
    picked = diversity.select_diverse(radii, score, count=count, threshold=threshold, invariant=invariant)
    rows = []
    for rank, i in enumerate(picked):
        rows.append({**records[i], "id": ids[i], "fitness": float(score[i]), "selection_rank": rank})
    image = None
    if sheet is not None:
        labels = [f"{ids[i]}\nfitness {score[i]:.3f}" for i in picked]
        image = contact_sheet_image(genotypes[picked], labels,
                                    title=f"{len(picked)} vases from {vase_file.name}, mutually D >= {threshold:g}")
    _write_rows_and_picture(output, rows, image, sheet)
    if len(picked) < count:
        click.echo(f"warning: only {len(picked)} of the {len(ids)} vases are mutually at least {threshold:g} apart; "
                   f"picked {len(picked)}, not {count}", err=True)
    sub = radii[picked]
    way = " (either way up)" if invariant else ""
    click.echo(f"picked {len(picked)} vases: mean fitness {score[picked].mean():.4f}, mean pairwise difference{way} "
               f"{diversity.mean_pairwise_difference(sub, invariant=invariant):.2f}; wrote {output}"
               + (f" and {sheet}" if sheet else ""))


def _write_rows_and_picture(output: Path, rows: list, image, picture: Path | None) -> None:
    """Write the rows and, when there is one, the picture: both files appear or neither."""
    from vaserender import io

    if image is None:
        io.write_records(output, rows)
        return
    with io.atomic_path(picture) as tmp:
        image.save(tmp, format="PNG")
        io.write_records(output, rows)
