"""The static web survey: index.html, survey.js, style.css, config.js and images/.

No server and no network: settings and items are a script (``config.js``), so the
page works from ``file://`` as well as from any static host. The texts (consent,
background question, instructions, thanks) are inlined from a template file.

:func:`web_session` is the page's session in Python: from the same config, session
seed and answers it shows the same screens, in the same order, as ``survey.js``.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from vaserender.survey import POSITIONS, TRIAL_SIZE
from vaserender.survey.design import adaptive_choose
from vaserender.survey.prng import SessionRandom
from vaserender.survey.protocol import record_choice

from vaserender.resources import web_asset

ASSETS = ("index.html", "survey.js", "style.css")


def web_config(kit: Mapping[str, Any]) -> dict[str, Any]:
    """The settings the page reads: items, design, number of trials, attention-check screens."""
    params = kit["parameters"]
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
    }


def write_web_kit(folder: Path, *, kit: Mapping[str, Any], dataset: Path, texts: str) -> None:
    """Write the web kit into ``folder`` (inside the kit's temporary folder)."""
    (folder / "images").mkdir(parents=True)
    for it in kit["items"]:
        shutil.copyfile(dataset / it["file_name"], folder / "images" / f"{it['image_id']}.png")
    for name in ASSETS:
        text = web_asset(name).read_text(encoding="utf-8")
        if name == "index.html":
            text = text.replace("<!--TEXTS-->", texts)
        (folder / name).write_text(text, encoding="utf-8")
    config = json.dumps(web_config(kit), indent=1)
    (folder / "config.js").write_text(f"window.VASE_SURVEY = {config};\n", encoding="utf-8")


@dataclass(frozen=True, kw_only=True)
class Screen:
    """One screen of a web session: ``items`` are item indices in screen order A-D."""

    number: int  # 1-based, over scored trials and attention checks
    items: tuple[int, ...]
    check: str  # the instructed position of an attention check; "" on a scored trial
    chosen: int = -1  # the slot the participant chose, 0..3 (-1 before the choice)


def web_session(config: Mapping[str, Any], *, seed: int, choose: Callable[[Screen], int]) -> list[Screen]:
    """The screens ``survey.js`` shows for ``config`` (:func:`web_config`) and session ``seed``.

    ``choose(screen)`` answers each screen with a slot 0..3. The draws, in the page's
    order: the balanced design first shuffles the kit's trials; then per screen, an
    attention check draws its position (``below(4)``) and 4 items of all
    (``draw``), a scored trial takes the next balanced trial or
    :func:`~vaserender.survey.design.adaptive_choose`; then the 4 are shuffled into
    screen order. Only scored trials change points and tests.
    """
    random = SessionRandom(seed)
    n = len(config["items"])
    points, tests = np.zeros(n), np.zeros(n)
    balanced = random.shuffle(config["balanced"]) if config["design"] == "balanced" else []
    checks = set(config["attention"])
    screens, scored = [], 0
    for number in range(1, config["trials"] + len(checks) + 1):
        if number in checks:
            check = POSITIONS[random.below(len(POSITIONS))]
            items = random.draw(range(n), TRIAL_SIZE)
        elif config["design"] == "balanced":
            check, items = "", [config["index"][i] for i in balanced[scored % len(balanced)]]
        else:
            check, items = "", adaptive_choose(points=points, tests=tests, random=random).tolist()
        screen = Screen(number=number, items=tuple(int(i) for i in random.shuffle(items)), check=check)
        slot = int(choose(screen))
        if not 0 <= slot < TRIAL_SIZE:
            raise ValueError(f"screen {number}: a choice is a slot 0..{TRIAL_SIZE - 1}, got {slot}")
        if not check:
            record_choice(points, tests, np.array(screen.items), screen.items[slot])
            scored += 1
        screens.append(Screen(number=number, items=screen.items, check=check, chosen=slot))
    return screens
