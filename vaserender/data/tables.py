"""The rows of a dataset's tables: one per image and one per vase, from one evaluation.

Each vase is measured once (:func:`vaserender.core.evaluate.evaluate`); its inverted
image's row is the inverted view of the same record: the same style values, negated
orientation values, and the genotype as shown (flipped).
"""

from __future__ import annotations

import json
from typing import Container

from vaserender import io
from vaserender.core.evaluate import evaluate
from vaserender.core.genotype import Genotypes
from vaserender.data.formats import Tables, format_columns
from vaserender.data.job import ORIENTATIONS, Item, JobSpec, image_path
from vaserender.render.output import image_name


def dataset_rows(spec: JobSpec, items: list[Item], done: Container[int], software: dict) -> Tables:
    """Image rows (upright then inverted per vase) and vase rows of the done items, in item order.

    ``done``: indices of the items whose files are on disk. Scores use ``spec.weights``.
    """
    finished = [it for it in items if it.index in done]
    if not finished:
        return Tables(images=[], vases=[])
    stored = Genotypes.concatenate([it.genotypes() for it in finished])
    record = evaluate(stored, weights=io.load_weights(spec.weights), standardisation=io.load_standardisation())
    versions = json.dumps(software, sort_keys=True)
    images, vases = [], []
    for k, it in enumerate(finished):
        preferred = "upright" if record.prefers_upright[k] else "inverted"
        up = record.upright
        vases.append({
            "vase_id": it.vase_id, "item_index": it.index, "source": it.source, "split": it.split,
            "x": list(it.x), "breaks": list(it.breaks),
            "measures": {n: float(v[k]) for n, v in up.raw.items()},
            "standardised": {n: float(v[k]) for n, v in up.standardised.items()},
            "style_score": float(up.style[k]), "orientation_score": float(up.orientation[k]),
            "preferred_orientation": preferred, "max_radius": float(record.max_radius[k]),
            "images": [image_path(it, o) for o in ORIENTATIONS],
        })
        for o, seed in zip(ORIENTATIONS, it.seeds):
            view = record.view(o)
            shown = it.genotypes() if o == "upright" else it.genotypes().flip()
            images.append({
                "file_name": image_path(it, o), "image_id": image_name(it.vase_id, o), "vase_id": it.vase_id,
                "orientation": o, "split": it.split, "source": it.source,
                "x": shown.x[0].tolist(), "breaks": shown.breaks[0].tolist(),
                "measures": {n: float(v[k]) for n, v in view.raw.items()},
                "standardised": {n: float(v[k]) for n, v in view.standardised.items()},
                "style_score": float(view.style[k]), "orientation_score": float(view.orientation[k]),
                "preferred_orientation": preferred, "is_preferred_orientation": o == preferred,
                "studio": spec.studio, "quality": spec.quality, "size": spec.size, "job_seed": spec.seed,
                "item_index": it.index, "render_seed": seed, "weights": spec.weights, "software": versions,
                **format_columns(it, o, spec.formats),
            })
    return Tables(images=images, vases=vases)
