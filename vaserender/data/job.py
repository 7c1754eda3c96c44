"""Dataset jobs: a frozen, hashed spec and the items it expands to.

A job lists vase sources (random samples, evolved populations, Birkhoff-evolved sets,
a control set, a user's genotype file), a studio, a quality, an image size and the
output formats. Its items are vases, each rendered upright and inverted. Everything an
item needs (its genotype, split and seeds) follows from the spec alone, so an item's
output does not depend on which worker made it or when.

Identity: :attr:`JobSpec.hash` hashes :meth:`JobSpec.canonical`, which holds only what
changes the output. A field equal to its default is left out, bookkeeping fields
(:data:`BOOKKEEPING_FIELDS`) never enter, and the formats are a sorted set. So a field
added later with a default that reproduces the old behaviour leaves every existing
job's hash, and every existing dataset folder, as it was.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

import numpy as np

from vaserender.core.genotype import Genotypes
from vaserender.render.output import image_name, item_seeds

SOURCE_KINDS = ("random", "evolved", "birkhoff", "map-elites", "control", "file")
SPLITS = ("train", "validation", "test")
#: Formats a job writes unless it says otherwise (names in :mod:`vaserender.data.formats`).
DEFAULT_FORMATS = ("imagefolder", "parquet")
DEFAULT_SPLITS = (("train", 0.8), ("validation", 0.1), ("test", 0.1))
#: Fields that record where something was found, not what it is; never hashed.
#: (A file source's content is named by its ``sha256``, so moving the file keeps the job.)
BOOKKEEPING_FIELDS = frozenset({"path"})
#: Population size of the GA runs behind "evolved" and "birkhoff" sources.
RUN_POPULATION = 20


def _default(f) -> Any:
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else MISSING


def _without_defaults(obj: Any) -> dict[str, Any]:
    """The non-bookkeeping fields of a dataclass instance that differ from their defaults."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)
            if f.name not in BOOKKEEPING_FIELDS and getattr(obj, f.name) != _default(f)}


@dataclass(frozen=True, kw_only=True)
class Source:
    """One source of vases.

    ``count``: vases to take (for ``control``/``file``: 0 means all of the file).
    ``method``/``weights``/``generations``: for evolved sources. ``path`` and its
    ``sha256``: for ``control``/``file`` (the content, not the path, is part of the
    job's identity).
    """

    kind: str
    count: int = 0
    method: str = "final"
    weights: str = "final"
    generations: int = 100
    path: str = ""
    sha256: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, kw_only=True)
class JobSpec:
    """Everything that determines a dataset. Hashing it names the dataset's identity.

    ``formats``: names of output formats (:mod:`vaserender.data.formats`).
    ``shard_size``: images per WebDataset shard, unless ``shard_bytes`` (a target size
    of a shard in bytes) is set.
    ``splits``: ``(split name, fraction)`` pairs in :data:`SPLITS` order.
    ``studio_sha256``: the studio's content and the preset's render settings, hashed.
    """

    sources: tuple[Source, ...]
    seed: int = 0
    studio: str = "catalogue"
    quality: str = "standard"
    size: int = 512
    weights: str = "final"
    formats: tuple[str, ...] = DEFAULT_FORMATS
    shard_size: int = 1000
    shard_bytes: int = 0
    splits: tuple[tuple[str, float], ...] = DEFAULT_SPLITS
    studio_sha256: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Every field, JSON-ready (the ``spec`` of ``job.json`` and of the card)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["sources"] = [s.to_dict() for s in self.sources]
        d["formats"] = list(self.formats)
        d["splits"] = dict(self.splits)
        return d

    def canonical(self) -> dict[str, Any]:
        """What the hash covers: fields that differ from their defaults, no bookkeeping."""
        d = _without_defaults(self)
        d["sources"] = [_without_defaults(s) for s in self.sources]
        if "formats" in d:
            d["formats"] = sorted(set(self.formats))
            if d["formats"] == sorted(DEFAULT_FORMATS):
                del d["formats"]
        if "splits" in d:
            d["splits"] = dict(self.splits)
        return d

    @property
    def hash(self) -> str:
        """16 hex digits of the SHA-256 of the canonical JSON of :meth:`canonical`."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, kw_only=True)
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


@dataclass(frozen=True, kw_only=True)
class Expansion:
    """The vases of a job's sources, in order, with per-source provenance."""

    ids: list[str]
    sources: list[str]
    genotypes: Genotypes
    provenance: list[dict[str, Any]] = field(default_factory=list)


def source_seed(spec: JobSpec, source_index: int) -> np.random.SeedSequence:
    """Seed of source ``source_index``: its vases do not change when other sources change count."""
    return np.random.SeedSequence((spec.seed, 2, source_index))
