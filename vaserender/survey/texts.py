"""The words of a survey kit: the texts template (``web/texts.html``) and a user's edited copy.

A texts file is a list of ``<template id="NAME">...</template>`` blocks. The web page
shows the ``text-*`` templates, the print kit the ``paper-*`` ones. A user's file
overrides the defaults template by template; an id the default file does not have is
an error (a typo would otherwise be silently ignored). :func:`fill` puts the kit's
numbers into the ``{placeholders}`` known when the kit is made; ``{n}``, ``{total}``
and ``{position}`` are left for the page.
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Mapping

from vaserender.errors import InputError
from vaserender.resources import web_asset

TEMPLATE = re.compile(r'<template id="([\w-]+)">(.*?)</template>', flags=re.S)


def parse_templates(text: str) -> dict[str, str]:
    """``{id: inner html}`` of every template of a texts file, in file order."""
    return {name: body.strip() for name, body in TEMPLATE.findall(text)}


def load_texts(path: Path | None) -> dict[str, str]:
    """The default templates, overridden by those of the file at ``path`` (if given)."""
    texts = parse_templates(web_asset("texts.html").read_text(encoding="utf-8"))
    if path is None:
        return texts
    path = Path(path)
    if not path.is_file():
        raise InputError("no such texts file", file=path)
    try:
        own = parse_templates(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    if not own:
        raise InputError('holds no <template id="..."> block (start from `vaserender survey texts`)', file=path)
    unknown = [name for name in own if name not in texts]
    if unknown:
        raise InputError(f"unknown template ids {', '.join(unknown)} (the ids are those of the default texts file)", file=path)
    return texts | own


def substitute(body: str, values: Mapping[str, object]) -> str:
    """``body`` with each ``{key}`` of ``values`` replaced (other braces left as they are)."""
    return re.sub(r"\{(\w+)\}", lambda m: str(values[m.group(1)]) if m.group(1) in values else m.group(0), body)


def fill(texts: Mapping[str, str], values: Mapping[str, object]) -> dict[str, str]:
    """Each template with ``{key}`` replaced by ``values[key]`` (others left as they are)."""
    return {name: substitute(body, values) for name, body in texts.items()}


def plain(body: str) -> str:
    """The text of a template without markup: paragraphs separated by a blank line."""
    paragraphs = [re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", p))).strip()
                  for p in re.split(r"</p>|<br\s*/?>", body)]
    return "\n\n".join(p for p in paragraphs if p)


def to_html(texts: Mapping[str, str]) -> str:
    """The templates as a block of ``<template>`` elements, for the web page."""
    return "\n".join(f'<template id="{name}">{body}</template>' for name, body in texts.items())
