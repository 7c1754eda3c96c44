"""``vaserender bench diversity``: the final-method GA against a MAP-Elites archive."""

from __future__ import annotations

import json

import click

from ._common import clean_errors


def bench_diversity(*, seeds: tuple[int, ...], count: int = 10, threshold: float = 10.0,
                    generations: int = 100, emitter: str = "iso_line",
                    trade_off: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0, 30.0)) -> dict:
    """Per seed and on average: fitness and diversity of ``count`` vases from each method.

    ``trade_off``: selection thresholds (orientation-invariant ``D``) at which the same
    archive is selected again, showing what fitness a more diverse set costs (no extra
    evaluations).

    Both methods use the same weights (table B with one drawn ``few_points`` weight per
    seed) and the same budget: MAP-Elites gets at most the GA's number of evaluations.
    The GA's set is the top ``count`` of its final population (its own diversity-aware
    selection); the MAP-Elites set is :func:`vaserender.map_elites.select` on the archive.
    Coverage of both sets is measured on the archive's grid.
    """
    import time

    import numpy as np

    from .. import diversity
    from ..evolve import EvolutionParams, evolve, run_weights
    from ..io import load_standardisation
    from ..map_elites import MapElitesParams, descriptor_values, map_elites, select
    from ..measures import measures
    from ..profile import profiles
    from ..scores import FINAL

    table = load_standardisation()
    runs = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        weights = run_weights(FINAL, EvolutionParams(method="final"), rng)
        ga_params = EvolutionParams(method="final", generations=generations, few_points_spread=0.0)
        start = time.perf_counter()
        ga = evolve(rng, params=ga_params, weights=weights, standardisation=table)
        ga_seconds = time.perf_counter() - start
        base = MapElitesParams(emitter=emitter)
        per_iteration = base.emitters * base.batch_size
        params = MapElitesParams(emitter=emitter, iterations=max(1, ga.evaluations // per_iteration))
        start = time.perf_counter()
        qd = map_elites(rng, params=params, weights=weights, standardisation=table)
        qd_seconds = time.perf_counter() - start
        grid = {"ranges": np.array(params.ranges), "cells": np.array(params.cells)}

        ga_set = ga.population[:count]
        ga_desc = descriptor_values(profiles(ga_set), measures(ga_set), params.descriptors)
        picked = select(qd, count=count, threshold=threshold)
        ga_summary = diversity.summary(diversity.radii_of(ga_set), ga.fitness[:count], threshold=threshold,
                                       descriptors=ga_desc, **grid)
        qd_summary = diversity.summary(diversity.radii_of(qd.elites[picked]), qd.objective[picked],
                                       threshold=threshold, descriptors=qd.descriptors[picked], **grid)
        ga_summary.update({"evaluations": ga.evaluations, "seconds": round(ga_seconds, 3),
                           "population_distinct_designs": diversity.distinct_designs(
                               diversity.radii_of(ga.population), threshold=threshold, invariant=True)})
        qd_summary.update({"evaluations": qd.evaluations, "seconds": round(qd_seconds, 3),
                           "archive_coverage": qd.coverage, "archive_elites": len(qd.elites),
                           "archive_cells": qd.cells, "archive_best": float(qd.objective[0]),
                           "archive_distinct_designs": diversity.distinct_designs(
                               diversity.radii_of(qd.elites), threshold=threshold, invariant=True)})
        sweep = []
        for t in trade_off:
            chosen = select(qd, count=count, threshold=t)
            row = diversity.summary(diversity.radii_of(qd.elites[chosen]), qd.objective[chosen], threshold=t)
            sweep.append({"threshold": t, **{k: row[k] for k in _SWEEP_KEYS}})
        runs.append({"seed": seed, "few_points_weight": weights.get("few_points"), "ga": ga_summary,
                     "map_elites": qd_summary, **_ratios(ga_summary, qd_summary), "trade_off": sweep})

    def mean(method: str, key: str) -> float:
        return float(np.mean([r[method][key] for r in runs]))

    keys = ("mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant",
            "distinct_designs", "distinct_designs_invariant", "coverage", "evaluations")
    average = {m: {k: mean(m, k) for k in keys} for m in ("ga", "map_elites")}
    average["map_elites"]["archive_coverage"] = mean("map_elites", "archive_coverage")
    ratios = _ratios(average["ga"], average["map_elites"])
    trade = []
    for j, t in enumerate(trade_off):
        row = {k: float(np.mean([r["trade_off"][j][k] for r in runs])) for k in _SWEEP_KEYS}
        trade.append({"threshold": t, **row, **_ratios(average["ga"], row)})
    return {
        "benchmark": "diversity",
        "set_size": count,
        "threshold": threshold,
        "weights": "final (table B), few_points drawn per seed",
        "map_elites": {**MapElitesParams(emitter=emitter).to_dict(), "iterations": "GA evaluations // (emitters * batch_size)"},
        "seeds": list(seeds),
        "average": {**average, **ratios},
        "trade_off": trade,
        "target": {"pairwise_difference_ratio_at_least": 2.0, "fitness_ratio_at_least": 0.9,
                   "met": bool(ratios["pairwise_difference_ratio"] >= 2.0 and ratios["fitness_ratio"] >= 0.9),
                   "met_invariant": bool(ratios["pairwise_difference_ratio_invariant"] >= 2.0
                                         and ratios["fitness_ratio"] >= 0.9)},
        "runs": runs,
    }


_SWEEP_KEYS = ("vases", "mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant")


def _ratios(ga: dict, qd: dict) -> dict:
    def ratio(a: float, b: float) -> float:
        return round(b / a, 4) if a else float("nan")

    return {
        "fitness_ratio": ratio(ga["mean_fitness"], qd["mean_fitness"]),
        "pairwise_difference_ratio": ratio(ga["mean_pairwise_difference"], qd["mean_pairwise_difference"]),
        "pairwise_difference_ratio_invariant": ratio(ga["mean_pairwise_difference_invariant"],
                                                     qd["mean_pairwise_difference_invariant"]),
    }


@click.command()
@click.option("--seeds", default="1,2,3,4,5", show_default=True, help="Comma-separated seeds; one GA and one MAP-Elites run each.")
@click.option("-k", "--count", type=click.IntRange(2, 1000), default=10, show_default=True, help="Vases per set.")
@click.option("--threshold", type=click.FloatRange(0), default=10.0, show_default=True)
@click.option("--generations", type=click.IntRange(1, 100_000), default=100, show_default=True, help="GA generations; MAP-Elites gets the same number of evaluations.")
@click.option("--emitter", type=click.Choice(["iso_line", "gaussian", "cma_me"]), default="iso_line", show_default=True)
@clean_errors
def diversity(seeds: str, count: int, threshold: float, generations: int, emitter: str) -> None:
    """Fitness and diversity of 10 vases: final-method GA against a MAP-Elites archive.

    \b
    Example:
      vaserender bench diversity --seeds 1,2,3
    """
    from ._common import UsageError

    try:
        seed_list = tuple(int(s) for s in seeds.split(","))
    except ValueError:
        raise UsageError(f"--seeds must be comma-separated integers, got {seeds!r}") from None
    if any(s < 0 for s in seed_list):
        raise UsageError("--seeds must be >= 0")
    report = bench_diversity(seeds=seed_list, count=count, threshold=threshold, generations=generations, emitter=emitter)
    click.echo(json.dumps(report, indent=2, allow_nan=False))
