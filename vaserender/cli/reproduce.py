"""``vaserender reproduce``: SPEC §10's published facts, measured, each reproduced or not."""

from __future__ import annotations

from io import StringIO
from pathlib import Path

import click

from vaserender.cli.outputs import check_sheets_folder, write_sheets
from vaserender.cli.common import UsageError, int_list


@click.command()
@click.option("--seeds", default=None, help="Comma-separated distinct seeds, one evolution run each per experiment "
                                            "[default: 0,...,9; with --quick 0,1,2].")
@click.option("--quick", is_flag=True, help="A smoke test: fewer seeds, 30 generations, smaller samples (the report says so).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Also write the report (JSON).")
@click.option("--sheets", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for contact sheets of table A's converged design and of the final method per few_points weight.")
def reproduce(seeds: str | None, quick: bool, output: Path | None, sheets: Path | None) -> None:
    """Measure the original's published facts (SPEC §10) beside its values.

    Prints a table: each fact, the original's value, the measured one, and whether it
    is reproduced by the stated criterion. -o writes the report as JSON (measure
    version, seeds, parameters, software versions and every number behind the rows).
    The full run makes about 100 evolution runs (a minute or two).

    \b
    Example:
      vaserender reproduce -o outputs/reproduce.json --sheets outputs/reproduce
      vaserender reproduce --quick
    """
    from vaserender import io
    from vaserender.bench.fidelity import FidelityParams, contact_sheets, reproduce as measure

    if output is not None and output.suffix != ".json":
        raise UsageError(f"-o {output}: the report is JSON; give a name ending in .json")
    seed_list = None if seeds is None else int_list(seeds, "--seeds")
    if quick:
        params = FidelityParams.quick_run(seed_list)
    else:
        params = FidelityParams() if seed_list is None else FidelityParams(seeds=seed_list)
    if sheets is not None:
        check_sheets_folder(sheets)
    result = measure(params)
    report = result.report
    if sheets is not None:
        pictures = contact_sheets(result)
        report["sheets"] = {"folder": str(sheets), "files": sorted(pictures)}
        write_sheets(sheets, pictures)
    if output is not None:
        io.write_json(output, report)
    click.echo(table_text(report))


def table_text(report: dict) -> str:
    """The report as a readable table, then each row's criterion."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    table = Table(box=box.SIMPLE_HEAD)
    for name, width in (("fact", 26), ("original", 34), ("measured", 52), ("reproduced", 10)):
        table.add_column(name, max_width=width, overflow="fold")
    for row in report["rows"]:
        table.add_row(row["fact"], row["published"], row["measured"], "yes" if row["reproduced"] else "NO")
    console = Console(width=132, record=True, color_system=None, file=StringIO())
    console.print(table)
    head = (f"SPEC §10 reproduced: {report['reproduced']} of {report['facts']} facts "
            f"(measure version {report['measure_version']}, seeds {','.join(map(str, report['seeds']))}, "
            f"{report['parameters']['generations']} generations; {report['note']})")
    criteria = "\n".join(f"  {i + 1}. {row['fact']}: {row['criterion']}" for i, row in enumerate(report["rows"]))
    text = "\n".join(line.rstrip() for line in console.export_text().splitlines() if line.strip())
    return head + "\n\n" + text + "\n\ncriteria:\n" + criteria + "\n"
