"""The standardisation table (SPEC §4, "Normalisation"): how it is computed.

Mean and standard deviation of every measure over random genotypes that satisfy the
radius constraint of SPEC §6 (widest radius at most 2 after the embryology), each vase
counted in both views: upright as measured, and inverted with the same style values
and negated orientation values. The orientation means are therefore 0 by construction
and are written as exactly 0.0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vaserender.core.evaluate import inverted_raw
from vaserender.core.genotype import Genotypes, sample
from vaserender.core.measures import MEASURE_NAMES, MEASURE_VERSION, ORIENTATION_MEASURES, measures
from vaserender.core.profile import profiles
from vaserender.core.scores import MAX_RADIUS, Standardisation, fit_standardisation

#: Random genotypes are drawn this many at a time (part of the rule: it fixes the stream).
DRAW_BATCH = 10_000
#: The shipped table's sample (``vaserender calibrate``'s defaults).
DEFAULT_COUNT = 100_000
DEFAULT_SEED = 2012


def viable_sample(rng: np.random.Generator, count: int, *, limit: float = MAX_RADIUS) -> tuple[Genotypes, int]:
    """The first ``count`` random genotypes whose widest radius is at most ``limit``.

    Genotypes are drawn :data:`DRAW_BATCH` at a time (SPEC §1's distribution). Returns
    the ``count`` genotypes and how many were drawn to find them.
    """
    parts, found, drawn = [], 0, 0
    while found < count:
        g = sample(rng, DRAW_BATCH)
        viable = g[profiles(g).max_radius <= limit]
        parts.append(viable)
        found += len(viable)
        drawn += DRAW_BATCH
    return Genotypes.concatenate(parts)[:count], drawn


def standardisation_table(*, count: int = DEFAULT_COUNT, seed: int = DEFAULT_SEED) -> Standardisation:
    """The standardisation of :data:`MEASURE_VERSION` over ``count`` viable vases, both views."""
    genotypes, drawn = viable_sample(np.random.default_rng(seed), count)
    upright = measures(genotypes)
    inverted = inverted_raw(upright)
    both = {k: np.concatenate([upright[k], inverted[k]]) for k in MEASURE_NAMES}
    info: dict[str, Any] = {
        "version": MEASURE_VERSION,
        "measure_version": MEASURE_VERSION,
        "description": "mean and std of each measure over viable random genotypes, both views",
        "genotypes": count,
        "drawn": drawn,
        "seed": seed,
        "rule": (
            f"genotypes drawn as in SPEC §1 ({DRAW_BATCH} at a time from numpy default_rng(seed)); "
            f"the first {count} with widest radius <= {MAX_RADIUS} after the embryology (SPEC §6) are kept"
        ),
        "orientations": "both: as measured, and inverted with the same style values and negated orientation values (SPEC §4)",
        "orientation_means": "0 by construction (every vase counted with its negated view); written as exactly 0.0",
    }
    table = fit_standardisation(both, info)
    mean = {k: 0.0 if k in ORIENTATION_MEASURES else v for k, v in table.mean.items()}
    return Standardisation(mean=mean, std=table.std, info=table.info)
