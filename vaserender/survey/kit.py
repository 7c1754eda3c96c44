"""Survey kits: the items of a dataset, a balanced trial design, and the kit folder.

Layout of a kit folder::

    kit.json      kit id, seed, parameters, software versions, dataset, measure
                  version, items (ids, files, raw and standardised measures), the
                  balanced trials, the recovery plan and the kit's warnings
    key.csv       trial, position, image_id, attention: what the paper trials show
    print/        survey.pdf (instructions, numbered trials, answer sheet) and
                  answers_template.csv (the sheet to type paper answers into)
    web/          the static web survey (open web/index.html, or copy web/ to a host)

The kit id is a digest of what the kit shows (dataset, items with their measures,
trials, the session rules): :func:`read_kit` recomputes it, so a ``kit.json`` edited
after the fact is recognised. Kits of format version 1 used a digest of the ids only.
"""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from vaserender import io
from vaserender.core.measures import MEASURE_VERSION
from vaserender.errors import InputError, StudioError
from vaserender.render.studio import survey_grade
from vaserender.survey import POSITIONS, TRIAL_SIZE
from vaserender.survey.design import balanced_design
from vaserender.survey.kit_print import write_print_kit
from vaserender.survey.kit_web import write_web_kit
from vaserender.survey.protocol import RecoveryPlan, trials_needed
from vaserender.survey.texts import fill, load_texts

#: Format version of kit.json (1: before the measure version and the content digest).
KIT_VERSION = 2
#: The duration the consent text states: seconds a screen, plus a minute for the rest.
SECONDS_PER_SCREEN = 6
VIEWS = ("any", "one")


@dataclass(frozen=True, kw_only=True)
class KitParams:
    """What a kit is made of; ``trials`` None means one trial per item (each shown 4 times).

    ``views_per_screen``: ``any`` (SPEC §8: both views of a vase are separate items and
    may share a screen) or ``one`` (at most one view of each vase on a screen).
    ``min_rt_ms``: the web page ignores answers given sooner after the screen is shown.
    ``redirect``: a URL the web page sends the participant to at the end (a recruitment
    platform's completion link). ``results_url``: an endpoint the page POSTs the answers
    to as JSON at the end. ``recovery``, ``recovery_share``: the design target the kit
    reports the session length for (Spearman >= ``recovery`` in ``recovery_share`` of
    simulated sessions; ``recovery`` 0: no report).
    """

    seed: int = 0
    trials: int | None = None
    attention: int = 2
    print_kit: bool = True
    web_kit: bool = True
    web_design: str = "adaptive"
    split: str | None = None
    views_per_screen: str = "any"
    min_rt_ms: int = 300
    redirect: str | None = None
    results_url: str | None = None
    recovery: float = 0.8
    recovery_share: float = 0.95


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
            "measure_version": int(row.get("measure_version") or 0),
        })
    if len(items) < 4:
        raise InputError(f"{dataset}: a survey needs at least 4 images{f' in split {split!r}' if split else ''}, found {len(items)}")
    return items


def dataset_measure_version(dataset: Path, items: list[dict[str, Any]]) -> int:
    """The measure version of a dataset's items: their ``measure_version`` column, else the
    job record's ``measure_version``, else 1 (datasets made before the version was recorded)."""
    versions = {it.pop("measure_version") for it in items} - {0}
    if len(versions) > 1:
        raise InputError(f"{dataset}: its images were measured with different measure versions ({sorted(versions)})")
    if versions:
        return versions.pop()
    return int(_dataset_job(dataset).get("measure_version", 1))


def kit_digest(kit: Mapping[str, Any]) -> str:
    """The kit id: 12 hex digits of SHA-256 over what the kit shows (see the module docstring)."""
    if kit.get("version", 1) == 1:
        content = {"dataset": kit["dataset"].get("job_hash"), "ids": [it["image_id"] for it in kit["items"]],
                   "trials": kit["trials"], "web_design": kit["parameters"]["web_design"]}
    else:
        p = kit["parameters"]
        content = {"dataset": kit["dataset"].get("job_hash"), "items": kit["items"], "trials": kit["trials"],
                   "measure_version": kit["measure_version"],
                   "session": {k: p[k] for k in ("web_design", "views_per_screen", "trials", "attention")}}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:12]


def vase_groups(items: list[Mapping[str, Any]]) -> np.ndarray:
    """``(n_items,)`` int: the index of each item's vase (both views of a vase share one)."""
    order: dict[str, int] = {}
    return np.array([order.setdefault(it["vase_id"], len(order)) for it in items], dtype=np.int64)


def attention_slots(*, n_trials: int, n_checks: int, rng: np.random.Generator) -> dict[int, str]:
    """Trial numbers (1-based, over trials + checks) of the attention checks -> instructed position."""
    total = n_trials + n_checks
    if n_checks == 0:
        return {}
    # spread evenly, never first
    spots = np.linspace(0, total, n_checks + 2)[1:-1]
    numbers = sorted({int(np.clip(round(s), 2, total)) for s in spots})
    return {n: POSITIONS[int(rng.integers(len(POSITIONS)))] for n in numbers}


def coverage_warnings(*, n_items: int, n_trials: int, shown: int, params: KitParams) -> list[str]:
    """Warnings when a design leaves items unshown: ``shown`` items appear in the balanced trials."""
    warnings = []
    enough = -(-n_items // TRIAL_SIZE)
    if shown < n_items and (params.print_kit or params.web_design == "balanced"):
        warnings.append(f"{n_items - shown} of {n_items} items appear in no trial of the "
                        f"{'booklet and ' if params.print_kit else ''}balanced design ({n_trials} trials of "
                        f"{TRIAL_SIZE}): use --trials {enough} or more to show every item")
    if params.web_kit and params.web_design == "adaptive" and TRIAL_SIZE * n_trials < n_items:
        warnings.append(f"a web session of {n_trials} trials shows at most {TRIAL_SIZE * n_trials} of the "
                        f"{n_items} items: use --trials {enough} or more to show every item to every participant")
    return warnings


def recovery_plan(items: list[Mapping[str, Any]], *, params: KitParams) -> RecoveryPlan | None:
    """The session length :func:`~vaserender.survey.protocol.trials_needed` gives for the kit's
    items (a truth drawn from N(0, 1) with the kit seed; the original's noiseless participant)."""
    if params.recovery <= 0:
        return None
    truth = np.random.default_rng(params.seed).standard_normal(len(items))
    groups = vase_groups(items) if params.views_per_screen == "one" else None
    return trials_needed(truth, spearman=params.recovery, share=params.recovery_share, seed=params.seed, groups=groups)


def rendering_grade(job: Mapping[str, Any]) -> str | None:
    """A warning when the dataset's images were rendered below survey grade (by its quality
    preset as defined now, at its size), else None."""
    spec = job.get("spec") or {}
    quality, size = spec.get("quality", "standard"), int(spec.get("size", 512))
    try:
        fit, reason = survey_grade(quality, size)
    except StudioError as err:
        return f"cannot tell whether the dataset's pictures are survey grade ({err})"
    return None if fit else f"the dataset's pictures are below survey grade: {reason}"


def make_kit(dataset: Path, out: Path, *, params: KitParams, texts: Path | None = None) -> dict[str, Any]:
    """Write the kit folder ``out`` (atomically) and return its record."""
    if params.web_design not in ("adaptive", "balanced"):
        raise InputError(f"unknown web design {params.web_design!r}: use adaptive or balanced")
    if params.views_per_screen not in VIEWS:
        raise InputError(f"unknown views per screen {params.views_per_screen!r}: use {' or '.join(VIEWS)}")
    templates = load_texts(texts)
    items = dataset_items(dataset, split=params.split)
    measure_version = dataset_measure_version(dataset, items)
    groups = vase_groups(items) if params.views_per_screen == "one" else None
    if groups is not None and len(set(groups.tolist())) < TRIAL_SIZE:
        raise InputError(f"--views-per-screen one needs at least {TRIAL_SIZE} vases, the dataset has {len(set(groups.tolist()))}")
    n_trials = params.trials or len(items)
    rng = np.random.default_rng(params.seed)
    design = balanced_design(n_items=len(items), n_trials=n_trials, rng=rng, groups=groups)
    checks = attention_slots(n_trials=n_trials, n_checks=params.attention, rng=rng)
    ids = [it["image_id"] for it in items]
    trials, scored = [], iter(design)
    for number in range(1, n_trials + len(checks) + 1):
        if number in checks:
            if groups is None:
                shown = rng.choice(len(items), size=len(POSITIONS), replace=False)
            else:  # the first item of each of 4 vases in a random order
                order = rng.permutation(len(items))
                shown = [int(i) for k, i in enumerate(order) if groups[i] not in groups[order[:k]]][:len(POSITIONS)]
            trials.append({"trial": number, "items": [ids[i] for i in shown], "attention": checks[number]})
        else:
            trials.append({"trial": number, "items": [ids[i] for i in next(scored)], "attention": None})
    warnings = coverage_warnings(n_items=len(items), n_trials=n_trials, shown=len(np.unique(design)), params=params)
    if measure_version != MEASURE_VERSION:
        warnings.append(f"the dataset's measures are of measure version {measure_version}, this vaserender's are "
                        f"version {MEASURE_VERSION}: weights fitted from this kit's answers are for version {measure_version}")
    plan = recovery_plan(items, params=params)
    if plan is not None and (plan.trials is None or plan.trials > n_trials):
        needed = f"{plan.trials}" if plan.trials is not None else f"more than {5000}"
        warnings.append(f"a session of {n_trials} trials is short of the {needed} that simulated sessions need for "
                        f"Spearman >= {plan.spearman:g} in {plan.share:.0%} of runs")
    job = _dataset_job(dataset)
    if (grade := rendering_grade(job)) is not None:
        warnings.append(grade)
    kit = {
        "format": "vaserender-survey-kit", "version": KIT_VERSION, "kit_id": "", "seed": params.seed,
        "parameters": asdict(params) | {"trials": n_trials}, "software": io.software_versions(),
        "dataset": {"path": str(dataset), "job_hash": job.get("spec_hash")}, "measure_version": measure_version,
        "items": items, "trials": trials, "plan": None if plan is None else asdict(plan), "warnings": warnings,
    }
    kit["kit_id"] = kit_digest(kit)
    screens = len(trials)
    minutes = max(1, -(-(screens * SECONDS_PER_SCREEN) // 60) + 1)
    words = fill(templates, {"minutes": str(minutes), "screens": str(screens), "trials": str(screens)})
    words = fill(words, {"duration": words["text-duration"],
                         "saving": words["text-saving-send" if params.results_url else "text-saving-download"]})
    with io.atomic_dir(out) as tmp:
        io.write_json(tmp / "kit.json", kit)
        with open(tmp / "key.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["trial", "position", "image_id", "attention"])
            for t in trials:
                for p, item in zip(POSITIONS, t["items"]):
                    w.writerow([t["trial"], p, item, t["attention"] or ""])
        if params.print_kit:
            write_print_kit(tmp / "print", kit=kit, dataset=Path(dataset), texts=words)
        if params.web_kit:
            write_web_kit(tmp / "web", kit=kit, dataset=Path(dataset), texts=words)
    return kit


def _dataset_job(dataset: Path) -> dict[str, Any]:
    path = Path(dataset) / "job.json"
    return io.read_json(path) if path.is_file() else {}
