"""``vaserender weights fit``."""

from __future__ import annotations

from pathlib import Path

import click


@click.group()
def weights() -> None:
    """Weights from survey results, for `vaserender evolve --weights FILE`.

    \b
    Example:
      vaserender weights fit outputs/results --method logit -o outputs/weights.json
      vaserender evolve --weights outputs/weights.json --seed 7 -o outputs/mine.jsonl
    """


@weights.command()
@click.argument("results", type=click.Path(file_okay=False, path_type=Path))
@click.option("--method", type=click.Choice(["spearman", "logit"]), default="logit", show_default=True,
              help="spearman: SPEC §9's correlations; logit: conditional logit of the choices on the measures.")
@click.option("--measures", default="final", show_default=True, help="final or first (that table's 9 measures), or a,b,c.")
@click.option("--engine", type=click.Choice(["newton", "statsmodels"]), default="newton", show_default=True,
              help="Logit solver: NumPy Newton, or statsmodels ConditionalLogit (same estimate, slower).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Weights JSON file.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), help="Also draw measures against scores (PNG).")
def fit(results, method, measures, engine, output, plot) -> None:
    """Fit weights from a RESULTS folder of `vaserender survey ingest`.

    The file holds "weights" (measure -> weight, what evolve reads) and beside it
    the standard errors (logit), correlations and p-values (spearman), notes,
    parameters and software versions.

    \b
    Example:
      vaserender weights fit outputs/results --method spearman -o outputs/weights.json --plot outputs/weights.png
    """
    from vaserender import io
    from vaserender.core.scores import weights_from_mapping
    from vaserender.survey.results import fit_weights, read_results

    result, doc = fit_weights(results, method=method, measures=measures, engine=engine)
    weights_from_mapping(doc, name=str(output))  # the file must load in evolve
    io.write_json(output, doc)
    if plot:
        from vaserender.plots.survey import measure_score_plot

        _, items, _ = read_results(results)
        measure_score_plot(items, dict(result.weights), plot, target="strength" if method == "logit" else "score",
                           title=f"{method} weights; y = item {'strength' if method == 'logit' else 'score'}")
    for note in result.notes:
        click.echo(f"note: {note}", err=True)
    width = max(len(k) for k in result.weights)
    for k, v in result.weights.items():
        d = result.details[k]
        extra = f" ± {d['se']:.3f}" if method == "logit" and d.get("se") is not None else (
            f"  (rho {d['correlation']:.3f}, p {d['p_value']:.3f})" if d.get("correlation") is not None else "")
        click.echo(f"{k:<{width}}  {v:+.4f}{extra}")
    click.echo(f"weights in {output}")
