"""The static web survey: index.html, survey.js, style.css, config.js and images/.

No server and no network: settings and items are a script (``config.js``), so the
page works from ``file://`` as well as from any static host. The texts (consent,
background question, instructions, thanks) are inlined from a template file.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Mapping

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
