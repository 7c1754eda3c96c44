"""The diversity benchmark: the final-method GA against a MAP-Elites archive, same budget.

Per seed, ``count`` vases from each GA baseline (:data:`BASELINES`) and the same
number picked from a MAP-Elites archive are compared on fitness and diversity
(:mod:`vaserender.search.diversity`). ``vaserender bench diversity`` prints the report.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from vaserender.errors import ParameterError
from vaserender.core.evaluate import Evaluation
from vaserender.core.genotype import Genotypes
from vaserender.core.scores import FINAL
from vaserender.io import load_standardisation
from vaserender.plots.archive import contact_sheet_image
from vaserender.search import diversity
from vaserender.search.ga import EvolutionParams, evolve, run_weights
from vaserender.search.map_elites import MapElitesParams, archive_values, map_elites, select

#: The thresholds (orientation-invariant ``D``) at which each archive is selected again.
TRADE_OFF = (6.0, 7.0, 8.0, 9.0, 10.0, 15.0, 20.0, 25.0, 30.0)

#: How the GA's ``count`` vases are taken (see :func:`bench_diversity`).
BASELINES = {
    "population": "one GA run; the top vases of its final population (its own diversity-aware selection)",
    "runs": "one GA run per vase, each with its own seed; the best vase of each run "
            "(the original study's use: one evolved vase per run)",
}

TARGET = {"pairwise_difference_ratio_at_least": 2.0, "fitness_ratio_at_least": 0.9}


def check_inputs(*, seeds: tuple[int, ...], count: int, generations: int,
                 map_elites: Mapping[str, Any], baselines: tuple[str, ...]) -> None:
    """Raise :class:`ParameterError` naming the first bad input, before anything runs."""
    if not seeds or any(s < 0 for s in seeds):
        raise ParameterError(f"seeds must be one or more integers >= 0, got {list(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise ParameterError(f"seeds repeat: {list(seeds)}")
    unknown = [b for b in baselines if b not in BASELINES]
    if unknown or not baselines:
        raise ParameterError(f"baselines must be some of {', '.join(BASELINES)}, got {list(baselines)}")
    if "iterations" in map_elites:
        raise ParameterError("the MAP-Elites options must not set iterations: the GA's evaluations set them")
    qd = MapElitesParams(**map_elites)
    per_iteration = qd.emitters * qd.batch_size
    one_run = EvolutionParams(method="final", generations=generations).evaluations
    if one_run < per_iteration:
        raise ParameterError(f"generations {generations} give the GA {one_run} evaluations, fewer than one "
                         f"MAP-Elites iteration ({per_iteration}); use more generations")
    if count < 2:
        raise ParameterError(f"count must be >= 2, got {count}")


def bench_diversity(*, seeds: tuple[int, ...], count: int = 10, threshold: float = 10.0,
                    generations: int = 100, map_elites: Mapping[str, Any] | None = None,
                    baselines: tuple[str, ...] = tuple(BASELINES),
                    trade_off: tuple[float, ...] = TRADE_OFF, sheets: bool = False) -> tuple[dict, dict]:
    """Per seed and on average: fitness and diversity of ``count`` vases from each method.

    Both methods use the same weights (table B with one drawn ``few_points`` weight per
    seed) and the same budget: against each GA baseline, MAP-Elites (``map_elites``:
    :class:`~vaserender.search.map_elites.MapElitesParams` fields other than ``iterations``)
    gets as many whole iterations as fit in the evaluations that baseline used
    (``count`` runs' worth for ``runs``). The MAP-Elites set is
    :func:`vaserender.search.map_elites.select` on the archive at ``threshold``, which is also
    the distance below which two vases count as one design; ``trade_off`` selects the
    same archive again at other thresholds, showing what a more or less diverse set
    costs in fitness (no extra evaluations). Coverage of every set is measured on the
    archive's grid.

    Returns the report and, with ``sheets``, ``{file name: PIL image}``: a contact
    sheet of every set compared (``seed{S}-{baseline}-ga.png`` and ``-map-elites.png``);
    else an empty dict.
    """
    options = dict(map_elites or {})
    baselines = tuple(dict.fromkeys(baselines))
    check_inputs(seeds=seeds, count=count, generations=generations, map_elites=options, baselines=baselines)
    table = load_standardisation()
    runs, pictures = [], {}
    for seed in seeds:
        record, sets = _one_seed(seed=seed, count=count, threshold=threshold, generations=generations,
                                 options=options, baselines=baselines, trade_off=trade_off, table=table)
        runs.append(record)
        if sheets:
            pictures.update(_sheets(seed, sets, threshold))
    report = {
        "benchmark": "diversity",
        "set_size": count,
        "threshold": threshold,
        "weights": "final (table B), few_points drawn per seed",
        "ga_generations": generations,
        "map_elites": {**MapElitesParams(**options).to_dict(),
                       "iterations": "the baseline's GA evaluations // (emitters * batch_size)"},
        "baselines": {b: BASELINES[b] for b in baselines},
        "seeds": list(seeds),
        "comparisons": {b: average_comparisons([r["comparisons"][b] for r in runs], trade_off, count)
                        for b in baselines},
        "runs": runs,
    }
    return report, pictures


def _sheets(seed: int, sets: dict, threshold: float) -> dict:
    """``{file name: PIL image}``: a contact sheet of each method's set, per baseline."""
    out = {}
    for baseline, (ga, ga_fitness, qd, qd_fitness) in sets.items():
        what, label = ("best of each run", "run") if baseline == "runs" else ("top of one final population", "rank")
        out[f"seed{seed}-{baseline}-ga.png"] = contact_sheet_image(
            ga, [f"{label} {i}\nfitness {f:.3f}" for i, f in enumerate(ga_fitness)],
            title=f"final-method GA, {what}; seed {seed}")
        out[f"seed{seed}-{baseline}-map-elites.png"] = contact_sheet_image(
            qd, [f"pick {i}\nfitness {f:.3f}" for i, f in enumerate(qd_fitness)],
            title=f"MAP-Elites, mutually D >= {threshold:g} (either way up); seed {seed}")
    return out


def _one_seed(*, seed, count, threshold, generations, options, baselines, trade_off, table) -> tuple[dict, dict]:
    """One seed's weights and, per baseline, a GA set against a MAP-Elites set.

    The seed's ``SeedSequence`` is split into one stream for the weights and one per
    entry of :data:`BASELINES` (each split again for the GA and MAP-Elites), so a
    baseline's figures do not depend on which others are run.
    """
    weight_stream, *baseline_streams = np.random.SeedSequence(seed).spawn(1 + len(BASELINES))
    weights = run_weights(FINAL, EvolutionParams(method="final"), np.random.default_rng(weight_stream))
    ga_params = EvolutionParams(method="final", generations=generations, few_points_spread=0.0)
    out = {"seed": seed, "few_points_weight": weights.get("few_points"), "comparisons": {}}
    sets = {}
    for baseline in baselines:
        ga_stream, qd_stream = baseline_streams[list(BASELINES).index(baseline)].spawn(2)
        start = time.perf_counter()
        if baseline == "population":
            ga = evolve(np.random.default_rng(ga_stream), params=ga_params, weights=weights, standardisation=table)
            ga_set, ga_fitness, evaluations = ga.population[:count], ga.fitness[:count], ga.evaluations
            ga_records = ga.evaluation[:count]
            population_designs = diversity.distinct_designs(diversity.radii_of(ga.population),
                                                            threshold=threshold, invariant=True)
        else:
            results = [evolve(np.random.default_rng(s), params=ga_params, weights=weights, standardisation=table)
                       for s in ga_stream.spawn(count)]
            ga_set = Genotypes.concatenate([r.population[:1] for r in results])
            ga_fitness = np.array([r.fitness[0] for r in results])
            ga_records = Evaluation.concatenate([r.evaluation[:1] for r in results])
            evaluations = sum(r.evaluations for r in results)
            population_designs = None
        ga_seconds = time.perf_counter() - start

        base = MapElitesParams(**options)
        params = MapElitesParams(**options, iterations=evaluations // (base.emitters * base.batch_size))
        start = time.perf_counter()
        qd = map_elites(np.random.default_rng(qd_stream), params=params, weights=weights, standardisation=table)
        qd_seconds = time.perf_counter() - start
        grid = {"ranges": np.array(params.ranges), "cells": np.array(params.cells)}

        # The GA's vases as its records have them (a turned vase keeps the record it was scored with).
        _, ga_desc = archive_values(ga_records, params.descriptors)
        ga_summary = diversity.summary(diversity.radii_of(ga_set), ga_fitness, threshold=threshold,
                                       descriptors=ga_desc, **grid)
        ga_summary.update({"evaluations": int(evaluations), "seconds": round(ga_seconds, 3)})
        if population_designs is not None:
            ga_summary["population_distinct_designs"] = population_designs
        picked = select(qd, count=count, threshold=threshold)
        qd_summary = diversity.summary(diversity.radii_of(qd.elites[picked]), qd.objective[picked],
                                       threshold=threshold, descriptors=qd.descriptors[picked], **grid)
        qd_summary.update({"evaluations": qd.evaluations, "seconds": round(qd_seconds, 3),
                           "archive_coverage": qd.coverage, "archive_elites": len(qd.elites),
                           "archive_cells": qd.cells, "archive_best": float(qd.objective[0]),
                           "archive_distinct_designs": diversity.distinct_designs(
                               diversity.radii_of(qd.elites), threshold=threshold, invariant=True)})
        sweep = []
        for t in trade_off:
            chosen = select(qd, count=count, threshold=t)
            # Designs are counted at the bench's threshold, whatever the selection's.
            row = diversity.summary(diversity.radii_of(qd.elites[chosen]), qd.objective[chosen], threshold=threshold)
            sweep.append(_curve_row(t, {k: row[k] for k in _SWEEP_KEYS}, ga_summary, count))
        out["comparisons"][baseline] = {"ga": ga_summary, "map_elites": qd_summary,
                                        **_ratios(ga_summary, qd_summary), "trade_off": sweep}
        sets[baseline] = (ga_set, ga_fitness, qd.elites[picked], qd.objective[picked])
    return out, sets


_KEYS = ("vases", "mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant",
         "distinct_designs", "distinct_designs_invariant", "coverage", "evaluations")
_SWEEP_KEYS = ("vases", "mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant",
               "distinct_designs_invariant")


def _curve_row(threshold: float, figures: dict, ga: dict, count: int) -> dict:
    """One point of a trade-off curve: its figures, the ratios to the GA, and the target."""
    row = {"threshold": threshold, **figures, **_ratios(ga, figures)}
    row["target_met_invariant"] = _met(row, figures, "pairwise_difference_ratio_invariant", count)
    return row


def average_comparisons(per_seed: list[dict], trade_off: tuple[float, ...], count: int) -> dict:
    """Means over seeds of one baseline's comparison, its trade-off curve and the target.

    The target counts only where every seed's selection has ``count`` vases.
    """
    def mean(rows: list[dict], key: str) -> float:
        return float(np.mean([r[key] for r in rows]))

    average = {m: {k: mean([c[m] for c in per_seed], k) for k in _KEYS} for m in ("ga", "map_elites")}
    average["map_elites"]["archive_coverage"] = mean([c["map_elites"] for c in per_seed], "archive_coverage")
    ratios = _ratios(average["ga"], average["map_elites"])
    curve = [_curve_row(t, {k: mean([c["trade_off"][j] for c in per_seed], k) for k in _SWEEP_KEYS},
                        average["ga"], count)
             for j, t in enumerate(trade_off)]
    return {
        **average,
        **ratios,
        "trade_off": curve,
        "target": {**TARGET,
                   "met": _met(ratios, average["map_elites"], "pairwise_difference_ratio", count),
                   "met_invariant": _met(ratios, average["map_elites"], "pairwise_difference_ratio_invariant", count),
                   "met_invariant_at_thresholds": [r["threshold"] for r in curve if r["target_met_invariant"]]},
    }


def _met(ratios: dict, figures: dict, difference_key: str, count: int) -> bool:
    """Whether a full set of ``count`` reaches both halves of :data:`TARGET`."""
    difference, fitness = ratios[difference_key], ratios["fitness_ratio"]
    return bool(figures["vases"] >= count and difference is not None and fitness is not None
                and difference >= TARGET["pairwise_difference_ratio_at_least"]
                and fitness >= TARGET["fitness_ratio_at_least"])


def _ratios(ga: dict, qd: dict) -> dict:
    """MAP-Elites over GA; ``None`` where the GA's figure is not positive (no meaningful ratio)."""

    def ratio(a: float, b: float) -> float | None:
        return b / a if a > 0 else None

    return {
        "fitness_ratio": ratio(ga["mean_fitness"], qd["mean_fitness"]),
        "pairwise_difference_ratio": ratio(ga["mean_pairwise_difference"], qd["mean_pairwise_difference"]),
        "pairwise_difference_ratio_invariant": ratio(ga["mean_pairwise_difference_invariant"],
                                                     qd["mean_pairwise_difference_invariant"]),
    }
