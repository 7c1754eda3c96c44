"""The dataset card (``README.md``): YAML front matter for the Hugging Face Hub, then what
the folder holds and how to load it.

The front matter names the license, the configs (``default``: the images of the split
folders through their ImageFolder metadata; ``vases``: one row per vase with its two
images), and per config its features (:func:`vaserender.data.schema.card_features`) and
split sizes, so ``datasets.load_dataset(folder)`` and a copy on the Hub load with their
types. It is written as plain YAML block style by :func:`yaml_text`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from vaserender.core.measures import MEASURE_VERSION
from vaserender.data.formats import IMAGE_METADATA, VASE_METADATA, Tables, chosen, table_columns
from vaserender.data.job import SPLITS, JobSpec
from vaserender.data.schema import card_features

#: The card's license: the images and tables a job makes (change it if you publish under other terms).
LICENSE = "cc-by-4.0"
#: The study the measures, weights and genotype come from.
CITATION = """@mastersthesis{reed2012vases,
  author = {Reed, K.},
  title  = {Improving Aesthetic Measures for Evolutionary Vase Design},
  school = {University of Birmingham},
  type   = {MRes thesis},
  year   = {2012},
  note   = {Presented at EvoMusArt 2013}
}"""


def card_counts(tables: Tables, failed: int) -> dict[str, Any]:
    """Vases, images and failed items, and vases per source and per split."""
    def by(key: str) -> dict[str, int]:
        return {k: sum(1 for r in tables.vases if r[key] == k) for k in sorted({r[key] for r in tables.vases})}

    return {"vases": len(tables.vases), "images": len(tables.images), "failed_items": failed,
            "per_source": by("source"), "per_split": by("split")}


#: Strings written unquoted: a name or path that YAML reads back as the same string.
PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_./*-]*")
#: Words YAML 1.1 reads as booleans or null.
YAML_WORDS = {"true", "false", "yes", "no", "on", "off", "y", "n", "null"}


def _scalar(value: Any) -> str:
    if isinstance(value, str) and PLAIN.fullmatch(value) and value.lower() not in YAML_WORDS:
        return value
    return json.dumps(value)


def yaml_text(value: Any, indent: int = 0) -> str:
    """``value`` (dicts, lists, strings, numbers, booleans) as YAML block style.

    Strings are plain when :data:`PLAIN` allows, else quoted as JSON (which YAML reads).
    """
    pad = " " * indent
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            key = _scalar(str(k))
            if isinstance(v, (dict, list)) and v:
                lines.append(f"{pad}{key}:\n{yaml_text(v, indent + 2)}")
            else:
                lines.append(f"{pad}{key}: {yaml_text(v).strip()}")
        return "\n".join(lines)
    if isinstance(value, list):
        if not value:
            return f"{pad}[]"
        items = []
        for v in value:
            body = yaml_text(v, indent + 2)
            items.append(f"{pad}- {body[indent + 2:]}")
        return "\n".join(items)
    return pad + _scalar(value)


def front_matter(spec: JobSpec, tables: Tables, root: Path) -> dict[str, Any]:
    """The card's metadata: license, tags and, with the ``imagefolder`` format, configs and features.

    ``root``: the dataset folder (its images give each split's ``num_bytes``).
    """
    meta: dict[str, Any] = {"license": LICENSE, "pretty_name": f"vaserender vases {spec.hash}",
                            "tags": ["vaserender", "synthetic", "aesthetics", "vases"],
                            "task_categories": ["image-classification"]}
    if "imagefolder" not in spec.formats:
        return meta
    splits = [s for s in SPLITS if any(r["split"] == s for r in tables.vases)]
    images, vases = table_columns(spec, tables)
    paths = [c.name for c in images if c.name.endswith("file_name")]

    def num_bytes(split: str) -> int:
        return sum((root / r[p]).stat().st_size for r in tables.images if r["split"] == split for p in paths)

    def count(rows: list[dict], split: str) -> int:
        return sum(1 for r in rows if r["split"] == split)

    meta["configs"] = [
        {"config_name": "default", "default": True,
         "data_files": [{"split": s, "path": [f"{s}/*.png", f"{s}/{IMAGE_METADATA}"]} for s in splits]},
        {"config_name": "vases", "metadata_filenames": [VASE_METADATA],
         "data_files": [{"split": s, "path": f"{s}/{VASE_METADATA}"} for s in splits]},
    ]
    meta["dataset_info"] = [
        {"config_name": "default", "features": card_features(images),
         "splits": [{"name": s, "num_bytes": num_bytes(s), "num_examples": count(tables.images, s)} for s in splits]},
        {"config_name": "vases", "features": card_features(vases),
         "splits": [{"name": s, "num_bytes": num_bytes(s), "num_examples": count(tables.vases, s)} for s in splits]},
    ]
    return meta


def card(spec: JobSpec, job: dict, counts: dict, tables: Tables, *, root: Path, out: Path) -> str:
    """The card's Markdown; ``job`` is the folder's ``job.json`` (hash and software versions).

    ``root``: the dataset folder; ``out``: the folder the formats wrote their files into.
    """
    table = "\n".join(f"| {k} | {v} |" for k, v in counts["per_source"].items())
    splits = "\n".join(f"| {k} | {v} | {2 * v} |" for k, v in counts["per_split"].items())
    formats = "\n".join(f"| `{f.name}` | {f.writes} |" for f in chosen(spec.formats))
    loading = "\n".join(text for f in chosen(spec.formats) if (text := f.loading(out)))
    version = tables.images[0]["measure_version"] if tables.images else MEASURE_VERSION
    return f"""---
{yaml_text(front_matter(spec, tables, root))}
---

# vaserender dataset `{job['spec_hash']}`

Studio-lit images of vases with their aesthetic measures and orientation labels, made by
vaserender {job['software'].get('vaserender', '?')} (Mitsuba {job['software'].get('mitsuba', '?')},
Dr.Jit {job['software'].get('drjit', '?')}). Every vase is shown upright and inverted, in the
`{spec.studio}` studio at `{spec.quality}` quality, {spec.size}x{spec.size} pixels.

{counts['vases']} vases, {counts['images']} images{f", {counts['failed_items']} items failed (see failed.jsonl)" if counts['failed_items'] else ""}.

| source | vases |
|---|---|
{table}

| split | vases | images |
|---|---|---|
{splits}

| format | files |
|---|---|
{formats}

## Loading

```python
{loading}
```

Each image row holds the vase id, `orientation` (a class label: `upright`, `inverted`),
`source`, the genotype as shown (`x`, `breaks`), its 50-node profile as shown (`radius`,
`height`, `corner`: after the embryology, in model units, base to rim; flipped for the
inverted image), the raw and standardised `measures` of that view (float32 structs),
`measure_version` ({version}), `style_score`, `orientation_score`, `preferred_orientation`
(a class label) and `is_preferred_orientation`, the studio, quality, size, job seed, item
index and render seed, the `weights` behind the scores and the `software` versions (structs).
Both orientations of a vase are always in the same split. Column descriptions are in the
Parquet schema's field metadata. `vaserender dataset verify` checks every file against
`checksums.sha256`.

![measures](histograms.png)

![sample images](contact_sheet.png)

## Source and citation

The genotype, the embryology, the aesthetic and orientation measures (definition version {version}) and the
weights come from K. Reed, *Improving Aesthetic Measures for Evolutionary Vase Design*, MRes
thesis, University of Birmingham, 2012 (EvoMusArt 2013). License: {LICENSE}.

```bibtex
{CITATION}
```

## Job spec

```json
{json.dumps(spec.to_dict(), indent=2, sort_keys=True)}
```
"""
