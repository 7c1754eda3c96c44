"""The data files vaserender ships, all read through :mod:`importlib.resources`.

- ``standardisation-v{N}.json`` (beside this module): the standardisation tables.
- ``vaserender/scenes/``: the studio catalogue (studios, quality presets, the control
  set, ``jobs/demo.toml``). In the source tree it is the top-level ``scenes/`` folder,
  which ``pyproject.toml`` maps into the wheel.
- ``vaserender/survey/web/``: the web survey's page, script, style and texts.
- ``vaserender/bench/cycles_worker.py``: the script Blender's interpreter runs.

Each function returns a :class:`~importlib.resources.abc.Traversable` (open it, read it,
join names to it); wrap it in :func:`importlib.resources.as_file` where a real path
is needed, for a subprocess or for paths relative to a file.
"""

from __future__ import annotations

from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path


def standardisation_file(version: int) -> Traversable:
    """The shipped standardisation table of ``version`` (it may not exist; check ``is_file()``)."""
    return files(__name__) / f"standardisation-v{version}.json"


def standardisation_versions() -> list[int]:
    """The versions of the shipped standardisation tables, ascending."""
    names = (p.name for p in files(__name__).iterdir())
    stems = (n.removeprefix("standardisation-v").removesuffix(".json") for n in names
             if n.startswith("standardisation-v") and n.endswith(".json"))
    return sorted(int(s) for s in stems if s.isdigit())


def scenes() -> Traversable:
    """The shipped studio catalogue.

    A wheel holds it as ``vaserender/scenes``. An editable install (``pip install -e .``,
    as ``make setup`` does) or a run from the source tree has no such folder: the
    editable finder of setuptools maps only importable packages, not a data-only folder
    outside the package, so there the catalogue is the checkout's top-level ``scenes/``
    beside the package, the very folder the wheel is built from.
    """
    packaged = files("vaserender") / "scenes"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "scenes"


def web_asset(name: str) -> Traversable:
    """A file of the static web survey (``index.html``, ``survey.js``, ``texts.html``, ...)."""
    return files("vaserender.survey") / "web" / name


def cycles_worker() -> Traversable:
    """The script the render benchmark runs under Blender's Python."""
    return files("vaserender.bench") / "cycles_worker.py"


__all__ = ["cycles_worker", "scenes", "standardisation_file", "standardisation_versions", "web_asset"]
