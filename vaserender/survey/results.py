"""From response files to a results folder, and from a results folder to weights.

Layout of a results folder (``survey ingest``)::

    results.json   kit id, files read (with SHA-256), parameters, counts, warnings, software
    items.jsonl    per item: ids, shown, wins, points, SPEC §8 score, Plackett–Luce strength
                   and standard error, raw and standardised measures
    items.csv      the same without the measures, for a spreadsheet
    choices.jsonl  every scored trial: participant, trial, the 4 ids, chosen slot, time
    strengths.png  strengths with 95 % intervals
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vaserender import io
from vaserender.errors import InputError
from vaserender.core.scores import PRESETS
from vaserender.survey.fit import WeightFit, logit_weights, plackett_luce, spearman_weights
from vaserender.survey.ingest import read_kit, read_responses, screen_attention
from vaserender.survey.protocol import tally


def ingest(paths: Sequence[Path], *, kit_dir: Path, out: Path, max_failed: int = 0, alpha: float = 0.01) -> dict[str, Any]:
    """Validate responses against the kit, score them, write ``out`` atomically; return the record."""
    start = time.perf_counter()
    kit = read_kit(kit_dir)
    responses = read_responses(paths, kit=kit)
    kept, stats = screen_attention(responses, max_failed=max_failed)
    items = kit["items"]
    index = {it["image_id"]: i for i, it in enumerate(items)}
    trials = np.array([[index[i] for i in c.items] for c in kept])
    chosen = np.array([c.chosen for c in kept])
    counts = tally(trials=trials, chosen=chosen, n_items=len(items))
    strength, se = plackett_luce(trials=trials, chosen=chosen, n_items=len(items), alpha=alpha)
    never = [it["image_id"] for k, it in enumerate(items) if counts["shown"][k] == 0]
    if never:
        responses.warnings.append(f"{len(never)} items were never shown in a scored trial; their score is 0 and "
                                  f"their strength is the prior's (e.g. {never[0]})")
    rows = []
    for k, it in enumerate(items):
        rows.append({
            "image_id": it["image_id"], "vase_id": it["vase_id"], "orientation": it["orientation"], "source": it["source"],
            "shown": int(counts["shown"][k]), "wins": int(counts["wins"][k]), "points": float(counts["points"][k]),
            "score": float(counts["score"][k]), "strength": float(strength[k]), "strength_se": float(se[k]),
            "measures": it["measures"], "standardised": it["standardised"],
        })
    record = {
        "format": "vaserender-survey-results", "kit_id": kit["kit_id"], "kit": str(kit_dir), "files": responses.files,
        "parameters": {"max_failed": max_failed, "plackett_luce_alpha": alpha},
        "counts": stats | {"items": len(items), "items_never_shown": len(never)},
        "warnings": responses.warnings, "software": _software(),
        "seconds": round(time.perf_counter() - start, 3),
    }
    from vaserender.plots.survey import strengths_plot

    with io.atomic_dir(out) as tmp:
        io.write_json(tmp / "results.json", record)
        io.write_records(tmp / "items.jsonl", rows)
        io.write_records(tmp / "choices.jsonl", [
            {"participant": c.participant, "trial": c.trial, "items": list(c.items), "chosen": c.chosen,
             "chosen_id": c.items[c.chosen], "response_ms": c.response_ms, "design_education": c.design_education,
             "source": c.source} for c in kept])
        flat = ["image_id", "vase_id", "orientation", "source", "shown", "wins", "points", "score", "strength", "strength_se"]
        with open(tmp / "items.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(flat)
            for r in rows:
                w.writerow([r[c] for c in flat])
        strengths_plot(rows, tmp / "strengths.png")
    return record


def measure_names(spec: str) -> tuple[str, ...]:
    """A measure set: ``final`` or ``first`` (the measures of that weight table, M1..M9) or ``a,b,...``."""
    from vaserender.core.measures import MEASURE_NAMES

    if spec in PRESETS:
        return tuple(PRESETS[spec].values)
    names = tuple(s.strip() for s in spec.split(",") if s.strip())
    unknown = [n for n in names if n not in MEASURE_NAMES]
    if unknown or not names:
        raise InputError(f"unknown measures {', '.join(unknown) or spec!r}: use final, first or names from {', '.join(MEASURE_NAMES)}")
    return names


def read_results(folder: Path) -> tuple[dict[str, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    record = io.read_json(Path(folder) / "results.json")
    if not isinstance(record, dict) or record.get("format") != "vaserender-survey-results":
        raise InputError("not a vaserender survey results file (make one with `vaserender survey ingest`)",
                         file=Path(folder) / "results.json")
    items = io.read_records(Path(folder) / "items.jsonl")
    choices = io.read_records(Path(folder) / "choices.jsonl")
    return record, items, choices


def fit_weights(folder: Path, *, method: str, measures: str = "final", engine: str = "newton") -> tuple[WeightFit, dict[str, Any]]:
    """Fit weights from a results folder; returns the fit and the JSON document to write."""
    record, items, choices = read_results(folder)
    names = measure_names(measures)
    if method == "spearman" and len(names) != 9:
        raise InputError(f"the Spearman method needs the 9 measures M1..M9 (--measures final or first), got {len(names)}: "
                         f"{', '.join(names)}")
    by_id = {it["image_id"]: it for it in items}
    for it in items:
        missing = [n for n in names if n not in it.get("standardised", {})]
        if missing:
            raise InputError(f"lacks standardised measures {', '.join(missing)}", file=Path(folder) / "items.jsonl",
                             line=it.get("__line__"), field="standardised")
    if method == "spearman":
        vases: dict[str, dict[str, Any]] = {}
        for it in items:
            v = vases.setdefault(it["vase_id"], {})
            v[it["orientation"]] = it
        ups = [v for v in vases.values() if "upright" in v]
        if len(ups) < len(vases):
            raise InputError(f"{len(vases) - len(ups)} vases have no upright item; the Spearman method needs both views' scores")
        x = np.array([[v["upright"]["standardised"][n] for n in names] for v in ups])
        s_up = np.array([v["upright"]["score"] if v["upright"]["shown"] else np.nan for v in ups])
        s_inv = np.array([v["inverted"]["score"] if "inverted" in v and v["inverted"]["shown"] else np.nan for v in ups])
        fit = spearman_weights(names=names, upright=x, score_upright=s_up, score_inverted=s_inv)
    elif method == "logit":
        for c in choices:
            unknown = [i for i in c["items"] if i not in by_id]
            if unknown:
                raise InputError(f"names an unknown item {unknown[0]!r}", file=Path(folder) / "choices.jsonl",
                                 line=c["__line__"], field="items")
        feats = np.array([[[by_id[i]["standardised"][n] for n in names] for i in c["items"]] for c in choices])
        chosen = np.array([c["chosen"] for c in choices])
        fit = logit_weights(names=names, features=feats, chosen=chosen, engine=engine)
    else:
        raise InputError(f"unknown method {method!r}: use spearman or logit")
    doc = {
        "weights": dict(fit.weights),
        "method": fit.method,
        "scale": "Spearman correlation" if method == "spearman" else "log-odds of being chosen per standard deviation",
        "standard_errors": {k: v.get("se") for k, v in fit.details.items()} if method == "logit" else None,
        "details": fit.details, "summary": fit.summary, "notes": list(fit.notes),
        "parameters": {"method": method, "measures": list(names), "engine": engine if method == "logit" else None},
        "source": {"results": str(folder), "kit_id": record.get("kit_id"), "scored_trials": record.get("counts", {}).get("scored_trials")},
        "software": _software(),
    }
    return fit, doc


def _software() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = io.software_versions()
    for name in ("choix", "statsmodels", "pandas"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out
