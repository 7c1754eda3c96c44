"""The original's published facts against this code (SPEC §10): ``vaserender reproduce``.

:func:`reproduce` measures every fact of SPEC §10 that needs no unpublished survey
data and returns one :class:`Row` per fact: the original's value, the measured one,
the criterion and whether the fact is reproduced by it. :func:`contact_sheets` draws
the converged table A design and the final method at several ``few_points`` weights,
the pictures by which the original showed them.

Readings of the original that are **our choice** (each row's ``criterion`` states its test):

* "Nearly every", "nearly always": at least 80 % of runs. "Rarely": at most 10 %.
* Table A's design: 5 characteristic points, no corner, the bottom edge leaning
  outward as it rises (``R_2 > R_1``: the base widens outward) and the top edge
  leaning outward (``R_50 > R_49``: a flared rim); these two are the edges of M7.
* The final method's orientation: SPEC §6's re-run, at most 4 of 20 with ``O < 0``
  on average and the best vase upright in at least 9 of 10 seeds.
* The ``few_points`` effect: the final method with the weight fixed (no random
  part); the mean ``N`` of the runs' best vases never rises as the weight rises and
  falls by at least one point from the lowest weight to the highest.
* The wide-vase effect: R-weighted balance is an orientation measure, so it shapes
  evolution only where the fitness holds the orientation score. The runs use table
  B's weights with the fitness ``S + O`` (the first method's), with and without the
  radius rule, and without it again at balance weight 0; the final method (``S``
  alone) without the rule is shown beside them. "Very wide": the median widest
  radius of the best vases is more than twice the limit. "A main cause": at balance
  weight 0 that median is less than half as large.
* The survey simulation "on table B.3's scores": those scores are not published;
  the known scores are table B's ``S + O`` of both views of random vases within the
  radius limit (30 vases, 60 items, as in a session of the original).
* "Evolved vases rarely have corners": the final populations of the final method
  (default ``few_points`` draw).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.stats import chi2_contingency

from vaserender import io
from vaserender.errors import ParameterError
from vaserender.core.calibration import viable_sample
from vaserender.core.evaluate import Evaluation, evaluate
from vaserender.core.genotype import Genotypes, sample
from vaserender.core.measures import MEASURE_VERSION, measures
from vaserender.core.profile import Profiles
from vaserender.core.scores import FINAL, FIRST, MAX_RADIUS, Standardisation, Weights
from vaserender.plots.archive import contact_sheet_image
from vaserender.search import diversity
from vaserender.search.ga import EvolutionParams, EvolutionResult, evolve
from vaserender.survey.protocol import SimulationParams, simulate

#: ``N`` of the original's 30 random smooth 5-point forms (SPEC §10).
ORIGINAL_N = {3: 6, 4: 3, 5: 14, 6: 6, 7: 1}
#: Share of random genotypes with at least one break: each of 3 breaks with probability 0.2.
BREAK_SHARE = 1 - 0.8**3
NEARLY_ALL = 0.8
RARELY = 0.1
#: SPEC §6's re-run of the final method: 2–4 of 20 with ``O < 0``; best upright in 10 of 10.
MOST_NEGATIVE_PER_20 = 4
BEST_UPRIGHT_SHARE = 0.9
SURVEY_SPEARMAN = 0.8
QUICK_NOTE = ("quick: fewer seeds, generations and samples than the full report (a smoke test; "
              "the figures are noisier and the criteria the same)")


@dataclass(frozen=True, kw_only=True)
class FidelityParams:
    """What the report measures over: evolution seeds and generations, sample sizes.

    ``few_points_weights`` are the fixed weights of the ``few_points`` row, ascending.
    """

    seeds: tuple[int, ...] = tuple(range(10))
    generations: int = 100
    smooth_vases: int = 2000
    break_vases: int = 100_000
    few_points_weights: tuple[float, ...] = (-0.9, 0.1, 0.8)
    survey_vases: int = 30
    survey_runs: int = 80
    sample_seed: int = 2012
    quick: bool = False

    def __post_init__(self) -> None:
        if len(self.seeds) < 2 or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ParameterError(f"seeds must be at least 2 distinct non-negative integers, got {list(self.seeds)}")
        if self.generations < 1:
            raise ParameterError(f"generations must be >= 1, got {self.generations}")
        w = self.few_points_weights
        if len(w) < 2 or any(b <= a for a, b in zip(w, w[1:])):
            raise ParameterError(f"few_points_weights must be at least 2 weights in ascending order, got {list(w)}")
        if self.smooth_vases < 100 or self.break_vases < 100:
            raise ParameterError("smooth_vases and break_vases must be at least 100")
        if self.survey_vases < 2 or self.survey_runs < 1:
            raise ParameterError("survey_vases must be >= 2 and survey_runs >= 1")

    @staticmethod
    def quick_run(seeds: Sequence[int] | None = None) -> "FidelityParams":
        """The smoke test's parameters: 3 seeds, 30 generations, smaller samples."""
        return FidelityParams(seeds=tuple(seeds) if seeds is not None else (0, 1, 2), generations=30,
                              smooth_vases=1000, break_vases=20_000, survey_runs=10, quick=True)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "seeds": list(self.seeds), "few_points_weights": list(self.few_points_weights)}


@dataclass(frozen=True, kw_only=True)
class Row:
    """One published fact: the original's value, the measured one, the criterion and the verdict.

    ``values`` holds the numbers behind ``measured`` (JSON-ready).
    """

    key: str
    fact: str
    published: str
    measured: str
    criterion: str
    reproduced: bool
    values: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "values": io.to_jsonable(dict(self.values))}


@dataclass(frozen=True, kw_only=True, eq=False)
class Reproduction:
    """The report (JSON-ready), its rows, and the runs the contact sheets show."""

    report: dict[str, Any]
    rows: tuple[Row, ...]
    table_a: tuple[EvolutionResult, ...]
    few_points: Mapping[float, tuple[EvolutionResult, ...]]


def runs(seeds: Sequence[int], *, weights: Weights, standardisation: Standardisation,
         **params: Any) -> tuple[EvolutionResult, ...]:
    """One GA run per seed with :class:`EvolutionParams` ``params``."""
    p = EvolutionParams(**params)
    return tuple(evolve(np.random.default_rng(s), params=p, weights=weights, standardisation=standardisation)
                 for s in seeds)


def best_of(results: Sequence[EvolutionResult]) -> Evaluation:
    """The records of the runs' best vases, one per run."""
    return Evaluation.concatenate([r.evaluation[0] for r in results])


def converged_design(profiles: Profiles, n_points: np.ndarray) -> dict[str, np.ndarray]:
    """Table A's design, test by test: name -> ``(n,)`` bool.

    ``five_points``: ``N = 5``; ``no_corners``: no break; ``base_widens_outward``: the
    bottom edge leans outward as it rises (``R_2 > R_1``); ``flared_rim``: the top edge
    leans outward (``R_50 > R_49``).
    """
    r = profiles.radius
    return {
        "five_points": np.asarray(n_points) == 5,
        "no_corners": ~profiles.corner.any(axis=1),
        "base_widens_outward": r[:, 1] > r[:, 0],
        "flared_rim": r[:, -1] > r[:, -2],
    }


def n_distribution(params: FidelityParams) -> Row:
    """``N`` of random smooth vases against the original's 30 forms: a chi-squared test.

    Both samples are pooled into ``N <= 3, 4, 5, >= 6`` so that every expected count of
    the original's row is at least 4.
    """
    rng = np.random.default_rng(params.sample_seed)
    count = params.smooth_vases
    g = Genotypes(x=rng.standard_normal((count, 5)), breaks=np.zeros((count, 3), np.int64))
    n = measures(g)["n_points"]
    ours = [int(np.sum(n <= 3)), int(np.sum(n == 4)), int(np.sum(n == 5)), int(np.sum(n >= 6))]
    theirs = [ORIGINAL_N[3], ORIGINAL_N[4], ORIGINAL_N[5], ORIGINAL_N[6] + ORIGINAL_N[7]]
    _, p, _, _ = chi2_contingency([ours, theirs])
    shares = {int(k): round(float(np.mean(n == k)), 4) for k in np.unique(n)}
    return Row(
        key="n_distribution", fact="characteristic points N of random smooth 5-point vases",
        published="N=3: 6, 4: 3, 5: 14, 6: 6, 7: 1 of 30 forms",
        measured=f"N<=3/4/5/>=6 shares {'/'.join(f'{v / count:.2f}' for v in ours)} of {count}; p = {p:.2f}",
        criterion="chi-squared test of the two samples (N pooled into <=3, 4, 5, >=6): p > 0.05",
        reproduced=bool(p > 0.05), values={"vases": count, "pooled": ours, "original_pooled": theirs,
                                           "share_by_n": shares, "p": float(p)})


def break_share(params: FidelityParams) -> Row:
    """Share of random genotypes with at least one break against ``1 - 0.8^3``."""
    g = sample(np.random.default_rng(params.sample_seed), params.break_vases)
    share = float((g.breaks != 0).any(axis=1).mean())
    se = float(np.sqrt(BREAK_SHARE * (1 - BREAK_SHARE) / params.break_vases))
    return Row(
        key="break_share", fact="share of random genotypes with at least one break",
        published=f"1 - 0.8^3 = {BREAK_SHARE:.1%}", measured=f"{share:.1%} of {params.break_vases}",
        criterion="within 3 standard errors of 48.8 %", reproduced=abs(share - BREAK_SHARE) <= 3 * se,
        values={"share": share, "vases": params.break_vases, "standard_error": se})


def table_a(results: Sequence[EvolutionResult], random_radii: np.ndarray) -> Row:
    """Table A's runs: the share whose best vase has the converged design (:func:`converged_design`).

    ``random_radii`` ``(k, 50)``: as many random viable vases, whose mean pairwise
    difference ``D`` is shown beside the best vases' (one design: much closer).
    """
    best = best_of(results)
    tests = converged_design(best.profiles, best.upright.raw["n_points"])
    every = np.logical_and.reduce(list(tests.values()))
    share = float(every.mean())
    d_best = diversity.mean_pairwise_difference(best.profiles.radius)
    d_random = diversity.mean_pairwise_difference(random_radii)
    return Row(
        key="table_a", fact="table A evolution (first method)",
        published="nearly every run converges to one design: 5 points, no corners, "
                  "a base widening outward and a flared rim",
        measured=f"{int(every.sum())} of {len(every)} best vases have the design; "
                 f"mean D between them {d_best:.1f} (random viable vases {d_random:.1f})",
        criterion=f"at least {NEARLY_ALL:.0%} of runs' best vases pass all four tests "
                  "(N = 5; no corner; R_2 > R_1; R_50 > R_49)",
        reproduced=share >= NEARLY_ALL,
        values={"share": share, "runs": len(every), **{k: float(v.mean()) for k, v in tests.items()},
                "mean_difference_best": d_best, "mean_difference_random": d_random})


def birkhoff_corners(results: Sequence[EvolutionResult]) -> Row:
    """Birkhoff-only evolution: the share of best vases with a corner."""
    best = best_of(results)
    corners = best.profiles.corner.any(axis=1)
    population = float(np.mean([r.evaluation.profiles.corner.any(axis=1).mean() for r in results]))
    return Row(
        key="birkhoff_corners", fact="Birkhoff-only evolution", published="nearly always gives corners",
        measured=f"{int(corners.sum())} of {len(corners)} best vases have corners "
                 f"({population:.0%} of the final populations)",
        criterion=f"at least {NEARLY_ALL:.0%} of runs' best vases have a corner",
        reproduced=float(corners.mean()) >= NEARLY_ALL,
        values={"share_best": float(corners.mean()), "share_population": population, "runs": len(corners)})


def wide_vases(*, constrained: Sequence[EvolutionResult], lifted: Sequence[EvolutionResult],
               no_balance: Sequence[EvolutionResult], final_lifted: Sequence[EvolutionResult]) -> Row:
    """The radius rule: widest radius of the best vases with it, without it, and without it at balance 0."""
    def median(results):
        return float(np.median(best_of(results).max_radius))

    kept, wide, flat, final = median(constrained), median(lifted), median(no_balance), median(final_lifted)
    within = bool((best_of(constrained).max_radius <= MAX_RADIUS).all())
    very_wide = wide > 2 * MAX_RADIUS
    balance_drives = flat < wide / 2
    return Row(
        key="wide_vases", fact="without the radius-2 rule", published="vases grow very wide (R-weighted balance is a main cause)",
        measured=f"median widest radius of the best vases: {kept:.2f} with the rule, {wide:.1f} without, "
                 f"{flat:.1f} without at balance weight 0 (final method without: {final:.1f})",
        criterion=f"table B, fitness S + O: without the rule the median is over {2 * MAX_RADIUS:g} (twice the limit) "
                  "and at balance weight 0 under half of that",
        reproduced=bool(within and very_wide and balance_drives),
        values={"median_max_radius": {"constrained": kept, "lifted": wide, "lifted_balance_0": flat,
                                      "final_method_lifted": final},
                "constrained_within_limit": within, "very_wide": bool(very_wide),
                "balance_a_main_cause": bool(balance_drives), "runs": len(lifted)})


def final_orientation(results: Sequence[EvolutionResult]) -> Row:
    """The final method's populations: how many have ``O < 0``, and is the best vase upright."""
    negative = np.array([int((r.evaluation.upright.orientation < 0).sum()) for r in results])
    size = len(results[0].population)
    best_upright = int(sum(bool(r.evaluation.upright.orientation[0] >= 0) for r in results))
    per_20 = float(negative.mean() * 20 / size)
    return Row(
        key="final_orientation", fact="final method: orientation",
        published="designs biased to the correct orientation (a re-run: 2-4 of 20 with O < 0, best upright in 10 of 10)",
        measured=f"{per_20:.1f} of 20 with O < 0 on average ({negative.min()}-{negative.max()}); "
                 f"best upright in {best_upright} of {len(results)}",
        criterion=f"on average at most {MOST_NEGATIVE_PER_20} of 20 with O < 0, and the best vase upright "
                  f"in at least {BEST_UPRIGHT_SHARE:.0%} of seeds",
        reproduced=bool(per_20 <= MOST_NEGATIVE_PER_20 and best_upright >= BEST_UPRIGHT_SHARE * len(results)),
        values={"negative_per_run": negative.tolist(), "negative_share": float(negative.sum() / (size * len(results))),
                "best_upright": best_upright, "runs": len(results)})


def few_points_effect(by_weight: Mapping[float, Sequence[EvolutionResult]]) -> Row:
    """Mean ``N`` of the best vases at each fixed ``few_points`` weight (ascending)."""
    weights = sorted(by_weight)
    mean_n = [float(best_of(by_weight[w]).upright.raw["n_points"].mean()) for w in weights]
    never_rises = all(b <= a for a, b in zip(mean_n, mean_n[1:]))
    falls = mean_n[0] - mean_n[-1] >= 1.0
    return Row(
        key="few_points", fact="few_points weight",
        published="low or negative weights give complex designs, high weights simple ones",
        measured="mean N of the best vases " + ", ".join(f"{n:.1f} at {w:g}" for w, n in zip(weights, mean_n)),
        criterion="final method at fixed weights: mean N never rises as the weight rises, "
                  "and falls by at least 1 from the lowest weight to the highest",
        reproduced=bool(never_rises and falls),
        values={"weights": weights, "mean_n": mean_n, "runs_per_weight": len(by_weight[weights[0]])})


def survey_recovery(params: FidelityParams, standardisation: Standardisation) -> Row:
    """SPEC §8's simulation on table B's scores of both views of random viable vases."""
    rng = np.random.default_rng(params.sample_seed)
    g, _ = viable_sample(rng, params.survey_vases)
    e = evaluate(g, weights=FINAL, standardisation=standardisation)
    truth = np.concatenate([e.upright.style + e.upright.orientation, e.inverted.style + e.inverted.orientation])
    result = simulate(truth, params=SimulationParams(runs=params.survey_runs), rng=rng)
    rho = result.spearman
    above = int((rho > SURVEY_SPEARMAN).sum())
    return Row(
        key="survey_recovery", fact="survey protocol, simulated",
        published="Spearman > 0.8 in all of 80 runs (on table B.3's scores)",
        measured=f"Spearman > 0.8 in {above} of {len(rho)} runs (min {rho.min():.2f}, median {np.median(rho):.2f}); "
                 f"{len(truth)} items, {result.trials.mean():.0f} trials a run",
        criterion="every run above 0.8, every run reaching the points' std of 4",
        reproduced=bool(above == len(rho) and result.reached.all()),
        values={"runs": len(rho), "above": above, "min": float(rho.min()), "median": float(np.median(rho)),
                "items": len(truth), "mean_trials": float(result.trials.mean())})


def evolved_corners(results: Sequence[EvolutionResult]) -> Row:
    """Share of the final method's evolved vases (whole final populations) with a corner."""
    corners = np.concatenate([r.evaluation.profiles.corner.any(axis=1) for r in results])
    share = float(corners.mean())
    return Row(
        key="evolved_corners", fact="evolved vases rarely have corners",
        published="only 13 of the evolved test designs did",
        measured=f"{int(corners.sum())} of {len(corners)} evolved vases ({share:.1%}); random genotypes: {BREAK_SHARE:.1%}",
        criterion=f"at most {RARELY:.0%} of the final method's final populations have a corner",
        reproduced=share <= RARELY, values={"share": share, "vases": len(corners)})


def reproduce(params: FidelityParams, *, standardisation: Standardisation | None = None) -> Reproduction:
    """Measure every fact; the report records measure version, seeds, parameters and versions."""
    start = time.perf_counter()
    table = io.load_standardisation() if standardisation is None else standardisation
    seeds, generations = params.seeds, params.generations
    common = {"seeds": seeds, "standardisation": table, "generations": generations}
    first = runs(weights=FIRST, method="first", **common)
    birkhoff = runs(weights=FIRST, method="birkhoff", **common)
    final = runs(weights=FINAL, method="final", **common)
    by_weight = {w: runs(weights=FINAL, method="final", few_points_base=w, few_points_spread=0.0, **common)
                 for w in params.few_points_weights}
    constrained = runs(weights=FINAL, method="first", **common)
    lifted = runs(weights=FINAL, method="first", max_radius=None, **common)
    no_balance = runs(weights=FINAL.replace(balance=0.0), method="first", max_radius=None, **common)
    final_lifted = runs(weights=FINAL, method="final", max_radius=None, **common)
    random_viable, _ = viable_sample(np.random.default_rng(params.sample_seed), len(seeds))

    rows = (
        n_distribution(params),
        break_share(params),
        table_a(first, diversity.radii_of(random_viable)),
        birkhoff_corners(birkhoff),
        wide_vases(constrained=constrained, lifted=lifted, no_balance=no_balance, final_lifted=final_lifted),
        final_orientation(final),
        few_points_effect(by_weight),
        survey_recovery(params, table),
        evolved_corners(final),
    )
    report = {
        "report": "vaserender reproduce: SPEC §10, the original's published facts against this code",
        "quick": params.quick,
        "note": QUICK_NOTE if params.quick else "full run",
        "measure_version": MEASURE_VERSION,
        "standardisation": {k: table.info.get(k) for k in ("measure_version", "genotypes", "seed")},
        "seeds": list(seeds),
        "parameters": {**params.to_dict(), "evolution": EvolutionParams(generations=generations).to_dict()},
        "software": io.software_versions(),
        "reproduced": sum(r.reproduced for r in rows),
        "facts": len(rows),
        "rows": [r.to_dict() for r in rows],
        "seconds": round(time.perf_counter() - start, 2),
    }
    return Reproduction(report=report, rows=rows, table_a=first, few_points=by_weight)


def contact_sheets(reproduction: Reproduction) -> dict[str, Any]:
    """File name -> PIL image: the table A runs' best vases, and the final method's per ``few_points`` weight."""
    a = reproduction.table_a
    best = Genotypes.concatenate([r.population[:1] for r in a])
    labels = [f"seed {s}\nN {int(r.evaluation.upright.raw['n_points'][0])}"
              for s, r in zip(reproduction.report["seeds"], a)]
    sheets = {"table-a.png": contact_sheet_image(best, labels, columns=min(len(a), 10),
                                                 title="table A (first method): the best vase of each run")}
    by_weight = reproduction.few_points
    weights = sorted(by_weight)
    columns = len(by_weight[weights[0]])
    vases, labels = [], []
    for w in weights:
        for s, r in zip(reproduction.report["seeds"], by_weight[w]):
            vases.append(r.population[:1])
            labels.append(f"few_points {w:g}, seed {s}\nN {int(r.evaluation.upright.raw['n_points'][0])}")
    sheets["few-points.png"] = contact_sheet_image(
        Genotypes.concatenate(vases), labels, columns=columns,
        title="final method: the best vase of each run, one row per few_points weight (" +
              ", ".join(f"{w:g}" for w in weights) + ")")
    return sheets
