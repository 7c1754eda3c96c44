"""What ``vaserender evolve`` writes: the rows and the run record of one seeded run.

A run of the GA (:mod:`vaserender.search.ga`) or of MAP-Elites
(:mod:`vaserender.search.map_elites`) follows from one seed. Its rows are the final
population or the archive's elites, best first, each with the record it was scored
with (:meth:`vaserender.core.evaluate.Evaluation.records`: measured as stored, the
inverted view derived). The run record holds the seed, the measure-definition
version, the weights actually used, the parameters, software versions and the
per-generation history. Nothing here reads or writes files.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import numpy as np

from vaserender import io
from vaserender.core.genotype import Genotypes
from vaserender.core.measures import MEASURE_VERSION
from vaserender.core.scores import Standardisation, Weights
from vaserender.search.ga import EvolutionParams, EvolutionResult, evolve, run_weights
from vaserender.search.map_elites import DESCRIPTORS, MapElitesParams, MapElitesResult, map_elites


@dataclass(frozen=True, kw_only=True, eq=False)
class Run:
    """One run: its result, the JSON-ready rows (best first) and the run record."""

    result: EvolutionResult | MapElitesResult
    rows: list[dict[str, Any]]
    record: dict[str, Any]
    seconds: float


def ga_run(seed: int, *, params: EvolutionParams, weights: Weights, standardisation: Standardisation,
           initial: Genotypes | None = None) -> Run:
    """Evolve from ``seed`` with the GA; rows carry rank, fitness, source and the vase's record."""
    start = time.perf_counter()
    result = evolve(np.random.default_rng(seed), params=params, weights=weights, standardisation=standardisation,
                    initial=initial)
    seconds = time.perf_counter() - start
    method = params.method
    rows = result.evaluation.records(result.population.ids())
    for rank, (row, gen) in enumerate(zip(rows, result.population.records())):
        row.update({"x": gen["x"], "breaks": gen["breaks"], "rank": rank, "fitness": float(result.fitness[rank]),
                    "source": "birkhoff" if method == "birkhoff" else "evolved", "method": method, "seed": seed})
    record = {
        "command": "evolve",
        "seed": seed,
        "method": method,
        "measure_version": MEASURE_VERSION,
        "weights": result.weights.to_dict(),
        "weights_source": weights.name,
        "parameters": result.params.to_dict(),
        "software": io.software_versions(),
        "evaluations": result.evaluations,
        "seconds": round(seconds, 4),
        "history": {"best": result.best.tolist(), "mean": result.mean.tolist()},
    }
    return Run(result=result, rows=rows, record=record, seconds=seconds)


def map_elites_run(seed: int, *, params: MapElitesParams, draw: EvolutionParams, weights: Weights,
                   standardisation: Standardisation) -> Run:
    """Fill a MAP-Elites archive from ``seed``; rows are its elites, best first.

    ``draw`` gives the final method's ``few_points`` draw (base and spread), made once
    per run from the same generator before the archive starts.
    """
    rng = np.random.default_rng(seed)
    drawn = run_weights(weights, draw, rng)
    start = time.perf_counter()
    result = map_elites(rng, params=params, weights=drawn, standardisation=standardisation)
    seconds = time.perf_counter() - start
    rows = []
    for scored, extra in zip(result.evaluation.records(result.elites.ids()), result.records()):
        rows.append({**extra, **{k: v for k, v in scored.items() if k != "orientation_score"},
                     "orientation_score": extra["orientation_score"], "source": "map-elites",
                     "method": "map-elites", "seed": seed})
    record = {
        "command": "evolve",
        "seed": seed,
        "method": "map-elites",
        "measure_version": MEASURE_VERSION,
        "weights": drawn.to_dict(),
        "weights_source": weights.name,
        "parameters": {**params.to_dict(), "few_points_base": draw.few_points_base,
                       "few_points_spread": draw.few_points_spread},
        "descriptors": [{"name": n, "range": list(r), "cells": c, "description": DESCRIPTORS[n].description}
                        for n, r, c in zip(params.descriptors, params.ranges, params.cells)],
        "archive": {"cells": result.cells, "elites": len(result.elites), "coverage": result.coverage,
                    "qd_score": result.qd_score,
                    "best": float(result.objective[0]) if len(result.elites) else None},
        "software": {**io.software_versions(), "ribs": _version("ribs")},
        "evaluations": result.evaluations,
        "seconds": round(seconds, 4),
        "history": {k: v.tolist() for k, v in result.history.items()},
    }
    return Run(result=result, rows=rows, record=record, seconds=seconds)


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"
