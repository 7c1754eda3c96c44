"""``vaserender bench diversity``: the final-method GA against a MAP-Elites archive."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import click

from ._common import clean_errors

#: The thresholds (orientation-invariant ``D``) at which each archive is selected again.
TRADE_OFF = (6.0, 7.0, 8.0, 9.0, 10.0, 15.0, 20.0, 25.0, 30.0)

#: How the GA's ``count`` vases are taken (see :func:`bench_diversity`).
BASELINES = {
    "population": "one GA run; the top vases of its final population (its own diversity-aware selection)",
    "runs": "one GA run per vase, each with its own seed; the best vase of each run "
            "(the original study's use: one evolved vase per run)",
}

TARGET = {"pairwise_difference_ratio_at_least": 2.0, "fitness_ratio_at_least": 0.9}


def bench_diversity(*, seeds: tuple[int, ...], count: int = 10, threshold: float = 10.0,
                    generations: int = 100, map_elites: Mapping[str, Any] | None = None,
                    baselines: tuple[str, ...] = tuple(BASELINES),
                    trade_off: tuple[float, ...] = TRADE_OFF, sheets: Path | None = None) -> dict:
    """Per seed and on average: fitness and diversity of ``count`` vases from each method.

    Both methods use the same weights (table B with one drawn ``few_points`` weight per
    seed) and the same budget: against each GA baseline, MAP-Elites (``map_elites``:
    :class:`~vaserender.map_elites.MapElitesParams` fields other than ``iterations``)
    gets at most the
    evaluations that baseline used (``count`` runs' worth for ``runs``). The MAP-Elites
    set is :func:`vaserender.map_elites.select` on the archive at ``threshold``;
    ``trade_off`` selects the same archive again at other thresholds, showing what a
    more or less diverse set costs in fitness (no extra evaluations). Coverage of every
    set is measured on the archive's grid. With ``sheets``, a contact sheet of each
    set (``seed{S}-{baseline}-ga.png`` and ``-map-elites.png``) goes into that folder,
    all of them or none.
    """
    import numpy as np

    from ..io import load_standardisation

    from ..map_elites import MapElitesParams

    options = dict(map_elites or {})
    if "iterations" in options:
        raise ValueError("map_elites options must not set iterations: the GA's evaluations set them")
    template = MapElitesParams(**options)  # checks the options before anything runs
    unknown = [b for b in baselines if b not in BASELINES]
    if unknown or not baselines:
        raise ValueError(f"baselines must be some of {', '.join(BASELINES)}, got {list(baselines)}")
    table = load_standardisation()
    runs, pictures = [], {}
    for seed in seeds:
        record, sets = _one_seed(seed=seed, count=count, threshold=threshold, generations=generations,
                                 options=options, baselines=baselines, trade_off=trade_off, table=table)
        runs.append(record)
        if sheets is not None:
            pictures.update(_sheets(seed, sets, threshold))
    if sheets is not None:
        from .. import io

        with io.staged_files(sheets) as stage:
            for name, image in pictures.items():
                image.save(stage / name, format="PNG")
    comparisons = {b: _average([r["comparisons"][b] for r in runs], trade_off, count) for b in baselines}

    return {
        "benchmark": "diversity",
        "set_size": count,
        "threshold": threshold,
        "weights": "final (table B), few_points drawn per seed",
        "ga_generations": generations,
        "map_elites": {**template.to_dict(),
                       "iterations": "the baseline's GA evaluations // (emitters * batch_size)"},
        "baselines": {b: BASELINES[b] for b in baselines},
        "seeds": list(seeds),
        "comparisons": comparisons,
        "runs": runs,
        **({"sheets": {"folder": str(sheets), "files": sorted(pictures)}} if sheets is not None else {}),
    }


def _sheets(seed: int, sets: dict, threshold: float) -> dict:
    """``{file name: PIL image}``: a contact sheet of each method's set, per baseline."""
    from ..qd_plots import contact_sheet_image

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

    Each baseline draws from its own stream (the seed and the baseline's place in
    :data:`BASELINES`), so its figures do not depend on which others are run.
    """
    import time

    import numpy as np

    from .. import diversity
    from ..evolve import EvolutionParams, evolve, run_weights
    from ..genotype import Genotypes
    from ..map_elites import MapElitesParams, descriptor_values, map_elites, select
    from ..measures import measures
    from ..profile import profiles
    from ..scores import FINAL

    weights = run_weights(FINAL, EvolutionParams(method="final"), np.random.default_rng(seed))
    ga_params = EvolutionParams(method="final", generations=generations, few_points_spread=0.0)
    out = {"seed": seed, "few_points_weight": weights.get("few_points"), "comparisons": {}}
    sets = {}
    for baseline in baselines:
        rng = np.random.default_rng([seed, list(BASELINES).index(baseline)])
        start = time.perf_counter()
        if baseline == "population":
            ga = evolve(rng, params=ga_params, weights=weights, standardisation=table)
            ga_set, ga_fitness, evaluations = ga.population[:count], ga.fitness[:count], ga.evaluations
            population_designs = diversity.distinct_designs(diversity.radii_of(ga.population),
                                                            threshold=threshold, invariant=True)
        else:
            streams = np.random.SeedSequence(int(rng.integers(2**63))).spawn(count)
            results = [evolve(np.random.default_rng(s), params=ga_params, weights=weights, standardisation=table)
                       for s in streams]
            ga_set = Genotypes.concatenate([r.population[:1] for r in results])
            ga_fitness = np.array([r.fitness[0] for r in results])
            evaluations = sum(r.evaluations for r in results)
            population_designs = None
        ga_seconds = time.perf_counter() - start

        base = MapElitesParams(**options)
        params = MapElitesParams(**options, iterations=max(1, evaluations // (base.emitters * base.batch_size)))
        start = time.perf_counter()
        qd = map_elites(rng, params=params, weights=weights, standardisation=table)
        qd_seconds = time.perf_counter() - start
        grid = {"ranges": np.array(params.ranges), "cells": np.array(params.cells)}

        ga_desc = descriptor_values(profiles(ga_set), measures(ga_set), params.descriptors)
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
            row = diversity.summary(diversity.radii_of(qd.elites[chosen]), qd.objective[chosen], threshold=t)
            sweep.append({"threshold": t, **{k: row[k] for k in _SWEEP_KEYS}, **_ratios(ga_summary, row)})
        out["comparisons"][baseline] = {"ga": ga_summary, "map_elites": qd_summary,
                                        **_ratios(ga_summary, qd_summary), "trade_off": sweep}
        sets[baseline] = (ga_set, ga_fitness, qd.elites[picked], qd.objective[picked])
    return out, sets


_KEYS = ("mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant",
         "distinct_designs", "distinct_designs_invariant", "coverage", "evaluations")
_SWEEP_KEYS = ("vases", "mean_fitness", "mean_pairwise_difference", "mean_pairwise_difference_invariant")


def _average(per_seed: list[dict], trade_off: tuple[float, ...], count: int) -> dict:
    """Means over seeds of one baseline's comparison, its trade-off curve and the target.

    A threshold meets the target only where every seed's selection has ``count`` vases.
    """
    import numpy as np

    def mean(rows: list[dict], key: str) -> float:
        return float(np.mean([r[key] for r in rows]))

    average = {m: {k: mean([c[m] for c in per_seed], k) for k in _KEYS} for m in ("ga", "map_elites")}
    average["map_elites"]["archive_coverage"] = mean([c["map_elites"] for c in per_seed], "archive_coverage")
    ratios = _ratios(average["ga"], average["map_elites"])
    curve = []
    for j, t in enumerate(trade_off):
        row = {k: mean([c["trade_off"][j] for c in per_seed], k) for k in _SWEEP_KEYS}
        row = {"threshold": t, **row, **_ratios(average["ga"], row)}
        row["target_met_invariant"] = row["vases"] >= count and _met(row, "pairwise_difference_ratio_invariant")
        curve.append(row)
    return {
        **average,
        **ratios,
        "trade_off": curve,
        "target": {**TARGET,
                   "met": _met(ratios, "pairwise_difference_ratio"),
                   "met_invariant": _met(ratios, "pairwise_difference_ratio_invariant"),
                   "met_invariant_at_thresholds": [r["threshold"] for r in curve if r["target_met_invariant"]]},
    }


def _met(ratios: dict, difference_key: str) -> bool:
    return bool(ratios[difference_key] >= TARGET["pairwise_difference_ratio_at_least"]
                and ratios["fitness_ratio"] >= TARGET["fitness_ratio_at_least"])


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
@click.option("--seeds", default="1,2,3,4,5", show_default=True, help="Comma-separated seeds; one comparison per baseline each.")
@click.option("-k", "--count", type=click.IntRange(2, 1000), default=10, show_default=True, help="Vases per set.")
@click.option("--threshold", type=click.FloatRange(0), default=10.0, show_default=True,
              help="Selection threshold (orientation-invariant D) of the MAP-Elites set.")
@click.option("--generations", type=click.IntRange(1, 100_000), default=100, show_default=True, help="Generations of each GA run.")
@click.option("--emitter", type=click.Choice(["iso_line", "gaussian", "cma_me"]), default="iso_line", show_default=True)
@click.option("--descriptors", default=None, help="MAP-Elites behaviour descriptors, comma-separated [default: bulge,taper].")
@click.option("--baseline", "baselines", multiple=True, type=click.Choice(list(BASELINES)),
              help="GA baseline(s) to compare against; default both. "
                   "population: top vases of one run; runs: the best vase of each of --count runs.")
@click.option("--sheets", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Folder for a contact sheet of every set compared (seed, baseline, method).")
@clean_errors
def diversity(seeds: str, count: int, threshold: float, generations: int, emitter: str, descriptors: str | None,
              baselines: tuple[str, ...], sheets: Path | None) -> None:
    """Fitness and diversity of 10 vases: final-method GA against a MAP-Elites archive.

    \b
    Example:
      vaserender bench diversity --seeds 1,2,3
      vaserender bench diversity --baseline runs --seeds 1,2,3,4,5,6,7,8,9,10 --sheets outputs/diversity
    """
    from ._common import UsageError

    try:
        seed_list = tuple(int(s) for s in seeds.split(","))
    except ValueError:
        raise UsageError(f"--seeds must be comma-separated integers, got {seeds!r}") from None
    if any(s < 0 for s in seed_list):
        raise UsageError("--seeds must be >= 0")
    options = {"emitter": emitter}
    if descriptors is not None:
        options["descriptors"] = tuple(d.strip() for d in descriptors.split(",") if d.strip())
    try:
        from ..map_elites import MapElitesParams

        MapElitesParams(**options)
    except ValueError as err:
        raise UsageError(f"--descriptors: {err}") from None
    report = bench_diversity(seeds=seed_list, count=count, threshold=threshold, generations=generations,
                             map_elites=options, baselines=baselines or tuple(BASELINES), sheets=sheets)
    click.echo(json.dumps(report, indent=2, allow_nan=False))
