"""Benchmarks of the pure core: vases scored per second (batched vs one at a time) and evolution.

Both time :func:`vaserender.core.evaluate.evaluate`, which everything that scores a vase
goes through: profiles, the measures (once per vase) and both views' scores.
"""

from __future__ import annotations

import time

import numpy as np

from vaserender.core.evaluate import evaluate
from vaserender.core.genotype import sample
from vaserender.core.scores import FINAL
from vaserender.io import load_standardisation
from vaserender.search.ga import EvolutionParams, evolve


def bench_measures(*, count: int = 100_000, loop_count: int = 2_000, seed: int = 0) -> dict:
    """Vases per second scored under table B, batched over ``count`` vs a per-vase loop over ``loop_count``."""
    table = load_standardisation()
    g = sample(np.random.default_rng(seed), count)
    start = time.perf_counter()
    batched = evaluate(g, weights=FINAL, standardisation=table)
    batch_seconds = time.perf_counter() - start

    subset = g[:loop_count]
    start = time.perf_counter()
    looped = [evaluate(subset[i], weights=FINAL, standardisation=table) for i in range(len(subset))]
    loop_seconds = time.perf_counter() - start
    # The loop must compute the same numbers, or the comparison means nothing.
    worst = max(
        float(np.max(np.abs(np.concatenate([row.upright.raw[k] for row in looped]) - batched.upright.raw[k][:loop_count])))
        for k in batched.upright.raw
    )
    batch_rate = count / batch_seconds
    loop_rate = loop_count / loop_seconds
    return {
        "benchmark": "measures",
        "vases": count,
        "loop_vases": loop_count,
        "batched_seconds": round(batch_seconds, 4),
        "batched_vases_per_second": round(batch_rate, 1),
        "loop_seconds": round(loop_seconds, 4),
        "loop_vases_per_second": round(loop_rate, 1),
        "speedup": round(batch_rate / loop_rate, 2),
        "max_abs_difference": worst,
    }


def bench_evolve(*, generations: int = 100, seed: int = 0, repeats: int = 3) -> dict:
    """Seconds for a final-method run of ``generations`` generations (best of ``repeats``)."""
    table = load_standardisation()
    params = EvolutionParams(method="final", generations=generations)
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        result = evolve(np.random.default_rng(seed + r), params=params, weights=FINAL, standardisation=table)
        times.append(time.perf_counter() - start)
    return {
        "benchmark": "evolve",
        "method": "final",
        "generations": generations,
        "evaluations": result.evaluations,
        "best_seconds": round(min(times), 4),
        "median_seconds": round(float(np.median(times)), 4),
    }
