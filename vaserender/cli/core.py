"""Core commands: sample, measure, evolve, calibrate."""

from __future__ import annotations

from pathlib import Path

import click

from vaserender.cli.common import UsageError, int_list, name_list
from vaserender.cli.outputs import check_output, check_png, run_record_path, write_rows_and_picture

OUTPUT = click.Path(dir_okay=False, writable=True, path_type=Path)
#: GA options of ``evolve`` that mean nothing to a MAP-Elites run.
GA_ONLY = ("population", "children_per_parent", "generations", "gene_mutation", "break_toggle",
           "break_move", "similarity_threshold", "penalty")


@click.command()
@click.option("-n", "--count", "count", type=click.IntRange(1, 10_000_000), required=True, help="Number of genotypes.")
@click.option("--seed", type=click.IntRange(0), required=True, help="Random seed (recorded in the output).")
@click.option("-o", "--output", type=OUTPUT, required=True, help="JSONL file, or Parquet if it ends in .parquet.")
@click.option("--spanning", is_flag=True, help="Pick vases that spread over the standardised measures (from 200 x N random ones).")
def sample(count: int, seed: int, output: Path, spanning: bool) -> None:
    """Sample random vase genotypes (SPEC §1).

    With --spanning, the N vases are chosen from a larger random pool, among those
    within the radius limit, to span the measures of the final table (as a survey's
    fixed control set should).

    \b
    Example:
      vaserender sample -n 1000 --seed 1 -o outputs/random.jsonl
      vaserender sample -n 10 --seed 8 --spanning -o scenes/control.jsonl
    """
    import numpy as np

    from vaserender.core import genotype
    from vaserender import io

    check_output(output)
    g = genotype.sample(np.random.default_rng(seed), count * (200 if spanning else 1))
    source = "random"
    if spanning:
        from vaserender.core.evaluate import evaluate
        from vaserender.core.scores import FINAL
        from vaserender.search.spanning import spanning_indices

        scores = evaluate(g, weights=FINAL, standardisation=io.load_standardisation())
        viable = ~scores.exceeds_max_radius  # viable designs only (SPEC §6 constraint)
        g, std = g[viable], {k: v[viable] for k, v in scores.upright.standardised.items()}
        if len(g) < count:
            raise UsageError(f"only {len(g)} of the pool are within the radius limit; ask for fewer")
        names = [k for k in FINAL.values if k in std]
        g = g[np.sort(spanning_indices(np.stack([std[k] for k in names], axis=1), count))]
        source = "control"
    records = [{**rec, "source": source, "seed": seed, "index": i} for i, rec in enumerate(g.records())]
    io.write_records(output, records)
    click.echo(f"wrote {len(g)} genotypes to {output}")


@click.command()
@click.argument("genotype_file", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=OUTPUT, required=True, help="JSONL or Parquet file of measures and scores.")
@click.option("--weights", "weights_spec", default="final", show_default=True, help="Preset (first, final) or a JSON weights file.")
@click.option("--standardisation", type=click.Path(path_type=Path), default=None, help="Custom standardisation table (JSON); default: the shipped one.")
def measure(genotype_file: Path, output: Path, weights_spec: str, standardisation: Path | None) -> None:
    """Measure vases: raw and standardised measures, style and orientation scores.

    Each vase is measured once, the way up it is stored; the inverted view has the
    same style values and negated orientation values (its orientation score is
    `orientation_score_inverted`).

    \b
    Example:
      vaserender measure outputs/random.jsonl -o outputs/measures.jsonl --weights final
    """
    from vaserender import io
    from vaserender.core.evaluate import evaluate

    check_output(output)
    weights = io.load_weights(weights_spec)
    table = io.load_standardisation(standardisation)
    ids, genotypes = io.read_genotypes(genotype_file)
    rows = evaluate(genotypes, weights=weights, standardisation=table).records(ids)
    for row, gen in zip(rows, genotypes.records()):
        row["x"], row["breaks"] = gen["x"], gen["breaks"]
        row["weights"] = weights.name
    io.write_records(output, rows)
    click.echo(f"measured {len(rows)} vases into {output}")


@click.command()
@click.option("--method", type=click.Choice(["first", "final", "birkhoff", "map-elites"]), default="final", show_default=True,
              help="The GA of SPEC §6 (first, final, birkhoff) or a MAP-Elites archive (map-elites).")
@click.option("--weights", "weights_spec", default=None, help="Preset (first, final) or a JSON weights file; default: the method's table.")
@click.option("--population", type=click.IntRange(2, 100_000), default=20, show_default=True)
@click.option("--children-per-parent", type=click.IntRange(1, 1000), default=3, show_default=True)
@click.option("--generations", type=click.IntRange(0, 1_000_000), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(0), required=True, help="Random seed; the whole run follows from it.")
@click.option("--gene-mutation", type=click.FloatRange(0, 1), default=0.2, show_default=True)
@click.option("--break-toggle", type=click.FloatRange(0, 1), default=0.05, show_default=True)
@click.option("--break-move", type=click.FloatRange(0, 1), default=0.2, show_default=True)
@click.option("--flip", type=click.FloatRange(0, 1), default=0.2, show_default=True)
@click.option("--orientation-flip", type=click.FloatRange(0, 1), default=0.5, show_default=True, help="Final method and map-elites: chance to turn over a vase whose orientation score is negative, after scoring (final: every member of the pool).")
@click.option("--similarity-threshold", type=click.FloatRange(0), default=10.0, show_default=True)
@click.option("--penalty", type=click.Choice(["scaled", "linear"]), default=None, help="Similarity penalty rule; default: the method's.")
@click.option("--few-points-base", type=float, default=None, help="Final method: base weight of few_points (default: the table's, 0.1).")
@click.option("--few-points-spread", type=click.FloatRange(0), default=1 / 12, show_default=True, help="Final method: std of the random part of the few_points weight.")
@click.option("--few-points-as-is", is_flag=True, help="Final method: use the weights' few_points weight unchanged (no random draw), e.g. a fitted one.")
@click.option("--initial", type=click.Path(path_type=Path), default=None, help="Start from these genotypes instead of a random population.")
@click.option("--standardisation", type=click.Path(path_type=Path), default=None)
@click.option("-o", "--output", type=OUTPUT, required=True, help="JSONL/Parquet of the final population (map-elites: the archive); a .run.json record is written beside it.")
@click.option("--descriptors", default=None, help="map-elites: comma-separated behaviour descriptors [default: bulge,taper].")
@click.option("--cells", default=None, help="map-elites: cells per descriptor, comma-separated [default: each descriptor's own].")
@click.option("--emitter", type=click.Choice(["iso_line", "gaussian", "cma_me"]), default=None, help="map-elites: the pyribs emitter [default: iso_line].")
@click.option("--emitters", type=click.IntRange(1, 1000), default=None, help="map-elites: number of emitters [default: 4].")
@click.option("--batch-size", type=click.IntRange(1, 100_000), default=None, help="map-elites: vases per emitter per iteration [default: 25].")
@click.option("--iterations", type=click.IntRange(1, 1_000_000), default=None, help="map-elites: iterations [default: 60, i.e. 6000 evaluations].")
@click.option("--sigma", type=click.FloatRange(0, min_open=True), default=None, help="map-elites: mutation step of the emitters [default: 0.1].")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None, help="map-elites: also draw the archive heat map (PNG).")
def evolve(method, weights_spec, seed, initial, standardisation, output, descriptors, cells, emitter, emitters,
           batch_size, iterations, sigma, plot, **options) -> None:
    """Evolve vases with the genetic algorithm of SPEC §6, or fill a MAP-Elites archive.

    Writes the final population best first, and beside it a run record (seed,
    method, weights, parameters, software versions, per-generation fitness).
    With --method map-elites it writes every elite of the archive (genotype,
    descriptors, cell, fitness, measures) best first; pick a set from it with
    `vaserender select`.

    Each vase is measured once and keeps that record. The final method turns
    over every vase of the pool whose orientation score is negative with
    probability --orientation-flip after scoring (parents included); a turned
    vase keeps its style score. The first method leaves orientation to mutation.

    \b
    Example:
      vaserender evolve --method final --weights final --generations 100 --seed 7 -o outputs/evolved.jsonl
      vaserender evolve --method map-elites --seed 7 -o outputs/archive.jsonl --plot outputs/archive.png
    """
    from vaserender import io

    check_output(output)
    if options.pop("few_points_as_is"):
        ctx = click.get_current_context()
        for name in ("few_points_base", "few_points_spread"):
            if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
                raise UsageError(f"--few-points-as-is takes the weights' few_points weight; it excludes --{name.replace('_', '-')}")
        options["few_points_spread"] = 0.0
    qd_options = {"descriptors": descriptors, "cells": cells, "emitter": emitter, "emitters": emitters,
                  "batch_size": batch_size, "iterations": iterations, "sigma": sigma}
    if method == "map-elites":
        return _evolve_map_elites(weights_spec=weights_spec, seed=seed, initial=initial, standardisation=standardisation,
                                  output=output, plot=plot, options=options, qd_options=qd_options)
    given = [name for name, value in {**qd_options, "plot": plot}.items() if value is not None]
    if given:
        raise UsageError(f"--{given[0].replace('_', '-')} applies only to --method map-elites")
    from vaserender.search.ga import EvolutionParams
    from vaserender.search.runs import ga_run

    weights = io.load_weights(weights_spec or ("first" if method == "first" else "final"))
    table = io.load_standardisation(standardisation)
    initial_ids, initial_genotypes = io.read_genotypes(initial) if initial else (None, None)
    params = EvolutionParams(method=method, **options)
    if initial_genotypes is not None and len(initial_genotypes) != params.population:
        raise UsageError(f"{initial}: holds {len(initial_genotypes)} vases but --population is {params.population}")
    run = ga_run(seed, params=params, weights=weights, standardisation=table, initial=initial_genotypes)
    if method == "final":
        click.echo(few_points_line(weights, run.record["weights"], options), err=True)
    record = {**run.record, "initial": str(initial) if initial else None,
              "standardisation": _standardisation_source(standardisation), "output": output.name}
    record_path = run_record_path(output)
    with io.atomic_path(record_path) as tmp_record:
        io.write_json(tmp_record, record)
        io.write_records(output, run.rows)
    click.echo(f"evolved {len(run.rows)} vases ({method}, {params.generations} generations, {run.seconds:.2f} s): "
               f"best fitness {run.result.fitness[0]:.4f}; wrote {output} and {record_path}")


def few_points_line(weights, drawn: dict, options: dict) -> str:
    """The stderr line that states the ``few_points`` weight a final-method run drew (SPEC §6)."""
    base = weights.get("few_points") if options["few_points_base"] is None else options["few_points_base"]
    spread = options["few_points_spread"]
    if spread == 0:
        return f"few_points weight {drawn['few_points']:.4f}, used as given (no random draw)"
    return (f"few_points weight {drawn['few_points']:.4f}, drawn as {base:g} + {spread:.3g} x N(0, 1) "
            f"(the weights gave {weights.get('few_points'):g}; --few-points-as-is uses it unchanged)")


def _evolve_map_elites(*, weights_spec, seed, initial, standardisation, output, plot, options, qd_options) -> None:
    """The ``evolve --method map-elites`` branch: check the options, run, write archive, record and plot."""
    from vaserender import io
    from vaserender.plots.archive import archive_heatmap
    from vaserender.search.ga import EvolutionParams
    from vaserender.search.map_elites import MapElitesParams
    from vaserender.search.runs import map_elites_run

    ctx = click.get_current_context()
    for name in GA_ONLY:
        if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
            raise UsageError(f"--{name.replace('_', '-')} applies only to the GA methods, not map-elites")
    if initial is not None:
        raise UsageError("--initial applies only to the GA methods, not map-elites")
    check_png(plot, "--plot", output)
    kwargs = {k: v for k, v in qd_options.items() if v is not None and k not in ("descriptors", "cells")}
    if qd_options["descriptors"] is not None:
        kwargs["descriptors"] = name_list(qd_options["descriptors"])
    if qd_options["cells"] is not None:
        kwargs["cells"] = int_list(qd_options["cells"], "--cells")
    params = MapElitesParams(flip=options["flip"], orientation_flip=options["orientation_flip"], **kwargs)
    draw = EvolutionParams(method="final", few_points_base=options["few_points_base"],
                           few_points_spread=options["few_points_spread"])
    weights = io.load_weights(weights_spec or "final")
    run = map_elites_run(seed, params=params, draw=draw, weights=weights,
                         standardisation=io.load_standardisation(standardisation))
    click.echo(few_points_line(weights, run.record["weights"], options), err=True)
    result = run.result
    if not len(result.elites):
        raise UsageError("the archive holds no valid vase (every one exceeded the maximum radius)")
    record = {**run.record, "standardisation": _standardisation_source(standardisation), "output": output.name,
              "plot": plot.name if plot else None}
    record_path = run_record_path(output)
    image = None if plot is None else archive_heatmap(
        result, title=f"MAP-Elites seed {seed}: best fitness per cell ({len(result.elites)}/{result.cells} cells)")
    with io.atomic_path(record_path) as tmp_record:
        io.write_json(tmp_record, record)
        write_rows_and_picture(output, run.rows, image, plot)
    click.echo(f"filled {len(result.elites)} of {result.cells} cells ({result.coverage:.0%}) with "
               f"{result.evaluations} evaluations in {run.seconds:.2f} s: best fitness {result.objective[0]:.4f}; "
               f"wrote {output} and {record_path}" + (f" and {plot}" if plot else ""))


def _standardisation_source(path: Path | None) -> str:
    from vaserender import io

    return str(path) if path else "shipped:" + io.STANDARDISATION_FILE.name


@click.command()
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Where to write the table (JSON).")
@click.option("-n", "--count", type=click.IntRange(1000), default=100_000, show_default=True,
              help="Random genotypes within the radius limit (each counted in both views).")
@click.option("--seed", type=click.IntRange(0), default=2012, show_default=True)
def calibrate(output: Path, count: int, seed: int) -> None:
    """Recompute the standardisation table (mean and std of every measure, SPEC §4).

    Over the first N random genotypes whose widest radius is at most 2, each counted
    upright and inverted (same style values, negated orientation values). The shipped
    table is this command's output with its defaults:

    \b
      vaserender calibrate -o vaserender/resources/standardisation-v2.json
    """
    import dataclasses

    from vaserender import io
    from vaserender.core.calibration import standardisation_table

    table = standardisation_table(count=count, seed=seed)
    table = dataclasses.replace(table, info={**table.info, "software": io.software_versions()})
    io.write_json(output, table.to_dict())
    click.echo(f"wrote the standardisation (measure version {table.measure_version}) of {count} viable vases, "
               f"{table.info['drawn']} drawn, to {output}")
