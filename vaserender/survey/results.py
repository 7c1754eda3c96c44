"""From response files to a results folder, and from a results folder to weights.

Layout of a results folder (``survey ingest``)::

    results.json   kit id, measure version, files read (with SHA-256), parameters, counts,
                   warnings, software
    items.jsonl    per item: ids, shown, wins, points, SPEC §8 score, Plackett–Luce strength
                   and standard error, raw and standardised measures
    items.csv      the same without the measures, for a spreadsheet
    choices.jsonl  every scored trial: participant, trial, the 4 ids, chosen slot, time,
                   study and session ids (recruitment-platform URL parameters)
    strengths.png  strengths with 95 % intervals

``weights fit`` reads one or more results folders (their choices are pooled); it
refuses folders of different measure versions (a results folder without one, made
before the version was recorded, is version 1).
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vaserender import io
from vaserender.core.measures import MEASURE_VERSION
from vaserender.core.scores import PRESETS
from vaserender.errors import InputError
from vaserender.survey.fit import WeightFit, logit_weights, measure_groups, plackett_luce, spearman_weights
from vaserender.survey.ingest import read_kit, read_responses, screen_attention
from vaserender.survey.protocol import tally


def ingest(paths: Sequence[Path], *, kit_dir: Path, out: Path, max_failed: int = 0, alpha: float = 0.01) -> dict[str, Any]:
    """Validate responses against the kit, score them, write ``out`` atomically; return the record."""
    start = time.perf_counter()
    kit = read_kit(kit_dir)
    measure_version = int(kit.get("measure_version", 1))
    responses = read_responses(paths, kit=kit)
    if measure_version != MEASURE_VERSION:
        responses.warnings.append(f"the kit's measures are of measure version {measure_version}, this vaserender's are "
                                  f"version {MEASURE_VERSION}: weights fitted from these results are for version "
                                  f"{measure_version}")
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
        "format": "vaserender-survey-results", "kit_id": kit["kit_id"], "kit": str(kit_dir),
        "measure_version": measure_version, "files": responses.files,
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
             "study": c.study, "session": c.session, "source": c.source} for c in kept])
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
    """``results.json``, ``items.jsonl`` and ``choices.jsonl`` of a results folder, checked."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("no such results folder (make one with `vaserender survey ingest`)", file=folder)
    record = io.read_json(folder / "results.json")
    if not isinstance(record, dict) or record.get("format") != "vaserender-survey-results":
        raise InputError("not a vaserender survey results file (make one with `vaserender survey ingest`)",
                         file=folder / "results.json")
    version = record.get("measure_version", 1)
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise InputError(f"must be a positive integer, got {version!r}", file=folder / "results.json", field="measure_version")
    items = io.read_records(folder / "items.jsonl")
    for it in items:
        problem = _item_problem(it)
        if problem:
            raise InputError(problem[1], file=folder / "items.jsonl", line=it["__line__"], field=problem[0])
    ids = {it["image_id"] for it in items}
    choices = io.read_records(folder / "choices.jsonl")
    for c in choices:
        where = {"file": folder / "choices.jsonl", "line": c["__line__"]}
        if not isinstance(c.get("items"), list) or not all(isinstance(i, str) for i in c["items"]) or len(c["items"]) < 2:
            raise InputError("must be a list of at least 2 image ids", field="items", **where)
        unknown = [i for i in c["items"] if i not in ids]
        if unknown:
            raise InputError(f"names an unknown item {unknown[0]!r} (not in items.jsonl)", field="items", **where)
        chosen = c.get("chosen")
        if not isinstance(chosen, int) or isinstance(chosen, bool) or not 0 <= chosen < len(c["items"]):
            raise InputError(f"must be a slot 0..{len(c['items']) - 1}, got {chosen!r}", field="chosen", **where)
    return record, items, choices


def _item_problem(it: Mapping[str, Any]) -> tuple[str, str] | None:
    """``(field, problem)`` of an invalid row of items.jsonl, or None."""
    for name in ("image_id", "vase_id", "orientation"):
        if not isinstance(it.get(name), str) or not it[name]:
            return name, "must be a non-empty string"
    for name in ("shown", "score", "strength"):
        value = it.get(name)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
            return name, f"must be a finite number, got {value!r}"
    std = it.get("standardised")
    if not isinstance(std, dict):
        return "standardised", "must be an object of measure -> value"
    for name, value in std.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
            return "standardised", f"{name} must be a finite number, got {value!r}"
    return None


@dataclass(frozen=True, kw_only=True)
class Panel:
    """One measure's partial effect, drawn by :func:`~vaserender.plots.survey.partial_effects_plot`.

    The line through the origin has slope ``slope``, the fitted joint weight (logit)
    or the rank correlation (Spearman); the points are what that slope is fitted to.
    """

    name: str
    x: np.ndarray  # (n,) the measure (logit: standardised; Spearman: standardised rank)
    y: np.ndarray  # (n,) the partial response (see partial_effects)
    sources: tuple[str, ...]  # (n,) the item kind of each point, for its colour
    slope: float
    weight: float
    label: str  # "w = 0.31 ± 0.08" or "rho = 0.22, p = 0.31: weight 0"


def fit_weights(folders: Sequence[Path], *, method: str, measures: str = "final",
                engine: str = "newton") -> tuple[WeightFit, dict[str, Any], list[Panel]]:
    """Fit weights from results folders; returns the fit, the JSON document to write, and the plot panels."""
    folders = [Path(f) for f in folders]
    names = measure_names(measures)
    if method not in ("spearman", "logit"):
        raise InputError(f"unknown method {method!r}: use spearman or logit")
    if method == "spearman" and len(names) != 9:
        raise InputError(f"the Spearman method needs the 9 measures M1..M9 (--measures final or first), got {len(names)}: "
                         f"{', '.join(names)}")
    if method == "spearman" and len(folders) != 1:
        raise InputError("the Spearman method uses one results folder's scores: ingest the answer files together")
    loaded = [(f, *read_results(f)) for f in folders]
    versions = {f: int(record.get("measure_version", 1)) for f, record, _, _ in loaded}
    if len(set(versions.values())) > 1:
        listing = "; ".join(f"{f}: version {v}" for f, v in versions.items())
        raise InputError(f"cannot combine results of different measure versions ({listing}): measures of one "
                         f"version are not comparable with another's")
    by_id: dict[str, dict[str, Any]] = {}
    for f, _, items, _ in loaded:
        for it in items:
            missing = [n for n in names if n not in it["standardised"]]
            if missing:
                raise InputError(f"lacks standardised measures {', '.join(missing)}", file=f / "items.jsonl",
                                 line=it.get("__line__"), field="standardised")
            other = by_id.setdefault(it["image_id"], it)
            if any(other["standardised"][n] != it["standardised"][n] for n in names):
                raise InputError(f"item {it['image_id']!r} has other measures than in an earlier results folder",
                                 file=f / "items.jsonl", line=it.get("__line__"), field="standardised")
    if method == "spearman":
        fit, panels = _spearman(loaded[0][2], names)
    else:
        choices = [c for _, _, _, cs in loaded for c in cs]
        if not choices:
            raise InputError("the results folders hold no scored choices", file=folders[0] / "choices.jsonl")
        sizes = {len(c["items"]) for c in choices}
        if len(sizes) > 1:
            raise InputError(f"choices of different sizes ({sorted(sizes)} items) cannot be fitted together")
        feats = np.array([[[by_id[i]["standardised"][n] for n in names] for i in c["items"]] for c in choices])
        chosen = np.array([c["chosen"] for c in choices])
        fit = logit_weights(names=names, features=feats, chosen=chosen, engine=engine)
        panels = _logit_panels(list(by_id.values()), names, fit)
    version = versions[folders[0]]
    doc = {
        "weights": dict(fit.weights),
        "method": fit.method,
        "measure_version": version,
        "scale": "Spearman correlation" if method == "spearman" else "log-odds of being chosen per standard deviation",
        "standard_errors": {k: v.get("se") for k, v in fit.details.items()} if method == "logit" else None,
        "details": fit.details, "summary": fit.summary, "notes": list(fit.notes),
        "parameters": {"method": method, "measures": list(names), "engine": engine if method == "logit" else None},
        "source": {"results": [str(f) for f in folders], "kit_id": sorted({r.get("kit_id") for _, r, _, _ in loaded}),
                   "scored_trials": sum(int(r.get("counts", {}).get("scored_trials") or 0) for _, r, _, _ in loaded)},
        "software": _software(),
    }
    return fit, doc, panels


def _spearman(items: list[dict[str, Any]], names: tuple[str, ...]) -> tuple[WeightFit, list[Panel]]:
    vases: dict[str, dict[str, Any]] = {}
    for it in items:
        vases.setdefault(it["vase_id"], {})[it["orientation"]] = it
    ups = [v for v in vases.values() if "upright" in v]
    if len(ups) < len(vases):
        raise InputError(f"{len(vases) - len(ups)} vases have no upright item; the Spearman method needs both views' scores")
    x = np.array([[v["upright"]["standardised"][n] for n in names] for v in ups])
    s_up = np.array([v["upright"]["score"] if v["upright"]["shown"] else np.nan for v in ups])
    s_inv = np.array([v["inverted"]["score"] if "inverted" in v and v["inverted"]["shown"] else np.nan for v in ups])
    fit = spearman_weights(names=names, upright=x, score_upright=s_up, score_inverted=s_inv)
    _, _, orient = measure_groups(names)
    sources = [v["upright"].get("source", "") for v in ups]
    panels = []
    for j, name in enumerate(names):
        target = s_up - s_inv if name in orient else np.fmax(s_up, s_inv)
        ok = np.isfinite(target)
        d = fit.details[name]
        rho = d.get("correlation")
        label = ("constant or too few vases: weight 0" if rho is None else
                 f"rho = {rho:.2f}, p = {d['p_value']:.2g}" + ("" if d.get("kept") else ": weight 0"))
        panels.append(Panel(name=name, x=_rank_z(x[ok, j]), y=_rank_z(target[ok]),
                            sources=tuple(s for s, k in zip(sources, ok) if k), slope=float(rho or 0.0),
                            weight=float(fit.weights[name]), label=label))
    return fit, panels


def _rank_z(values: np.ndarray) -> np.ndarray:
    """Average ranks, standardised to mean 0 and standard deviation 1 (0 where constant)."""
    from scipy.stats import rankdata

    r = rankdata(values) if values.size else values
    sd = r.std() if r.size else 0.0
    return (r - r.mean()) / sd if sd > 0 else np.zeros_like(r, dtype=float)


def _logit_panels(items: list[dict[str, Any]], names: tuple[str, ...], fit: WeightFit) -> list[Panel]:
    """Partial residuals: strength minus the fitted effect of the other measures (and the mean),
    against the measure; the fitted joint weight is their slope through the origin."""
    shown = [it for it in items if it["shown"]]
    m = np.array([[it["standardised"][n] for n in names] for it in shown]).reshape(len(shown), len(names))
    w = np.array([fit.weights[n] for n in names])
    strength = np.array([it["strength"] for it in shown])
    fitted = m @ w
    offset = float(np.mean(strength - fitted)) if shown else 0.0
    panels = []
    for j, name in enumerate(names):
        partial = strength - offset - (fitted - w[j] * m[:, j])
        d = fit.details[name]
        label = f"w = {w[j]:.2f}" + (f" ± {d['se']:.2f}" if d.get("se") is not None else "") + (
            f", p = {d['p_value']:.2g}" if d.get("p_value") is not None else "")
        panels.append(Panel(name=name, x=m[:, j], y=partial, sources=tuple(it.get("source", "") for it in shown),
                            slope=float(w[j]), weight=float(w[j]), label=label))
    return panels


def _software() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = io.software_versions()
    for name in ("choix", "statsmodels", "pandas"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out
