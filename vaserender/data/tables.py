"""The rows of a dataset's tables: one per image and one per vase, from one evaluation.

Each vase is measured once (:func:`vaserender.core.evaluate.evaluate`); its inverted
image's row is the inverted view of the same record: the same style values, negated
orientation values, and the genotype and profile as shown (flipped). The columns and
their types are :mod:`vaserender.data.schema`'s.
"""

from __future__ import annotations

from typing import Container

from vaserender import io
from vaserender.core.evaluate import evaluate
from vaserender.core.genotype import Genotypes
from vaserender.core.measures import MEASURE_NAMES, MEASURE_VERSION
from vaserender.core.profile import Profiles
from vaserender.data.formats import Tables, format_columns
from vaserender.data.job import Item, JobSpec, image_path
from vaserender.render.output import ORIENTATIONS, image_name


def _shape(g: Genotypes, p: Profiles, k: int) -> dict:
    """Genotype row 0 of ``g`` and profile row ``k`` of ``p`` as columns."""
    return {"x": g.x[0].tolist(), "breaks": g.breaks[0].tolist(), "radius": p.radius[k].tolist(),
            "height": p.height[k].tolist(), "corner": p.corner[k].tolist()}


def dataset_rows(spec: JobSpec, items: list[Item], done: Container[int], software: dict) -> Tables:
    """Image rows (upright then inverted per vase) and vase rows of the done items, in item order.

    ``done``: indices of the items whose files are on disk. Scores use ``spec.weights``;
    ``software``: the versions recorded in the folder's ``job.json``.
    """
    finished = [it for it in items if it.index in done]
    if not finished:
        return Tables(images=[], vases=[])
    stored = Genotypes.concatenate([it.genotypes() for it in finished])
    weights = io.load_weights(spec.weights)
    record = evaluate(stored, weights=weights, standardisation=io.load_standardisation())
    shown = {"upright": record.profiles, "inverted": record.profiles.flip()}
    job = {"studio": spec.studio, "quality": spec.quality, "size": spec.size, "job_seed": spec.seed,
           "weights_name": spec.weights, "weights": {n: weights.get(n) for n in MEASURE_NAMES},
           "software": dict(sorted(software.items()))}
    prefers_upright, up = record.prefers_upright, record.upright
    images, vases = [], []
    for k, it in enumerate(finished):
        preferred = "upright" if prefers_upright[k] else "inverted"
        stored_k = it.genotypes()
        vases.append({
            "vase_id": it.vase_id, "item_index": it.index, "source": it.source, "split": it.split,
            **_shape(stored_k, record.profiles, k),
            "measures": {n: float(v[k]) for n, v in up.raw.items()},
            "standardised": {n: float(v[k]) for n, v in up.standardised.items()},
            "measure_version": MEASURE_VERSION,
            "style_score": float(up.style[k]), "orientation_score": float(up.orientation[k]),
            "preferred_orientation": preferred, "max_radius": float(record.max_radius[k]),
            **{f"{o}_file_name": image_path(it, o) for o in ORIENTATIONS},
        })
        for o, seed in zip(ORIENTATIONS, it.seeds):
            view = record.view(o)
            genotype = stored_k if o == "upright" else stored_k.flip()
            images.append({
                "file_name": image_path(it, o), "image_id": image_name(it.vase_id, o), "vase_id": it.vase_id,
                "orientation": o, "split": it.split, "source": it.source,
                **_shape(genotype, shown[o], k),
                "measures": {n: float(v[k]) for n, v in view.raw.items()},
                "standardised": {n: float(v[k]) for n, v in view.standardised.items()},
                "measure_version": MEASURE_VERSION,
                "style_score": float(view.style[k]), "orientation_score": float(view.orientation[k]),
                "preferred_orientation": preferred, "is_preferred_orientation": o == preferred,
                "item_index": it.index, "render_seed": seed, **job,
                **format_columns(it, o, spec.formats),
            })
    return Tables(images=images, vases=vases)
