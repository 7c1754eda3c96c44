"""Survey kits: the items of a dataset, a balanced trial design, and the kit folder.

Layout of a kit folder::

    kit.json      kit id, seed, parameters, software versions, dataset, items (ids,
                  files, raw and standardised measures) and the balanced trials
    key.csv       trial, position, image_id, attention: what the paper trials show
    print/        survey.pdf (instructions, numbered trials, answer sheet) and
                  answers_template.csv (the sheet to type paper answers into)
    web/          the static web survey (open web/index.html, or copy web/ to a host)
"""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vaserender import io
from vaserender.errors import InputError
from vaserender.resources import web_asset
from vaserender.survey import POSITIONS
from vaserender.survey.design import balanced_design


@dataclass(frozen=True, kw_only=True)
class KitParams:
    """What a kit is made of; ``trials`` None means one trial per item (each shown 4 times)."""

    seed: int = 0
    trials: int | None = None
    attention: int = 2
    print_kit: bool = True
    web_kit: bool = True
    web_design: str = "adaptive"
    split: str | None = None
    title: str = "Which vase do you like best?"


def dataset_items(dataset: Path, *, split: str | None) -> list[dict[str, Any]]:
    """The images of a dataset as survey items (one per view), in table order."""
    rows = io.read_records(Path(dataset) / "images.parquet")
    items = []
    for row in rows:
        if split and row.get("split") != split:
            continue
        file = Path(dataset) / row["file_name"]
        if not file.is_file():
            raise InputError(f"{dataset / 'images.parquet'}: image {row['file_name']!r} of {row['image_id']!r} is missing")
        items.append({
            "image_id": row["image_id"], "vase_id": row["vase_id"], "orientation": row["orientation"],
            "source": row.get("source", ""), "file_name": row["file_name"],
            "measures": dict(row["measures"]), "standardised": dict(row["standardised"]),
            "style_score": row.get("style_score"), "orientation_score": row.get("orientation_score"),
        })
    if len(items) < 4:
        raise InputError(f"{dataset}: a survey needs at least 4 images{f' in split {split!r}' if split else ''}, found {len(items)}")
    return items


def attention_slots(*, n_trials: int, n_checks: int, rng: np.random.Generator) -> dict[int, str]:
    """Trial numbers (1-based, over trials + checks) of the attention checks -> instructed position."""
    total = n_trials + n_checks
    if n_checks == 0:
        return {}
    # spread evenly, never first
    spots = np.linspace(0, total, n_checks + 2)[1:-1]
    numbers = sorted({int(np.clip(round(s), 2, total)) for s in spots})
    return {n: POSITIONS[int(rng.integers(len(POSITIONS)))] for n in numbers}


def make_kit(dataset: Path, out: Path, *, params: KitParams, texts: Path | None = None) -> dict[str, Any]:
    """Write the kit folder ``out`` (atomically) and return its record."""
    if params.web_design not in ("adaptive", "balanced"):
        raise InputError(f"unknown web design {params.web_design!r}: use adaptive or balanced")
    items = dataset_items(dataset, split=params.split)
    n_trials = params.trials or len(items)
    rng = np.random.default_rng(params.seed)
    design = balanced_design(n_items=len(items), n_trials=n_trials, rng=rng)
    checks = attention_slots(n_trials=n_trials, n_checks=params.attention, rng=rng)
    ids = [it["image_id"] for it in items]
    trials, scored = [], iter(design)
    for number in range(1, n_trials + len(checks) + 1):
        if number in checks:
            shown = rng.choice(len(items), size=len(POSITIONS), replace=False)
            trials.append({"trial": number, "items": [ids[i] for i in shown], "attention": checks[number]})
        else:
            trials.append({"trial": number, "items": [ids[i] for i in next(scored)], "attention": None})
    job = _dataset_job(dataset)
    parameters = asdict(params) | {"trials": n_trials}
    kit_id = hashlib.sha256(json.dumps({"dataset": job.get("spec_hash"), "ids": ids, "trials": trials, "web_design": params.web_design},
                                       sort_keys=True).encode()).hexdigest()[:12]
    kit = {
        "format": "vaserender-survey-kit", "version": 1, "kit_id": kit_id, "seed": params.seed,
        "parameters": parameters, "software": io.software_versions(),
        "dataset": {"path": str(dataset), "job_hash": job.get("spec_hash")},
        "items": items, "trials": trials,
    }
    text_html = (texts or web_asset("texts.html")).read_text(encoding="utf-8") if (
        texts is None or Path(texts).is_file()) else _missing(texts)
    with io.atomic_dir(out) as tmp:
        io.write_json(tmp / "kit.json", kit)
        with open(tmp / "key.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["trial", "position", "image_id", "attention"])
            for t in trials:
                for p, item in zip(POSITIONS, t["items"]):
                    w.writerow([t["trial"], p, item, t["attention"] or ""])
        if params.print_kit:
            from vaserender.survey.kit_print import write_print_kit

            write_print_kit(tmp / "print", kit=kit, dataset=Path(dataset), texts=text_html)
        if params.web_kit:
            from vaserender.survey.kit_web import write_web_kit

            write_web_kit(tmp / "web", kit=kit, dataset=Path(dataset), texts=text_html)
    return kit


def _missing(path: Path) -> str:
    raise InputError(f"{path}: no such texts file")


def _dataset_job(dataset: Path) -> dict[str, Any]:
    path = Path(dataset) / "job.json"
    return io.read_json(path) if path.is_file() else {}
