"""``vaserender bench``: the benchmarks that the performance goals are measured with."""

from __future__ import annotations

import importlib
import json

import click

#: subcommand -> "module:attribute"; modules are imported only when used.
BENCHMARKS = {
    "measures": "vaserender.cli.bench:measures",
    "farm": "vaserender.cli.bench:farm",
    "diversity": "vaserender.cli.bench_diversity:diversity",
    "render": "vaserender.cli.bench_render:render",
}


class _LazyBench(click.Group):
    def list_commands(self, ctx):
        return sorted(BENCHMARKS)

    def get_command(self, ctx, name):
        if name not in BENCHMARKS:
            return None
        module, attr = BENCHMARKS[name].split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=_LazyBench)
def bench() -> None:
    """Run a benchmark and print its figures as JSON.

    \b
    Example:
      vaserender bench measures
    """


@bench.command()
@click.option("-n", "--count", type=click.IntRange(1000), default=100_000, show_default=True)
@click.option("--loop-count", type=click.IntRange(10), default=2_000, show_default=True, help="Vases measured one at a time for the baseline.")
@click.option("--generations", type=click.IntRange(1), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
def measures(count: int, loop_count: int, generations: int, seed: int) -> None:
    """Measures per second, batched vs one vase at a time; and a final-method evolution."""
    from threadpoolctl import threadpool_limits

    from vaserender.bench.core import bench_evolve, bench_measures

    with threadpool_limits(1):  # the goal is per core
        report = bench_measures(count=count, loop_count=loop_count, seed=seed)
        report["evolve"] = bench_evolve(generations=generations, seed=seed)
    click.echo(json.dumps(report, indent=2))


@bench.command()
@click.option("--items", type=click.IntRange(1), default=200, show_default=True)
@click.option("--size", type=click.IntRange(16, 4096), default=128, show_default=True)
@click.option("--quality", default="draft", show_default=True)
@click.option("--workers", type=click.IntRange(1, 64), default=1, show_default=True)
def farm(items: int, size: int, quality: str, workers: int) -> None:
    """Farm pipeline efficiency: summed render time / (wall time x workers), and per-item overhead."""
    from vaserender.bench.farm import bench_farm

    click.echo(json.dumps(bench_farm(items=items, size=size, quality=quality, workers=workers), indent=2))
