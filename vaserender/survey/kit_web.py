"""The static web survey: index.html, survey.js, style.css, config.js and images/.

No server is needed: settings and items are a script (``config.js``), so the page
works from ``file://`` as well as from any static host. Every word it shows comes
from the kit's texts (``texts.py``), inlined as ``<template>`` elements.

The page follows the conventions of online studies: progress is kept in the
browser's ``localStorage`` and resumed after a reload (same participant code, seed,
screen and answers), leaving the page mid-session asks for confirmation, held keys
(key repeat) and keys with a modifier are ignored, answers sooner than ``min_rt_ms``
after a screen is ready are ignored, a screen whose pictures did not load accepts no
answer (it offers a retry, and after a failed retry a skip, both logged), and hover
highlighting waits until the pointer moves on each new screen. Recruitment-platform
URL parameters (Prolific's ``PROLIFIC_PID``, ``STUDY_ID``, ``SESSION_ID``, or generic
``participant``, ``study``, ``session``) are recorded with every answer. At the end
the page POSTs the answers as JSON to ``results_url`` (if set), offers the CSV file
and a copy to the clipboard as fallbacks, and sends the participant to ``redirect``.

:func:`web_session` is the page's session in Python: from the same config, session
seed and answers it shows the same screens, in the same order, as ``survey.js``.
"""

from __future__ import annotations

import html
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from vaserender.resources import web_asset
from vaserender.survey import POSITIONS, TRIAL_SIZE
from vaserender.survey.design import adaptive_choose, draw_apart
from vaserender.survey.prng import SessionRandom
from vaserender.survey.protocol import record_choice
from vaserender.survey.texts import plain, to_html

ASSETS = ("index.html", "survey.js", "style.css")


def web_config(kit: Mapping[str, Any]) -> dict[str, Any]:
    """The settings the page reads: items, design, number of trials, attention-check screens,
    the vase of each item (``groups``, None when views may share a screen), the minimum
    response time, and the optional results endpoint and completion redirect."""
    params = kit["parameters"]
    order: dict[str, int] = {}
    groups = [order.setdefault(it["vase_id"], len(order)) for it in kit["items"]]
    items = [{"id": it["image_id"], "src": f"images/{it['image_id']}.png"} for it in kit["items"]]
    scored = [t["items"] for t in kit["trials"] if not t["attention"]]
    return {
        "kit_id": kit["kit_id"],
        "design": params["web_design"],
        "trials": params["trials"],
        "attention": [t["trial"] for t in kit["trials"] if t["attention"]],
        "background": True,
        "items": items,
        "index": {it["id"]: i for i, it in enumerate(items)},
        "balanced": scored,
        "groups": groups if params.get("views_per_screen", "any") == "one" else None,
        "min_rt_ms": int(params.get("min_rt_ms", 0)),
        "results_url": params.get("results_url") or "",
        "redirect": params.get("redirect") or "",
    }


def write_web_kit(folder: Path, *, kit: Mapping[str, Any], dataset: Path, texts: Mapping[str, str]) -> None:
    """Write the web kit into ``folder`` (inside the kit's temporary folder); ``texts`` the filled templates."""
    (folder / "images").mkdir(parents=True)
    for it in kit["items"]:
        shutil.copyfile(dataset / it["file_name"], folder / "images" / f"{it['image_id']}.png")
    for name in ASSETS:
        text = web_asset(name).read_text(encoding="utf-8")
        if name == "index.html":
            words = {k: v for k, v in texts.items() if k.startswith("text-")}
            text = text.replace("<!--TITLE-->", html.escape(plain(texts["text-title"]))).replace("<!--TEXTS-->", to_html(words))
        (folder / name).write_text(text, encoding="utf-8")
    config = json.dumps(web_config(kit), indent=1)
    (folder / "config.js").write_text(f"window.VASE_SURVEY = {config};\n", encoding="utf-8")


@dataclass(frozen=True, kw_only=True)
class Screen:
    """One screen of a web session: ``items`` are item indices in screen order A-D."""

    number: int  # 1-based, over scored trials and attention checks
    items: tuple[int, ...]
    check: str  # the instructed position of an attention check; "" on a scored trial
    chosen: int = -1  # the slot the participant chose, 0..3 (-1 before the choice, or skipped)


def web_session(config: Mapping[str, Any], *, seed: int, choose: Callable[[Screen], int | None]) -> list[Screen]:
    """The screens ``survey.js`` shows for ``config`` (:func:`web_config`) and session ``seed``.

    ``choose(screen)`` answers each screen with a slot 0..3, or None for a screen skipped
    because its pictures did not load. The draws, in the page's order: the balanced
    design first shuffles the kit's trials; then per screen, an attention check draws
    its position (``below(4)``) and 4 items of all (``draw``, or ``draw_apart`` with
    groups), a scored trial takes the next balanced trial or
    :func:`~vaserender.survey.design.adaptive_choose`; then the 4 are shuffled into
    screen order. Only answered scored trials change points and tests.
    """
    random = SessionRandom(seed)
    n = len(config["items"])
    points, tests = np.zeros(n), np.zeros(n)
    balanced = random.shuffle(config["balanced"]) if config["design"] == "balanced" else []
    checks = set(config["attention"])
    groups = config.get("groups")
    screens, scored = [], 0
    for number in range(1, config["trials"] + len(checks) + 1):
        if number in checks:
            check = POSITIONS[random.below(len(POSITIONS))]
            items = random.draw(range(n), TRIAL_SIZE) if groups is None else draw_apart(random, range(n), TRIAL_SIZE, groups)
        elif config["design"] == "balanced":
            check, items = "", [config["index"][i] for i in balanced[scored % len(balanced)]]
        else:
            check, items = "", adaptive_choose(points=points, tests=tests, random=random,
                                               groups=None if groups is None else np.array(groups)).tolist()
        screen = Screen(number=number, items=tuple(int(i) for i in random.shuffle(items)), check=check)
        answer = choose(screen)
        slot = -1 if answer is None else int(answer)
        if answer is not None and not 0 <= slot < TRIAL_SIZE:
            raise ValueError(f"screen {number}: a choice is a slot 0..{TRIAL_SIZE - 1} or None, got {answer}")
        if not check:
            if slot >= 0:
                record_choice(points, tests, np.array(screen.items), screen.items[slot])
            scored += 1
        screens.append(Screen(number=number, items=screen.items, check=check, chosen=slot))
    return screens
