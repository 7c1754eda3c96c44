"""Quality-diversity evolution: a MAP-Elites archive of good, mutually different vases.

The final method of SPEC §6 converges on one design; here a ``ribs`` (pyribs)
``GridArchive`` keeps the best vase of every cell of a grid over behaviour
descriptors that a person sees as different shapes (:data:`DESCRIPTORS`), so a run
returns a whole range of good designs. Objective = the style score ``S`` under any
weights, with the −40 radius constraint; vases that break the constraint never
reach the output. Orientation is handled as in the final method: each proposal is
turned over with probability ``flip`` and scored (one record, both views); then, if
its orientation score is negative, it is turned over with probability
``orientation_flip`` without being measured again: its views swap, so it keeps its
style score (SPEC §4, §6). The archive stores the vase the way up it ends, with the
descriptors of that way up (``taper`` and ``widest_height`` change with a flip).

**Our reading** of the final method's pool-wide rule here: in the GA the pool is the
children plus the parents, who compete for their places again every generation and
so meet the rule again. In MAP-Elites an elite never competes again for its cell (it
is only replaced by a better proposal for that cell); the pool of one step is the
batch of proposals, so the rule applies to every proposal, including those that copy
an elite unchanged. The rule and its code are the GA's (:func:`~vaserender.search.ga.turn_negative`).

Solutions (the emitters' space) have 8 real genes: the 5 genes ``x`` and one gene
``u_k`` per break (**our choice** of mapping, :func:`decode`):

* ``u_k < 0``: no break (0);
* ``0 <= u_k <= 1``: the node ``low_k + min(floor(16 u_k), 15)``, i.e. the 16 nodes of
  the break's range split ``[0, 1]`` into equal bins (``low = 2, 18, 34``).

Break genes are bounded to ``[-1, 1]``; :func:`encode` writes no break as ``-0.5``
and node ``b`` as the centre of its bin, ``(b - low + 0.5) / 16``, so
``decode(encode(g)) == g``. Emitter noise thus moves, adds and removes breaks.

One run is a pure function of its parameters and a ``numpy.random.Generator``; the
emitters' and the archive's seeds are drawn from a ``numpy.random.SeedSequence``
seeded by that generator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from vaserender.errors import ParameterError
from vaserender.search import diversity
from vaserender.search.ga import check_probabilities, flip_some, turn_negative
from vaserender.core.evaluate import Evaluation, evaluate
from vaserender.core.genotype import BREAK_LOW, BREAK_SPAN, N_BREAKS, N_GENES, Genotypes, sample
from vaserender.core.profile import Profiles
from vaserender.core.scores import RADIUS_PENALTY, Standardisation, Weights

SOLUTION_DIM = N_GENES + N_BREAKS
_BINS = BREAK_SPAN + 1  # nodes per break range
NO_BREAK_GENE = -0.5
EMITTERS = ("iso_line", "gaussian", "cma_me")


@dataclass(frozen=True, kw_only=True)
class Descriptor:
    """A behaviour descriptor: ``compute(profiles, raw measures) -> (n,)``, its default grid."""

    name: str
    compute: Callable[[Profiles, Mapping[str, np.ndarray]], np.ndarray]
    low: float
    high: float
    cells: int
    description: str


_END_NODES = 12  # nodes at each end of the 50 that count as "ends" for the bulge


def _widest_height(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    widest = np.argmax(p.radius, axis=1)
    return np.take_along_axis(p.height, widest[:, None], axis=1)[:, 0] / p.height[:, -1]


def _rim_to_base(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.log2(p.radius[:, -1] / p.radius[:, 0])


def _bulge(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    middle = p.radius[:, _END_NODES:-_END_NODES].mean(axis=1)
    ends = np.concatenate([p.radius[:, :_END_NODES], p.radius[:, -_END_NODES:]], axis=1).mean(axis=1)
    return middle - ends


def _taper(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    half = p.radius.shape[1] // 2
    return p.radius[:, half:].mean(axis=1) - p.radius[:, :half].mean(axis=1)


def _n_points(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.asarray(raw["n_points"], dtype=np.float64)


def _corners(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    return p.corner.sum(axis=1).astype(np.float64)


def _mean_radius(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    return p.radius.mean(axis=1)


def _fullness(p: Profiles, raw: Mapping[str, np.ndarray]) -> np.ndarray:
    return p.radius.mean(axis=1) / p.radius.max(axis=1)


#: The descriptors a run can use, by name. Values outside a range fall in the edge cell.
DESCRIPTORS: dict[str, Descriptor] = {
    d.name: d
    for d in (
        Descriptor(name="bulge", compute=_bulge, low=-0.65, high=0.65, cells=12,
                   description="mean radius of the middle 26 nodes minus that of the 12 at each end "
                   "(positive: a bellied vase; negative: a waisted one)"),
        Descriptor(name="taper", compute=_taper, low=-0.85, high=0.85, cells=12,
                   description="mean radius of the upper 25 nodes minus that of the lower 25 "
                   "(positive: wider at the top; negative: wider at the base)"),
        Descriptor(name="widest_height", compute=_widest_height, low=0.0, high=1.0, cells=12,
                   description="height of the widest node as a fraction of the vase's height (0 base, 1 rim)"),
        Descriptor(name="rim_to_base", compute=_rim_to_base, low=-2.0, high=2.0, cells=12,
                   description="log2 of rim radius over base radius (negative: narrow mouth; positive: flared)"),
        Descriptor(name="n_points", compute=_n_points, low=1.5, high=12.5, cells=11,
                   description="number of characteristic points N (SPEC §3), one cell per value"),
        Descriptor(name="corners", compute=_corners, low=-0.5, high=3.5, cells=4,
                   description="number of corners (breaks): 0 is a smooth vase"),
        Descriptor(name="mean_radius", compute=_mean_radius, low=0.5, high=2.0, cells=12,
                   description="mean radius of the 50 nodes: a slim vase (low) or a stout one (high), height being fixed"),
        Descriptor(name="fullness", compute=_fullness, low=0.25, high=1.0, cells=10,
                   description="mean radius over widest radius (low: a slim vase with a bulge; 1: a cylinder)"),
    )
}
#: Over valid random profiles (maximum radius <= 2), taper is the second principal
#: mode (correlation 0.998; 31 % of their variance) and bulge follows the first (0.75;
#: 47 %), so cells far apart hold vases far apart in ``D``; a selection from this grid
#: keeps more fitness at a given diversity than one from widest_height x rim_to_base
#: (``vaserender bench diversity``).
DEFAULT_DESCRIPTORS = ("bulge", "taper")


@dataclass(frozen=True, kw_only=True)
class MapElitesParams:
    """Parameters of one MAP-Elites run.

    ``cells`` and ``ranges`` default to each descriptor's own. Each iteration every
    emitter proposes ``batch_size`` vases (each measured once: one evaluation, one record
    for both views); the first batch of every emitter is random genotypes (SPEC §1).
    ``sigma`` is the isotropic mutation (``iso_sigma`` of the iso+line emitter,
    ``sigma`` of the Gaussian one, ``sigma0`` of CMA-ME); ``line_sigma`` is the
    iso+line emitter's step along the line between two elites.
    """

    descriptors: tuple[str, ...] = DEFAULT_DESCRIPTORS
    cells: tuple[int, ...] | None = None
    ranges: tuple[tuple[float, float], ...] | None = None
    emitter: str = "iso_line"
    emitters: int = 4
    batch_size: int = 25
    iterations: int = 60
    sigma: float = 0.1
    line_sigma: float = 0.3
    flip: float = 0.2
    orientation_flip: float = 0.5

    def __post_init__(self) -> None:
        names = tuple(self.descriptors)
        if not names:
            raise ParameterError("at least one descriptor is needed")
        unknown = [n for n in names if n not in DESCRIPTORS]
        if unknown:
            raise ParameterError(f"unknown descriptor {unknown[0]!r}; choose from {', '.join(DESCRIPTORS)}")
        if len(set(names)) != len(names):
            raise ParameterError(f"descriptors repeat: {', '.join(names)}")
        object.__setattr__(self, "descriptors", names)
        cells = self.cells if self.cells is not None else tuple(DESCRIPTORS[n].cells for n in names)
        cells = tuple(int(c) for c in cells)
        if len(cells) != len(names) or any(c < 1 for c in cells):
            raise ParameterError(f"cells must be {len(names)} positive integers (one per descriptor), got {list(cells)}")
        if int(np.prod(cells)) > 1_000_000:
            raise ParameterError(f"the grid has {int(np.prod(cells))} cells; at most 1,000,000")
        ranges = self.ranges if self.ranges is not None else tuple((DESCRIPTORS[n].low, DESCRIPTORS[n].high) for n in names)
        ranges = tuple((float(lo), float(hi)) for lo, hi in ranges)
        if len(ranges) != len(names) or not all(np.isfinite([lo, hi]).all() and lo < hi for lo, hi in ranges):
            raise ParameterError(f"ranges must be {len(names)} finite (low, high) pairs with low < high, got {list(ranges)}")
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "ranges", ranges)
        if self.emitter not in EMITTERS:
            raise ParameterError(f"unknown emitter {self.emitter!r}; choose one of {', '.join(EMITTERS)}")
        if self.emitters < 1 or self.batch_size < 1 or self.iterations < 1:
            raise ParameterError("emitters, batch_size and iterations must be >= 1")
        if not (self.sigma > 0 and self.line_sigma >= 0):
            raise ParameterError(f"sigma must be > 0 and line_sigma >= 0, got {self.sigma}, {self.line_sigma}")
        check_probabilities(self, ("flip", "orientation_flip"))

    @property
    def evaluations(self) -> int:
        """Vases scored by a run: ``iterations * emitters * batch_size``."""
        return self.iterations * self.emitters * self.batch_size

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "descriptors": list(self.descriptors), "cells": list(self.cells),
                "ranges": [list(r) for r in self.ranges], "evaluations": self.evaluations}


@dataclass(frozen=True, kw_only=True, eq=False)
class MapElitesResult:
    """The archive's elites (best first) and the run's history.

    Attributes:
        elites: ``(k,)`` genotypes, one per filled cell, upright as scored.
        evaluation: the record of each elite (one vase, two views), upright as in ``elites``.
        objective: ``(k,)`` constrained style score of each.
        descriptors: ``(k, d)`` descriptor values.
        cell: ``(k,)`` flat cell index (row-major over ``params.cells``).
        history: per iteration ``coverage``, ``best`` and ``qd_score`` (``(iterations,)``).
    """

    elites: Genotypes
    evaluation: Evaluation
    objective: np.ndarray
    descriptors: np.ndarray
    cell: np.ndarray
    weights: Weights
    params: MapElitesParams
    evaluations: int
    history: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def orientation(self) -> np.ndarray:
        """``(k,)`` orientation score of each elite, upright as stored."""
        return self.evaluation.upright.orientation

    @property
    def cells(self) -> int:
        return int(np.prod(self.params.cells))

    @property
    def coverage(self) -> float:
        """Fraction of the grid's cells holding an elite."""
        return len(self.elites) / self.cells

    @property
    def qd_score(self) -> float:
        """Sum over elites of ``objective - RADIUS_PENALTY`` (every elite adds a positive amount)."""
        return float((self.objective - RADIUS_PENALTY).sum())

    def grid_index(self) -> np.ndarray:
        """``(k, d)`` grid coordinates of each elite's cell."""
        return np.stack(np.unravel_index(self.cell, self.params.cells), axis=1)

    def objective_grid(self, dims: tuple[int, int] = (0, 1)) -> np.ndarray:
        """Best objective per cell over two descriptors, ``(cells[a], cells[b])``; NaN where empty.

        Other descriptors are maximised over. For one descriptor the result is ``(cells, 1)``.
        """
        d = len(self.params.cells)
        dims = tuple(dims) if d > 1 else (0, 0)
        if len(dims) != 2 or not all(0 <= a < d for a in dims) or (d > 1 and dims[0] == dims[1]):
            raise ValueError(f"dims must be two different descriptor positions in 0..{d - 1}, got {dims}")
        a, b = dims
        shape = (self.params.cells[a], self.params.cells[b] if d > 1 else 1)
        grid = np.full(shape, -np.inf)
        idx = self.grid_index()
        cols = idx[:, b] if d > 1 else np.zeros(len(idx), dtype=np.int64)
        np.maximum.at(grid, (idx[:, a], cols), self.objective)
        return np.where(np.isfinite(grid), grid, np.nan)

    def records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per elite, best first: genotype, objective, descriptors, cell."""
        names = self.params.descriptors
        grid = self.grid_index()
        rows = []
        for rank, (rec, obj, orient, desc, cell, coords) in enumerate(
            zip(self.elites.records(), self.objective, self.orientation, self.descriptors, self.cell, grid)
        ):
            rows.append({
                **rec,
                "rank": rank,
                "fitness": float(obj),
                "orientation_score": float(orient),
                "descriptors": {n: float(v) for n, v in zip(names, desc)},
                "cell": int(cell),
                "cell_index": [int(c) for c in coords],
            })
        return rows


def encode(genotypes: Genotypes) -> np.ndarray:
    """``(n, 8)`` solutions: the 5 genes, then one gene per break (see the module docstring)."""
    b = genotypes.breaks
    u = np.where(b != 0, (b - BREAK_LOW + 0.5) / _BINS, NO_BREAK_GENE)
    return np.concatenate([genotypes.x, u], axis=1)


def decode(solutions: np.ndarray) -> Genotypes:
    """Genotypes of ``(n, 8)`` solutions; break gene ``u < 0`` is no break, else bin ``floor(16 u)``."""
    s = np.asarray(solutions, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != SOLUTION_DIM:
        raise ValueError(f"solutions must have shape (n, {SOLUTION_DIM}), got {s.shape}")
    u = s[:, N_GENES:]
    if not np.isfinite(u).all():
        raise ValueError("break genes must be finite")
    node = BREAK_LOW + np.clip(np.floor(u * _BINS), 0, BREAK_SPAN).astype(np.int64)
    return Genotypes(x=s[:, :N_GENES], breaks=np.where(u < 0, 0, node))


def descriptor_values(p: Profiles, raw: Mapping[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    """``(n, d)`` values of the named descriptors of 50-node profiles and their raw measures."""
    return np.stack([DESCRIPTORS[n].compute(p, raw) for n in names], axis=1)


def archive_values(scores: Evaluation, descriptors: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(objective (n,), descriptors (n, d))`` of vases' records, upright as stored.

    The objective is the style score with the radius constraint (the final method's fitness).
    """
    return scores.fitness("final"), descriptor_values(scores.profiles, scores.upright.raw, descriptors)


def _seeds(rng: np.random.Generator, count: int) -> list[int]:
    """``count`` independent integer seeds from a SeedSequence drawn from ``rng``."""
    root = np.random.SeedSequence([int(v) for v in rng.integers(0, 2**32, size=4, dtype=np.uint64)])
    return [int(child.generate_state(1, dtype=np.uint64)[0]) for child in root.spawn(count)]


def _make_emitters(archive, params: MapElitesParams, rng: np.random.Generator, seeds: list[int]) -> list:
    from ribs.emitters import EvolutionStrategyEmitter, GaussianEmitter, IsoLineEmitter

    bounds = [(None, None)] * N_GENES + [(-1.0, 1.0)] * N_BREAKS
    out = []
    for seed in seeds:
        initial = encode(sample(rng, params.batch_size))
        if params.emitter == "iso_line":
            e = IsoLineEmitter(archive, iso_sigma=params.sigma, line_sigma=params.line_sigma,
                               initial_solutions=initial, bounds=bounds, batch_size=params.batch_size, seed=seed)
        elif params.emitter == "gaussian":
            e = GaussianEmitter(archive, sigma=params.sigma, initial_solutions=initial, bounds=bounds,
                                batch_size=params.batch_size, seed=seed)
        else:
            e = EvolutionStrategyEmitter(archive, x0=initial[0], sigma0=params.sigma, ranker="2imp",
                                         bounds=bounds, batch_size=params.batch_size, seed=seed)
        out.append(e)
    return out


def map_elites(
    rng: np.random.Generator,
    *,
    params: MapElitesParams,
    weights: Weights,
    standardisation: Standardisation,
) -> MapElitesResult:
    """Run MAP-Elites for ``params.iterations`` iterations; returns the valid elites, best first."""
    from ribs.archives import GridArchive

    seeds = _seeds(rng, params.emitters + 1)
    # ``corrected``: the vase was turned after it was measured, so its record is the other view's.
    archive = GridArchive(solution_dim=SOLUTION_DIM, dims=params.cells, ranges=params.ranges, seed=seeds[0],
                          extra_fields={"corrected": ((), np.bool_)})
    emitters = _make_emitters(archive, params, rng, seeds[1:])
    history: dict[str, list[float]] = {"coverage": [], "best": [], "qd_score": []}
    evaluations = 0
    for _ in range(params.iterations):
        asked = [np.asarray(e.ask(), dtype=np.float64) for e in emitters]
        solutions = np.concatenate(asked)
        n = len(solutions)
        g = decode(solutions)
        turned = rng.random(n) < params.flip
        g = flip_some(g, turned)
        g, records, corrected = turn_negative(
            rng, g, evaluate(g, weights=weights, standardisation=standardisation), params.orientation_flip)
        fit, desc = archive_values(records, params.descriptors)
        # The archive keeps each vase the way up it ends; unturned rows keep their genes.
        solutions = np.where((turned ^ corrected)[:, None], encode(g), solutions)
        evaluations += n
        add_info = archive.add(solution=solutions, objective=fit, measures=desc, corrected=corrected)
        start = 0
        for e, part in zip(emitters, asked):
            end = start + len(part)
            e.tell(solutions[start:end], fit[start:end], desc[start:end],
                   {k: v[start:end] for k, v in add_info.items()})
            start = end
        valid = archive.data("objective") > RADIUS_PENALTY
        objective = archive.data("objective")[valid]
        history["coverage"].append(float(valid.sum() / archive.cells))
        history["best"].append(float(objective.max()) if objective.size else float(RADIUS_PENALTY))
        history["qd_score"].append(float((objective - RADIUS_PENALTY).sum()))

    data = archive.data(["solution", "objective", "measures", "index", "corrected"])
    keep = data["objective"] > RADIUS_PENALTY
    order = np.lexsort((data["index"][keep], -data["objective"][keep]))  # best first, ties by cell
    elites = decode(data["solution"][keep][order])
    corrected = data["corrected"][keep][order].astype(bool)
    # The records as scored: a corrected elite was measured the other way up.
    scores = evaluate(flip_some(elites, corrected), weights=weights, standardisation=standardisation).turned(corrected)
    return MapElitesResult(
        elites=elites,
        evaluation=scores,
        objective=data["objective"][keep][order].astype(np.float64),
        descriptors=data["measures"][keep][order].astype(np.float64),
        cell=data["index"][keep][order].astype(np.int64),
        weights=weights,
        params=params,
        evaluations=evaluations,
        history={k: np.array(v) for k, v in history.items()},
    )


def select(result: MapElitesResult, *, count: int, threshold: float = diversity.SIMILARITY_THRESHOLD,
           invariant: bool = True) -> np.ndarray:
    """Indices into ``result.elites`` of the ``count`` best mutually different elites, best first.

    ``invariant`` (default) compares vases in both orientations, so an elite and its
    upside-down copy (which sit in mirrored cells) are never both picked.
    """
    return diversity.select_diverse(
        diversity.radii_of(result.elites), result.objective, count=count, threshold=threshold, invariant=invariant
    )


def map_elites_population(
    rng: np.random.Generator,
    *,
    weights: Weights,
    standardisation: Standardisation,
    params: MapElitesParams = MapElitesParams(),
    count: int | None = None,
    threshold: float = diversity.SIMILARITY_THRESHOLD,
) -> tuple[Genotypes, list[dict[str, Any]]]:
    """A MAP-Elites source of vases for a dataset: genotypes and JSON-ready records.

    Runs :func:`map_elites`; with ``count``, keeps the ``count`` best elites that are
    mutually at least ``threshold`` apart (fewer if the archive holds fewer), else
    every elite. Records carry ``id``, ``x``, ``breaks``, ``source`` ("map-elites"),
    ``rank``, ``fitness``, ``orientation_score``, ``descriptors`` and ``cell``.
    """
    result = map_elites(rng, params=params, weights=weights, standardisation=standardisation)
    rows = result.records()
    index = np.arange(len(rows)) if count is None else select(result, count=count, threshold=threshold)
    records = []
    for rank, i in enumerate(index):
        records.append({**rows[int(i)], "rank": rank, "archive_rank": int(i), "source": "map-elites"})
    return result.elites[index], records
