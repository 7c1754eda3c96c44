"""``vaserender demo``: the whole pipeline on an embedded default job, no servers."""

from __future__ import annotations

from pathlib import Path

import click

from vaserender.cli.common import clean_errors

DEMO_JOB = Path(__file__).resolve().parents[2] / "scenes" / "jobs" / "demo.toml"


@click.command()
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), default=Path("outputs/demo"), show_default=True)
@click.option("--quiet", is_flag=True, help="No progress bar.")
@clean_errors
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

    spec = load_spec(DEMO_JOB, {}, base=DEMO_JOB.parent)
    report = build(spec, output, base=DEMO_JOB.parent, progress=not quiet)
    problems = verify(output)
    if problems:
        raise click.ClickException("the demo dataset does not verify: " + "; ".join(problems[:5]))
    counts = report.counts
    click.echo(f"demo dataset in {output}: {counts['vases']} vases, {counts['images']} images "
               f"({', '.join(f'{k} {v}' for k, v in counts['per_source'].items())}); "
               f"{report.rendered} rendered now in {report.wall_seconds:.1f} s; verified. "
               f"Open {output}/README.md and {output}/contact_sheet.png.")
