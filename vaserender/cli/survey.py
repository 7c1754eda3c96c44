"""``vaserender survey kit|ingest|simulate``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click

from vaserender.cli.common import UsageError


@click.group()
def survey() -> None:
    """Make survey kits from a dataset, read the answers back, simulate the protocol.

    \b
    Example:
      vaserender survey kit outputs/ds -o outputs/kit --print --web --seed 1
      vaserender survey ingest answers/*.csv --kit outputs/kit -o outputs/results
      vaserender weights fit outputs/results --method logit -o outputs/weights.json
    """


@survey.command()
@click.argument("dataset", type=click.Path(file_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True, help="Kit folder (replaced whole on success).")
@click.option("--print", "print_kit", is_flag=True, help="Write the print kit (A4 PDF, answer sheet).")
@click.option("--web", "web_kit", is_flag=True, help="Write the static web survey.")
@click.option("--trials", type=click.IntRange(1, 1_000_000), help="Scored trials (default: one per item, so each is shown 4 times).")
@click.option("--attention", type=click.IntRange(0, 20), default=2, show_default=True, help="Instructed-response attention checks.")
@click.option("--web-design", type=click.Choice(["adaptive", "balanced"]), default="adaptive", show_default=True,
              help="Web trials: SPEC §8's adaptive protocol, or the kit's balanced design.")
@click.option("--views-per-screen", type=click.Choice(["any", "one"]), default="any", show_default=True,
              help="any: both views of a vase are separate items and may share a screen (SPEC §8); "
                   "one: at most one view of each vase on a screen.")
@click.option("--split", help="Only images of this split (train, validation, test).")
@click.option("--texts", type=click.Path(dir_okay=False, path_type=Path),
              help="Edited copy of the texts template (every word the web page and the booklet show).")
@click.option("--min-rt-ms", type=click.IntRange(0, 60_000), default=300, show_default=True,
              help="Web: answers sooner than this after a screen is ready are ignored.")
@click.option("--redirect", metavar="URL", help="Web: send the participant here at the end (e.g. a platform's completion link).")
@click.option("--results-url", metavar="URL", help="Web: POST the answers as JSON to this endpoint at the end "
                                                   "(the CSV download and a copy stay as fallbacks).")
@click.option("--recovery", type=click.FloatRange(0, 1), default=0.8, show_default=True,
              help="Report the trials a session needs for this Spearman recovery in simulation (0: no report).")
@click.option("--recovery-share", type=click.FloatRange(0, 1, min_open=True), default=0.95, show_default=True,
              help="... in this share of simulated sessions.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of the design and the positions.")
def kit(dataset, output, print_kit, web_kit, trials, attention, web_design, views_per_screen, split, texts, min_rt_ms,
        redirect, results_url, recovery, recovery_share, seed) -> None:
    """Write a survey kit for the images of DATASET: 4 vases a trial, positions A-D.

    Without --print or --web, both are written. The kit holds kit.json (items,
    trials, seed, parameters, versions) and key.csv (trial, position, image id).
    Prints how many trials a session needs for the requested recovery (simulated
    sessions of SPEC §8's protocol with a participant who always picks the best
    of 4, as the original's validation: a lower bound for real participants), and
    warns when items go unshown.

    \b
    Example:
      vaserender survey kit outputs/ds -o outputs/kit --print --web --trials 60 --seed 1
      vaserender survey kit outputs/ds -o outputs/kit --web --results-url https://example.org/collect \\
          --redirect "https://app.prolific.com/submissions/complete?cc=CODE"
    """
    from vaserender.survey.kit import KitParams, make_kit

    if not (dataset / "images.parquet").is_file():
        raise UsageError(f"{dataset}: not a dataset folder (no images.parquet)")
    for name, url in (("--redirect", redirect), ("--results-url", results_url)):
        if url is not None and not url.lower().startswith(("https://", "http://")):
            raise UsageError(f"{name} must be an http(s) URL, got {url!r}")
    both = not (print_kit or web_kit)
    params = KitParams(seed=seed, trials=trials, attention=attention, print_kit=print_kit or both, web_kit=web_kit or both,
                       web_design=web_design, split=split, views_per_screen=views_per_screen, min_rt_ms=min_rt_ms,
                       redirect=redirect, results_url=results_url, recovery=recovery, recovery_share=recovery_share)
    record = make_kit(dataset, output, params=params, texts=texts)
    for w in record["warnings"]:
        click.echo(f"warning: {w}", err=True)
    plan = record["plan"]
    if plan is not None:
        needed = plan["trials"] if plan["trials"] is not None else "more than 5000"
        click.echo(f"trials a session needs for Spearman >= {plan['spearman']:g} in {plan['share']:.0%} of "
                   f"{plan['runs']} simulated sessions of {len(record['items'])} items: {needed} "
                   f"(a participant without noise; this kit has {record['parameters']['trials']})")
    parts = [p for p, on in (("print/survey.pdf", params.print_kit), ("web/index.html", params.web_kit)) if on]
    click.echo(f"kit {record['kit_id']} in {output}: {len(record['items'])} items, {len(record['trials'])} trials "
               f"({params.attention} attention checks); {', '.join(parts)}")


@survey.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--kit", "kit_dir", type=click.Path(file_okay=False, path_type=Path), required=True, help="The kit folder the answers belong to.")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True, help="Results folder (replaced whole on success).")
@click.option("--max-failed", type=click.IntRange(0), default=0, show_default=True,
              help="Exclude participants who failed more attention checks than this.")
@click.option("--alpha", type=click.FloatRange(min=0, min_open=True), default=0.01, show_default=True,
              help="Prior weight that keeps Plackett-Luce strengths finite.")
def ingest(files, kit_dir, output, max_failed, alpha) -> None:
    """Read web CSVs and typed paper answer sheets; score every item.

    Per item: shown, wins, points and SPEC §8's score, and a Plackett-Luce
    strength with its standard error. Invalid rows are errors naming file, line
    and field; failed attention checks and unanswered paper trials are warnings.

    \b
    Example:
      vaserender survey ingest answers/*.csv --kit outputs/kit -o outputs/results
    """
    from vaserender.survey.results import ingest as run

    record = run(list(files), kit_dir=kit_dir, out=output, max_failed=max_failed, alpha=alpha)
    for w in record["warnings"]:
        click.echo(f"warning: {w}", err=True)
    c = record["counts"]
    click.echo(f"results in {output}: {c['scored_trials']} scored trials from {c['participants']} participants "
               f"({len(c['participants_excluded'])} excluded; {c['attention_failed']} of {c['attention_checks']} "
               f"attention checks failed), {c['items']} items; {len(record['warnings'])} warnings")


@survey.command()
@click.option("--truth", type=click.Path(dir_okay=False, path_type=Path), required=True, help="CSV of item_id and score.")
@click.option("--runs", type=click.IntRange(1), default=80, show_default=True, help="Independent simulated sessions.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--target-std", type=click.FloatRange(min=0, min_open=True), default=4.0, show_default=True,
              help="A session stops when the standard deviation of the points reaches this.")
@click.option("--max-trials", type=click.IntRange(1), default=100_000, show_default=True)
@click.option("--noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Gumbel noise on the true scores at each choice (0: always the best).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), help="Also write the report here (JSON).")
def simulate(truth, runs, seed, target_std, max_trials, noise, output) -> None:
    """Validate SPEC §8's protocol: a simulated participant picks the highest known score.

    Prints JSON: Spearman correlation of the derived scores with the truth over
    the runs (min, median, ...), trials per run, seed, parameters, versions.

    \b
    Example:
      vaserender survey simulate --truth truth.csv --runs 80 --seed 1
    """
    import numpy as np

    from vaserender import io
    from vaserender.survey.ingest import read_truth
    from vaserender.survey.protocol import SimulationParams, simulate as run

    ids, scores = read_truth(truth)
    params = SimulationParams(runs=runs, target_std=target_std, max_trials=max_trials, noise=noise)
    start = time.perf_counter()
    result = run(scores, params=params, rng=np.random.default_rng(seed))
    elapsed = time.perf_counter() - start
    rho = result.spearman
    report = {
        "truth": str(truth), "items": len(ids), "seed": seed,
        "parameters": {"runs": runs, "target_std": target_std, "max_trials": max_trials, "noise": noise, "trial_size": params.size},
        "spearman": {"min": float(rho.min()), "median": float(np.median(rho)), "mean": float(rho.mean()), "max": float(rho.max()),
                     "runs_above_0.8": int((rho > 0.8).sum())},
        "trials_per_run": {"min": int(result.trials.min()), "median": float(np.median(result.trials)), "max": int(result.trials.max())},
        "runs_reaching_target": int(result.reached.sum()),
        "seconds": round(elapsed, 3), "software": io.software_versions(),
    }
    if output:
        io.write_json(output, report)
    click.echo(json.dumps(report, indent=2))
