"""``vaserender doctor``: check that the renderer can run on this machine."""

from __future__ import annotations

import json

import click

from vaserender.cli.common import UsageError


@click.command()
def doctor() -> None:
    """Check Mitsuba's llvm_ad_rgb variant and the LLVM library with a tiny kernel.

    Prints the versions found, or says what to install, and exits non-zero.

    \b
    Example:
      vaserender doctor
    """
    from vaserender.render.mitsuba import RendererUnavailable, check_backend

    try:
        versions = check_backend()
    except RendererUnavailable as err:
        raise UsageError(f"the renderer cannot run here: {err}") from None
    click.echo("renderer ready: " + json.dumps(versions))
