"""The ``vaserender`` command line: a thin layer that parses options and calls the library.

Commands live in ``vaserender/cli/``; they are imported only when used, so
``vaserender --help`` stays instant.
"""

from __future__ import annotations

import importlib
import shlex
from typing import Any

import click

from vaserender import __version__
from vaserender.cli.common import error_boundary

#: command name -> "module:attribute" of its click command.
COMMANDS = {
    "sample": "vaserender.cli.core:sample",
    "measure": "vaserender.cli.core:measure",
    "evolve": "vaserender.cli.core:evolve",
    "select": "vaserender.cli.select:select",
    "calibrate": "vaserender.cli.core:calibrate",
    "reproduce": "vaserender.cli.reproduce:reproduce",
    "bench": "vaserender.cli.bench:bench",
    "doctor": "vaserender.cli.doctor:doctor",
    "demo": "vaserender.cli.demo:demo",
    "dataset": "vaserender.cli.dataset:dataset",
    "render": "vaserender.cli.render:render",
    "mesh": "vaserender.cli.mesh:mesh",
    "survey": "vaserender.cli.survey:survey",
    "weights": "vaserender.cli.weights:weights",
}


#: Key of the command line in ``click.Context.meta``, quoted by bug reports.
COMMAND_LINE = "vaserender.command_line"


class LazyGroup(click.Group):
    """The top-level group: imports a command's module only when it runs, and is the
    CLI's single error boundary (:func:`vaserender.cli.common.error_boundary`)."""

    def make_context(self, info_name: str | None, args: list[str], parent: click.Context | None = None,
                     **extra: Any) -> click.Context:
        line = shlex.join(["vaserender", *args])
        ctx = super().make_context(info_name, list(args), parent=parent, **extra)
        ctx.meta[COMMAND_LINE] = line
        return ctx

    def invoke(self, ctx: click.Context) -> Any:
        with error_boundary(ctx.meta.get(COMMAND_LINE, ctx.command_path)):
            return super().invoke(ctx)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vaserender")
def main() -> None:
    """Sample and evolve vases, mesh them, render studio images, build datasets.

    \b
    Example:
      vaserender sample -n 100 --seed 1 -o outputs/random.jsonl
      vaserender measure outputs/random.jsonl -o outputs/measures.jsonl
    """


if __name__ == "__main__":
    main()
