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
@click.argument("results", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--method", type=click.Choice(["spearman", "logit"]), default="logit", show_default=True,
              help="spearman: SPEC §9's correlations; logit: conditional logit of the choices on the measures.")
@click.option("--measures", default="final", show_default=True, help="final or first (that table's 9 measures), or a,b,c.")
@click.option("--engine", type=click.Choice(["newton", "statsmodels"]), default="newton", show_default=True,
              help="Logit solver: NumPy Newton, or statsmodels ConditionalLogit (same estimate, slower).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Weights JSON file.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), help="Also draw each measure's partial effect (PNG).")
def fit(results, method, measures, engine, output, plot) -> None:
    """Fit weights from RESULTS folders of `vaserender survey ingest` (logit: their choices pooled).

    The file holds "weights" (measure -> weight, what evolve reads) and beside it
    the measure version, the standard errors (logit), correlations and p-values
    (spearman), notes, parameters and software versions. A note (also printed)
    says when the weights should not steer evolution: too few data for the number
    of measures, or no weight distinguishable from 0. Results of different
    measure versions are not combined.

    The plot shows, per measure, what its weight is fitted to: logit, each item's
    strength less the fitted effect of the other measures (a partial residual)
    against the measure, with the joint weight as the slope; spearman, the ranks
    of the score against the ranks of the measure, with the correlation as the slope.

    \b
    Example:
      vaserender weights fit outputs/results --method spearman -o outputs/weights.json --plot outputs/weights.png
      vaserender weights fit outputs/results-lab outputs/results-online -o outputs/weights.json
    """
    from vaserender import io
    from vaserender.core.scores import weights_from_mapping
    from vaserender.plots.survey import partial_effects_image
    from vaserender.survey.results import fit_weights

    result, doc, panels = fit_weights(results, method=method, measures=measures, engine=engine)
    weights_from_mapping(doc, name=str(output))  # the file must load in evolve
    if plot:
        y_label = ("strength less the other measures' fitted effect (log-odds)" if method == "logit"
                   else "rank of the score, standardised")
        x_label = "measure (standard deviations)" if method == "logit" else "rank of the measure, standardised"
        image = partial_effects_image(panels, title=f"{method} weights: each measure's partial effect", x_label=x_label,
                                      y_label=y_label)
        with io.atomic_path(plot) as tmp_plot:  # the plot's folder is checked before the weights file is replaced
            image.save(tmp_plot, format="PNG")
            io.write_json(output, doc)
    else:
        io.write_json(output, doc)
    for note in result.notes:
        click.echo(f"note: {note}", err=True)
    width = max(len(k) for k in result.weights)
    for k, v in result.weights.items():
        d = result.details[k]
        extra = f" ± {d['se']:.3f}" if method == "logit" and d.get("se") is not None else (
            f"  (rho {d['correlation']:.3f}, p {d['p_value']:.3f})" if d.get("correlation") is not None else "")
        click.echo(f"{k:<{width}}  {v:+.4f}{extra}")
    click.echo(f"weights in {output}")
