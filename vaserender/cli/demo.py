"""``vaserender demo``: the whole pipeline on an embedded default job, no servers."""

from __future__ import annotations

from importlib.resources import as_file
from pathlib import Path

import click

from vaserender.resources import scenes

#: The demo job, relative to the shipped catalogue (its control set is ``../control.jsonl``).
DEMO_JOB = "jobs/demo.toml"


@click.command()
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), default=Path("outputs/demo"), show_default=True)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def demo(output: Path, quiet: bool) -> None:
    """Sample, evolve (GA, Birkhoff-only, MAP-Elites), render and package a small dataset.

    Runs the job in scenes/jobs/demo.toml: 20 vases from every kind of source, both
    orientations, 256 px, then verifies the dataset. Run it again to resume or reuse.

    \b
    Example:
      vaserender demo -o outputs/demo
    """
    from vaserender.data.build import build, load_spec
    from vaserender.data.verify import verify

    with as_file(scenes()) as catalogue:  # the job's relative paths need a real folder
        job = catalogue / DEMO_JOB
        spec = load_spec(job, {}, base=job.parent)
        report = build(spec, output, base=job.parent, progress=not quiet)
    problems = verify(output)
    if problems:
        raise click.ClickException("the demo dataset does not verify: " + "; ".join(problems[:5]))
    counts = report.counts
    click.echo(f"demo dataset in {output}: {counts['vases']} vases, {counts['images']} images "
               f"({', '.join(f'{k} {v}' for k, v in counts['per_source'].items())}); "
               f"{report.rendered} rendered now in {report.wall_seconds:.1f} s; verified. "
               f"Open {output}/README.md and {output}/contact_sheet.png.")
