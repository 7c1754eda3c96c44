"""A job's vases: its sources expanded, in order, with what each source contributed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vaserender import io
from vaserender.errors import JobError, UnsafeIdError
from vaserender.core.genotype import Genotypes, sample
from vaserender.data.job import Expansion, JobSpec, source_seed
from vaserender.search.ga import EvolutionParams, evolve
from vaserender.search.map_elites import MapElitesParams, map_elites_population


def expand_sources(spec: JobSpec, *, base: Path) -> Expansion:
    """The vases of every source in order; a vase already taken by an earlier source is skipped."""
    table = io.load_standardisation()
    ids: list[str] = []
    sources: list[str] = []
    parts: list[Genotypes] = []
    provenance = []
    seen: set[str] = set()
    folded: dict[str, str] = {}  # ids by their case-folded form: two must not share a file

    def take(kind: str, gids: list[str], g: Genotypes, limit: int) -> int:
        taken = 0
        keep = []
        for i, gid in enumerate(gids):
            if taken >= limit:
                break
            if gid in seen:
                continue
            other = folded.setdefault(gid.casefold(), gid)
            if other != gid:
                raise UnsafeIdError(f"source {len(provenance)} ({kind}): vase id {gid!r} differs from {other!r} "
                                    "only in case; they would share a file on a case-insensitive file system")
            seen.add(gid)
            ids.append(gid)
            sources.append(kind)
            keep.append(i)
            taken += 1
        if keep:
            parts.append(g[np.array(keep)])
        return taken

    for si, src in enumerate(spec.sources):
        seq = source_seed(spec, si)
        entry = {"index": si, "kind": src.kind}
        if src.kind == "random":
            g = sample(np.random.default_rng(seq), src.count)
            entry["taken"] = take("random", g.ids(), g, src.count)
        elif src.kind in ("evolved", "birkhoff"):
            weights = io.load_weights(src.weights)
            params = EvolutionParams(method=src.method, generations=src.generations)
            taken, runs = 0, []
            for run in range(max(10, 3 * (src.count // 20 + 1))):
                if taken >= src.count:
                    break
                rng = np.random.default_rng(np.random.SeedSequence((spec.seed, 2, si, run)))
                result = evolve(rng, params=params, weights=weights, standardisation=table)
                taken += take(src.kind, result.population.ids(), result.population, src.count - taken)
                runs.append({"run": run, "few_points": result.weights.get("few_points"),
                             "best_fitness": float(result.fitness[0])})
            if taken < src.count:
                raise JobError(f"source {si} ({src.kind}): only {taken} distinct vases after {len(runs)} runs")
            entry.update(taken=taken, runs=runs, method=src.method, weights=src.weights)
        elif src.kind == "map-elites":
            weights = io.load_weights(src.weights)
            g, _ = map_elites_population(np.random.default_rng(seq), weights=weights, standardisation=table,
                                         params=MapElitesParams(iterations=src.generations), count=src.count)
            entry.update(taken=take("map-elites", g.ids(), g, src.count), iterations=src.generations)
            if entry["taken"] < src.count:
                raise JobError(f"source {si} (map-elites): the archive holds only {entry['taken']} mutually "
                               f"different new vases, fewer than {src.count}")
        else:  # control or file
            path = Path(src.path) if Path(src.path).is_absolute() else base / src.path
            gids, g = io.read_genotypes(path, file_names=True)
            limit = src.count or len(g)
            entry.update(taken=take(src.kind, gids, g, limit), path=src.path)
        provenance.append(entry)
    return Expansion(ids=ids, sources=sources, genotypes=Genotypes.concatenate(parts), provenance=provenance)
