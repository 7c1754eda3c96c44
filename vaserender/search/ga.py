"""The evolutionary search of SPEC §6: the first and final methods and Birkhoff-only.

Every vase is scored once, by :func:`vaserender.core.evaluate.evaluate`, and carries
that record (both views) for as long as it lives in the population.

Orientation, as this module reads SPEC §6:

* **final**: fitness is the style score alone. Each child is flipped with probability
  ``flip`` before it is scored (a mutation: it is then a new vase, measured as
  stored). After scoring, *every* member of the pool (the children and the parents
  that joined them) whose orientation score is negative is turned over with
  probability ``orientation_flip``. A turned vase is not measured again: its record's
  two views swap, so it keeps its style score and its orientation score becomes the
  other view's. Parents meet this rule again every generation, so nearly the whole
  population ends up right way up.
* **first**: fitness is ``S + O``, so selection itself prefers the better way up, and
  the original leaves orientation to mutation: only the child flip, no correction.
* **birkhoff**: fitness is ``M1`` (modified), which does not depend on orientation;
  only the child flip, no correction.

One run is a pure function of its parameters and a ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from vaserender.errors import ParameterError
from vaserender.core.evaluate import FITNESS, Evaluation, evaluate
from vaserender.core.genotype import BREAK_LOW, BREAK_SPAN, N_GENES, Genotypes, random_break_values, sample
from vaserender.core.scores import MAX_RADIUS, Standardisation, Weights

METHODS = FITNESS


def check_probabilities(params: object, names: tuple[str, ...]) -> None:
    """Raise :class:`ParameterError` naming the first attribute of ``params`` outside [0, 1]."""
    for name in names:
        p = getattr(params, name)
        if not 0.0 <= p <= 1.0:
            raise ParameterError(f"{name} is a probability, got {p}")


@dataclass(frozen=True, kw_only=True)
class EvolutionParams:
    """Parameters of one run, with the published defaults.

    ``penalty`` is how a candidate similar to an already chosen one is demoted:
    ``"scaled"`` subtracts ``(threshold - D) / threshold`` (the final method),
    ``"linear"`` subtracts ``threshold - D`` (the first method). ``None`` picks the
    method's own rule. ``few_points_base`` ``None`` takes the weight table's value.
    ``flip`` is the chance to flip each child before scoring; ``orientation_flip`` the
    final method's chance to turn over a pool member with ``O < 0`` after scoring.
    ``max_radius`` is the radius rule's limit (a wider vase scores −40); ``None`` lifts
    the rule, to study what it prevents.
    """

    method: str = "final"
    population: int = 20
    children_per_parent: int = 3
    generations: int = 100
    gene_mutation: float = 0.2
    break_toggle: float = 0.05
    break_move: float = 0.2
    flip: float = 0.2
    orientation_flip: float = 0.5
    similarity_threshold: float = 10.0
    penalty: str | None = None
    few_points_base: float | None = None
    few_points_spread: float = 1 / 12
    max_radius: float | None = MAX_RADIUS

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ParameterError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        if self.population < 2:
            raise ParameterError(f"population must be at least 2, got {self.population}")
        if self.children_per_parent < 1 or self.generations < 0:
            raise ParameterError("children_per_parent must be >= 1 and generations >= 0")
        check_probabilities(self, ("gene_mutation", "break_toggle", "break_move", "flip", "orientation_flip"))
        if not self.similarity_threshold >= 0:
            raise ParameterError(f"similarity_threshold must be >= 0, got {self.similarity_threshold}")
        if self.penalty not in (None, "scaled", "linear"):
            raise ParameterError(f"penalty must be 'scaled' or 'linear', got {self.penalty!r}")
        if not self.few_points_spread >= 0:
            raise ParameterError(f"few_points_spread must be >= 0, got {self.few_points_spread}")
        if self.max_radius is not None and not self.max_radius > 0:
            raise ParameterError(f"max_radius must be > 0 (or None to lift the rule), got {self.max_radius}")

    @property
    def evaluations(self) -> int:
        """Vases one run scores: the initial population, then its children every generation."""
        return self.population * (1 + self.generations * self.children_per_parent)

    @property
    def penalty_rule(self) -> str:
        return self.penalty or ("linear" if self.method == "first" else "scaled")

    def to_dict(self) -> dict:
        return {**asdict(self), "penalty": self.penalty_rule}


@dataclass(frozen=True, kw_only=True, eq=False)
class EvolutionResult:
    """The final population (best first) and the run's history.

    Attributes:
        population: the last generation, sorted by fitness, best first.
        evaluation: the record of each, same order, upright as in ``population``.
        fitness: ``(population,)`` fitness of each, same order.
        best, mean: ``(generations + 1,)`` best and mean fitness per generation (0 = initial).
        weights: the weights actually used (with the drawn ``few_points`` weight).
    """

    population: Genotypes
    evaluation: Evaluation
    fitness: np.ndarray
    best: np.ndarray
    mean: np.ndarray
    weights: Weights
    params: EvolutionParams
    evaluations: int = field(default=0)


def run_weights(weights: Weights, params: EvolutionParams, rng: np.random.Generator) -> Weights:
    """The weights of one run: for the final method, ``few_points`` is base + spread·N(0,1)."""
    if params.method != "final":
        return weights
    base = weights.get("few_points") if params.few_points_base is None else params.few_points_base
    return weights.replace(few_points=float(base + params.few_points_spread * rng.standard_normal()))


def crossover(
    rng: np.random.Generator, first: Genotypes, second: Genotypes
) -> Genotypes:
    """Splice: gene ``g`` (1..5) comes from ``first`` where ``u·g > 1.5``, else ``second``.

    Each break follows the gene of its control point (genes 2, 3, 4).
    """
    u = rng.random(len(first))
    from_first = u[:, None] * np.arange(1, N_GENES + 1) > 1.5
    x = np.where(from_first, first.x, second.x)
    breaks = np.where(from_first[:, 1:4], first.breaks, second.breaks)
    return Genotypes(x=x, breaks=breaks)


def mutate(rng: np.random.Generator, g: Genotypes, params: EvolutionParams) -> Genotypes:
    """Gaussian gene mutation, breaks toggled or moved (wrapping inside their range)."""
    n = len(g)
    x = g.x + rng.standard_normal((n, N_GENES)) * (rng.random((n, N_GENES)) < params.gene_mutation)
    breaks = g.breaks.copy()
    toggle = rng.random((n, 3)) < params.break_toggle
    fresh = random_break_values(rng, (n, 3))
    move = (rng.random((n, 3)) < params.break_move) & (breaks != 0) & ~toggle
    step = np.round(rng.standard_normal((n, 3))).astype(np.int64)
    moved = BREAK_LOW + (breaks - BREAK_LOW + step) % (BREAK_SPAN + 1)
    breaks = np.where(move, moved, breaks)
    breaks = np.where(toggle, np.where(breaks == 0, fresh, 0), breaks)
    return Genotypes(x=x, breaks=breaks)


def flip_some(g: Genotypes, which: np.ndarray) -> Genotypes:
    """Flip the genotypes where ``which`` (``(n,)`` bool) is True."""
    flipped = g.flip()
    return Genotypes(
        x=np.where(which[:, None], flipped.x, g.x), breaks=np.where(which[:, None], flipped.breaks, g.breaks)
    )


def turn_negative(
    rng: np.random.Generator, g: Genotypes, scores: Evaluation, probability: float
) -> tuple[Genotypes, Evaluation, np.ndarray]:
    """Turn over each vase with ``O < 0`` with ``probability``; its record's views swap (SPEC §6).

    Returns the vases as now stored, their records (a turned vase keeps its style
    values) and the ``(n,)`` bool mask of the turned ones.
    """
    turn = (scores.upright.orientation < 0) & (rng.random(len(g)) < probability)
    return flip_some(g, turn), scores.turned(turn), turn


def select(
    fitness: np.ndarray, radii: np.ndarray, *, count: int, threshold: float, rule: str
) -> np.ndarray:
    """Greedy elitist selection with a similarity penalty; returns ``count`` indices.

    Args:
        fitness: ``(k,)`` scores of the pool.
        radii: ``(k, 50)`` embryology-normalised radii; ``D`` is their L1 distance.
    """
    score = fitness.astype(np.float64).copy()
    open_ = np.ones(len(score), dtype=bool)
    chosen = []
    for _ in range(count):
        i = int(np.argmax(np.where(open_, score, -np.inf)))
        chosen.append(i)
        open_[i] = False
        d = np.abs(radii - radii[i]).sum(axis=1)
        near = open_ & (d < threshold)
        drop = (threshold - d) if rule == "linear" else (threshold - d) / max(threshold, 1e-300)
        score = np.where(near, score - drop, score)
    return np.array(chosen, dtype=np.int64)


def evolve(
    rng: np.random.Generator,
    *,
    params: EvolutionParams,
    weights: Weights,
    standardisation: Standardisation,
    initial: Genotypes | None = None,
) -> EvolutionResult:
    """Run the GA for ``params.generations`` generations from ``initial`` (or a random population)."""
    weights = run_weights(weights, params, rng)
    pop = sample(rng, params.population) if initial is None else initial
    if len(pop) != params.population:
        raise ValueError(f"initial population has {len(pop)} vases, expected {params.population}")
    scores = evaluate(pop, weights=weights, standardisation=standardisation)
    fit = scores.fitness(params.method, limit=params.max_radius)
    best, mean = [fit.max()], [fit.mean()]
    evaluations = len(pop)
    n_children = params.children_per_parent * params.population
    for _ in range(params.generations):
        first = rng.integers(params.population, size=n_children)
        second = (first + rng.integers(1, params.population, size=n_children)) % params.population
        children = crossover(rng, pop[first], pop[second])
        children = mutate(rng, children, params)
        children = flip_some(children, rng.random(n_children) < params.flip)
        child_scores = evaluate(children, weights=weights, standardisation=standardisation)
        evaluations += n_children
        pool = Genotypes.concatenate([children, pop])
        pool_scores = Evaluation.concatenate([child_scores, scores])
        if params.method == "final":
            pool, pool_scores, _ = turn_negative(rng, pool, pool_scores, params.orientation_flip)
        pool_fit = pool_scores.fitness(params.method, limit=params.max_radius)
        keep = select(
            pool_fit,
            pool_scores.profiles.radius,
            count=params.population,
            threshold=params.similarity_threshold,
            rule=params.penalty_rule,
        )
        pop, scores, fit = pool[keep], pool_scores[keep], pool_fit[keep]
        best.append(fit.max())
        mean.append(fit.mean())
    order = np.argsort(-fit, kind="stable")
    return EvolutionResult(
        population=pop[order],
        evaluation=scores[order],
        fitness=fit[order],
        best=np.array(best),
        mean=np.array(mean),
        weights=weights,
        params=params,
        evaluations=evaluations,
    )
