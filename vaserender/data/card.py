"""The dataset card (``README.md``): what the folder holds and how to load it."""

from __future__ import annotations

import json
from typing import Any

from vaserender.data.formats import Tables, chosen
from vaserender.data.job import JobSpec


def card_counts(tables: Tables, failed: int) -> dict[str, Any]:
    """Vases, images and failed items, and vases per source and per split."""
    def by(key: str) -> dict[str, int]:
        return {k: sum(1 for r in tables.vases if r[key] == k) for k in sorted({r[key] for r in tables.vases})}

    return {"vases": len(tables.vases), "images": len(tables.images), "failed_items": failed,
            "per_source": by("source"), "per_split": by("split")}


def card(spec: JobSpec, job: dict, counts: dict) -> str:
    """The card's Markdown; ``job`` is the folder's ``job.json`` (hash and software versions)."""
    table = "\n".join(f"| {k} | {v} |" for k, v in counts["per_source"].items())
    splits = "\n".join(f"| {k} | {v} | {2 * v} |" for k, v in counts["per_split"].items())
    formats = "\n".join(f"| `{f.name}` | {f.writes} |" for f in chosen(spec.formats))
    loading = "\n".join(f.loading for f in chosen(spec.formats) if f.loading)
    return f"""# vaserender dataset `{job['spec_hash']}`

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

Each image row holds the vase id, `orientation` (`upright`/`inverted`), `source`, the genotype
as shown (`x`, `breaks`), the raw and standardised `measures` of that view, `style_score`,
`orientation_score`, `preferred_orientation` and `is_preferred_orientation`, the studio, quality,
size, job seed, item index and render seed, and the software versions. Both orientations of a
vase are always in the same split. `vaserender dataset verify` checks every file against
`checksums.sha256`.

![measures](histograms.png)

![sample images](contact_sheet.png)

## Job spec

```json
{json.dumps(spec.to_dict(), indent=2, sort_keys=True)}
```
"""
