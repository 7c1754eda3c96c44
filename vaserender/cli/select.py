"""``vaserender select``: a diverse set of vases, e.g. from a MAP-Elites archive."""

from __future__ import annotations

from pathlib import Path

import click

from vaserender.cli.common import finite
from vaserender.cli.outputs import check_output, check_png, write_rows_and_picture


@click.command()
@click.argument("vase_file", type=click.Path(path_type=Path))
@click.option("-k", "--count", type=click.IntRange(1, 100_000), default=10, show_default=True, help="How many vases to pick.")
@click.option("--threshold", type=click.FloatRange(0), default=10.0, show_default=True, callback=finite, help="No two picked vases are closer than this difference D (SPEC §6).")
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

    Each row keeps its record. With --weights the vases are measured again and each
    row carries the fresh record (measures, scores, `measure_version`); without it
    the rows' own `fitness` is ranked, which needs every row of one measure version.

    \b
    Example:
      vaserender select outputs/archive.jsonl -k 10 -o outputs/picked.jsonl --sheet outputs/picked.png
    """
    import numpy as np

    from vaserender.search import diversity
    from vaserender import io
    from vaserender.core.evaluate import evaluate
    from vaserender.errors import InputError
    from vaserender.plots.archive import contact_sheet_image

    check_output(output)
    check_png(sheet, "--sheet", output)
    ids, genotypes = io.read_genotypes(vase_file)
    records = io.read_records(vase_file)
    lines = [rec.pop("__line__", i + 1) for i, rec in enumerate(records)]
    if weights_spec is not None:
        weights = io.load_weights(weights_spec)
        scored = evaluate(genotypes, weights=weights, standardisation=io.load_standardisation(standardisation))
        score = scored.fitness("final")  # the style score, -40 over the radius limit
        records = [{**rec, **fresh} for rec, fresh in zip(records, scored.records(ids))]
    else:
        versions = sorted({str(rec.get("measure_version", "unrecorded")) for rec in records})
        if len(versions) > 1:
            raise InputError(f"{vase_file}: rows of measure versions {', '.join(versions)} cannot be ranked "
                             f"together; pass --weights to measure every vase again")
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
    write_rows_and_picture(output, rows, image, sheet)
    if len(picked) < count:
        click.echo(f"warning: only {len(picked)} of the {len(ids)} vases are mutually at least {threshold:g} apart; "
                   f"picked {len(picked)}, not {count}", err=True)
    sub = radii[picked]
    way = " (either way up)" if invariant else ""
    click.echo(f"picked {len(picked)} vases: mean fitness {score[picked].mean():.4f}, mean pairwise difference{way} "
               f"{diversity.mean_pairwise_difference(sub, invariant=invariant):.2f}; wrote {output}"
               + (f" and {sheet}" if sheet else ""))
