"""Dataset jobs: a frozen, hashed spec and the items it expands to.

A job lists vase sources (random samples, evolved populations, Birkhoff-evolved sets,
a control set, a user's genotype file), a studio, a quality and an image size. Its
items are vases, each rendered upright and inverted. Everything an item needs (its
genotype, split and seeds) follows from the spec alone, so an item's output does not
depend on which worker made it or when.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np

from vaserender.errors import JobError
from vaserender.core.genotype import Genotypes
from vaserender.render.output import image_name, item_seeds

SOURCE_KINDS = ("random", "evolved", "birkhoff", "map-elites", "control", "file")
SPLITS = ("train", "validation", "test")
ORIENTATIONS = ("upright", "inverted")
#: Population size of the GA runs behind "evolved" and "birkhoff" sources.
RUN_POPULATION = 20


@dataclass(frozen=True)
class Source:
    """One source of vases.

    ``count``: vases to take (for ``control``/``file``: 0 means all of the file).
    ``method``/``weights``/``generations``: for evolved sources. ``path`` and its
    ``sha256``: for ``control``/``file`` (the content is part of the job's identity).
    """

    kind: str
    count: int = 0
    method: str = "final"
    weights: str = "final"
    generations: int = 100
    path: str = ""
    sha256: str = ""


@dataclass(frozen=True)
class JobSpec:
    """Everything that determines a dataset. Hashing it names the dataset's identity."""

    sources: tuple[Source, ...]
    seed: int = 0
    studio: str = "catalogue"
    quality: str = "standard"
    size: int = 512
    weights: str = "final"
    exr: bool = False
    webdataset: bool = False
    shard_size: int = 1000
    splits: tuple[tuple[str, float], ...] = (("train", 0.8), ("validation", 0.1), ("test", 0.1))
    studio_sha256: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sources"] = [asdict(s) for s in self.sources]
        d["splits"] = dict(self.splits)
        return d

    @property
    def hash(self) -> str:
        """16 hex digits of the SHA-256 of the canonical JSON of the spec."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_spec(data: Mapping[str, Any], *, where: str = "job") -> JobSpec:
    """Validate a parsed TOML/JSON job; errors name the key. File hashes are not filled here."""
    known = {"sources", "seed", "studio", "quality", "size", "weights", "exr", "webdataset", "shard_size", "splits"}
    for key in data:
        if key not in known:
            raise JobError(f"{where}: unknown key {key!r}; known: {', '.join(sorted(known))}")
    raw_sources = data.get("sources")
    if not isinstance(raw_sources, list) or not raw_sources:
        raise JobError(f"{where}: 'sources' must be a non-empty list of tables ([[sources]])")
    sources = tuple(_parse_source(s, f"{where}: sources[{i}]") for i, s in enumerate(raw_sources))
    seed = _int(data.get("seed", 0), f"{where}: 'seed'", low=0)
    size = _int(data.get("size", 512), f"{where}: 'size'", low=16, high=4096)
    shard = _int(data.get("shard_size", 1000), f"{where}: 'shard_size'", low=1)
    splits = data.get("splits", {"train": 0.8, "validation": 0.1, "test": 0.1})
    if not isinstance(splits, Mapping) or set(splits) - set(SPLITS) or not splits:
        raise JobError(f"{where}: 'splits' must map some of {', '.join(SPLITS)} to fractions")
    fractions = []
    for name in SPLITS:
        if name in splits:
            v = splits[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v <= 1):
                raise JobError(f"{where}: 'splits.{name}' must be a fraction in [0, 1], got {v!r}")
            fractions.append((name, float(v)))
    if not math.isclose(sum(f for _, f in fractions), 1.0, abs_tol=1e-9):
        raise JobError(f"{where}: 'splits' fractions must add up to 1, got {sum(f for _, f in fractions)}")
    for key in ("exr", "webdataset"):
        if not isinstance(data.get(key, False), bool):
            raise JobError(f"{where}: {key!r} must be true or false")
    for key in ("studio", "quality", "weights"):
        if key in data and (not isinstance(data[key], str) or not data[key]):
            raise JobError(f"{where}: {key!r} must be a non-empty string")
    return JobSpec(
        sources=sources, seed=seed, studio=data.get("studio", "catalogue"),
        quality=data.get("quality", "standard"), size=size, weights=data.get("weights", "final"),
        exr=data.get("exr", False), webdataset=data.get("webdataset", False), shard_size=shard,
        splits=tuple(fractions),
    )


def _int(value: Any, label: str, *, low: int | None = None, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise JobError(f"{label} must be an integer, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise JobError(f"{label} must be in [{low}, {high if high is not None else '∞'}], got {value}")
    return value


def _parse_source(s: Any, label: str) -> Source:
    if not isinstance(s, Mapping):
        raise JobError(f"{label} must be a table")
    kind = s.get("kind")
    if kind not in SOURCE_KINDS:
        raise JobError(f"{label}: 'kind' must be one of {', '.join(SOURCE_KINDS)}, got {kind!r}")
    allowed = {"kind", "count"}
    if kind in ("evolved", "birkhoff", "map-elites"):
        allowed |= {"weights", "generations"} | ({"method"} if kind == "evolved" else set())
    if kind in ("control", "file"):
        allowed |= {"path"}
    for key in s:
        if key not in allowed:
            raise JobError(f"{label}: key {key!r} does not apply to a {kind!r} source")
    count = _int(s.get("count", 0), f"{label}: 'count'", low=0, high=10_000_000)
    if kind in ("random", "evolved", "birkhoff", "map-elites") and count < 1:
        raise JobError(f"{label}: a {kind!r} source needs 'count' >= 1")
    method = "birkhoff" if kind == "birkhoff" else ("map-elites" if kind == "map-elites" else s.get("method", "final"))
    if kind == "evolved" and method not in ("first", "final"):
        raise JobError(f"{label}: 'method' must be 'first' or 'final', got {method!r}")
    path = s.get("path", "")
    if kind in ("control", "file") and (not isinstance(path, str) or not path):
        raise JobError(f"{label}: a {kind!r} source needs 'path'")
    weights = s.get("weights", "first" if method == "first" else "final")
    if not isinstance(weights, str) or not weights:
        raise JobError(f"{label}: 'weights' must be a preset name or a file path")
    generations = _int(s.get("generations", 100), f"{label}: 'generations'", low=0, high=1_000_000)
    return Source(kind=kind, count=count, method=method, weights=weights, generations=generations, path=path)


@dataclass(frozen=True)
class Item:
    """One vase of a job: rendered upright and inverted.

    ``seeds``: the render seed of each orientation, from ``SeedSequence((job seed, index))``.
    """

    index: int
    vase_id: str
    source: str
    x: tuple[float, ...]
    breaks: tuple[int, ...]
    split: str
    seeds: tuple[int, int]

    def files(self, *, exr: bool) -> list[str]:
        """Paths, relative to the dataset folder, that this item writes."""
        out = [image_path(self, o) for o in ORIENTATIONS]
        if exr:
            out += [aov_path(self, o) for o in ORIENTATIONS]
        return out

    def genotypes(self) -> Genotypes:
        return Genotypes(x=np.array([self.x]), breaks=np.array([self.breaks]))


def image_path(item: Item, orientation: str) -> str:
    return f"{item.split}/{image_name(item.vase_id, orientation)}.png"


def aov_path(item: Item, orientation: str) -> str:
    return f"aov/{image_name(item.vase_id, orientation)}.exr"


def assign_splits(n: int, splits: tuple[tuple[str, float], ...], seed: int) -> list[str]:
    """A seeded split of ``n`` vases (both orientations of a vase share its split).

    Counts are the rounded fractions (largest remainder); the order is a permutation
    drawn from ``SeedSequence((seed, 1))``, so it does not depend on anything else.
    """
    exact = np.array([f * n for _, f in splits])
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    labels = np.repeat([name for name, _ in splits], counts)
    order = np.random.default_rng(np.random.SeedSequence((seed, 1))).permutation(n)
    out = np.empty(n, dtype=object)
    out[order] = labels
    return [str(v) for v in out]


def make_items(spec: JobSpec, ids: list[str], sources: list[str], genotypes: Genotypes) -> list[Item]:
    """Items of a job from its expanded vases (in source order)."""
    split = assign_splits(len(ids), spec.splits, spec.seed)
    return [
        Item(
            index=i, vase_id=ids[i], source=sources[i], x=tuple(float(v) for v in genotypes.x[i]),
            breaks=tuple(int(v) for v in genotypes.breaks[i]), split=split[i], seeds=item_seeds(spec.seed, i),
        )
        for i in range(len(ids))
    ]


@dataclass(frozen=True)
class Expansion:
    """The vases of a job's sources, in order, with per-source provenance."""

    ids: list[str]
    sources: list[str]
    genotypes: Genotypes
    provenance: list[dict[str, Any]] = field(default_factory=list)


def source_seed(spec: JobSpec, source_index: int) -> np.random.SeedSequence:
    """Seed of source ``source_index``: its vases do not change when other sources change count."""
    return np.random.SeedSequence((spec.seed, 2, source_index))
