"""Shared fixtures of the survey tests: a tiny silhouette dataset, a kit, simulated answers."""

import csv
from pathlib import Path

import numpy as np

from vaserender.survey import POSITIONS

WEB_HEADER = ["participant", "kit_id", "session_seed", "design", "design_education", "trial", "item_A", "item_B",
              "item_C", "item_D", "chosen_position", "chosen_id", "response_ms", "attention_check", "attention_passed"]


def run(*args, ok=True):
    """``vaserender ARGS`` through click's runner; asserts exit 0 unless ``ok`` is False."""
    from click.testing import CliRunner

    from vaserender.cli import main

    result = CliRunner().invoke(main, [str(a) for a in args])
    if ok:
        assert result.exit_code == 0, result.output
    return result


def build_dataset(tmp: Path, *, count: int = 12, seed: int = 1) -> Path:
    from vaserender.data.build import build, load_spec

    spec = load_spec(None, {"seed": seed, "quality": "draft", "size": 32, "sources": [{"kind": "random", "count": count}]}, base=tmp)
    build(spec, tmp / "ds", base=tmp, renderer="farm_doubles:silhouette_renderer", progress=False)
    return tmp / "ds"


def web_rows(kit: dict, *, participant: str, utility: dict, rng: np.random.Generator, fail_checks: bool = False,
             trials: int | None = None, temperature: float = 1.0) -> list[list]:
    """Answers of a simulated web participant: each trial 4 random items, choice by logit on ``utility``."""
    ids = [it["image_id"] for it in kit["items"]]
    rows = []
    n = trials or kit["parameters"]["trials"]
    checks = {t["trial"]: t["attention"] for t in kit["trials"] if t["attention"]}
    for number in range(1, n + len(checks) + 1):
        shown = [ids[i] for i in rng.choice(len(ids), size=4, replace=False)]
        check = checks.get(number, "")
        if check:
            slot = (POSITIONS.index(check) + (1 if fail_checks else 0)) % 4
        else:
            u = np.array([utility[i] for i in shown]) / temperature + rng.gumbel(size=4)
            slot = int(np.argmax(u))
        rows.append([participant, kit["kit_id"], 7, "adaptive", "no", number, *shown, POSITIONS[slot], shown[slot],
                     int(rng.integers(300, 4000)), check, str(POSITIONS[slot] == check).lower() if check else ""])
    return rows


def write_csv(path: Path, header: list, rows: list) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path
