"""Reading jobs: a user's TOML/flags, and the ``spec`` record a dataset's ``job.json`` keeps.

Both accept the older boolean keys ``exr = true`` and ``webdataset = true``: each adds
(or, when false, removes) that format, so job files and folders written before
``formats`` existed read as the same jobs.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, Mapping

from vaserender.errors import JobError
from vaserender.data.formats import FORMATS, REQUIRED_FORMATS, parse_shard_size
from vaserender.data.job import DEFAULT_FORMATS, DEFAULT_SPLITS, SOURCE_KINDS, SPLITS, JobSpec, Source

#: Largest job seed: it is stored in int64 columns.
MAX_SEED = 2**63 - 1
#: Boolean keys of older job files, each switching one format on or off.
LEGACY_FORMAT_KEYS = ("exr", "webdataset")


def parse_formats(data: Mapping[str, Any], where: str) -> tuple[str, ...]:
    """The formats of a job: its ``formats`` list (or the default) with the boolean keys applied.

    Returned in registry order, without repeats; errors name the key.
    """
    names = data.get("formats", DEFAULT_FORMATS)
    if isinstance(names, str) or not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise JobError(f"{where}: 'formats' must be a list of names from {', '.join(FORMATS)}")
    unknown = [n for n in names if n not in FORMATS]
    if unknown:
        raise JobError(f"{where}: 'formats': unknown format {unknown[0]!r}; known: {', '.join(FORMATS)}")
    chosen = set(names)
    for key in LEGACY_FORMAT_KEYS:
        if key in data:
            if not isinstance(data[key], bool):
                raise JobError(f"{where}: {key!r} must be true or false")
            chosen = chosen | {key} if data[key] else chosen - {key}
    for name in REQUIRED_FORMATS:
        if name not in chosen:
            raise JobError(f"{where}: 'formats' must include {name!r} (dataset verify and survey kits read it)")
    return tuple(n for n in FORMATS if n in chosen)


def parse_spec(data: Mapping[str, Any], *, where: str = "job") -> JobSpec:
    """Validate a parsed TOML/JSON job; errors name the key. File hashes are not filled here."""
    known = {"sources", "seed", "studio", "quality", "size", "weights", "formats", "shard_size", "splits",
             *LEGACY_FORMAT_KEYS}
    for key in data:
        if key not in known:
            raise JobError(f"{where}: unknown key {key!r}; known: {', '.join(sorted(known))}")
    raw_sources = data.get("sources")
    if not isinstance(raw_sources, list) or not raw_sources:
        raise JobError(f"{where}: 'sources' must be a non-empty list of tables ([[sources]])")
    sources = tuple(_parse_source(s, f"{where}: sources[{i}]") for i, s in enumerate(raw_sources))
    seed = _int(data.get("seed", 0), f"{where}: 'seed'", low=0, high=MAX_SEED)
    size = _int(data.get("size", 512), f"{where}: 'size'", low=16, high=4096)
    shard, shard_bytes = parse_shard_size(data.get("shard_size", 1000), where)
    for key in ("studio", "quality", "weights"):
        if key in data and (not isinstance(data[key], str) or not data[key]):
            raise JobError(f"{where}: {key!r} must be a non-empty string")
    return JobSpec(
        sources=sources, seed=seed, studio=data.get("studio", "catalogue"),
        quality=data.get("quality", "standard"), size=size, weights=data.get("weights", "final"),
        formats=parse_formats(data, where), shard_size=shard, shard_bytes=shard_bytes,
        splits=parse_splits(data, where),
    )


def parse_splits(data: Mapping[str, Any], where: str) -> tuple[tuple[str, float], ...]:
    """``splits`` as ``(name, fraction)`` pairs in :data:`SPLITS` order; fractions add up to 1."""
    splits = data.get("splits", dict(DEFAULT_SPLITS))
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
    return tuple(fractions)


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


def spec_from_record(record: Mapping[str, Any], *, where: str = "job.json") -> JobSpec:
    """The spec a ``job.json`` keeps (:meth:`JobSpec.to_dict`, of this or an older version).

    Fields it lacks take their defaults; the boolean format keys map onto ``formats``.
    """
    if not isinstance(record, Mapping) or not isinstance(record.get("sources"), list):
        raise JobError(f"{where}: 'spec' is not a job spec")
    spec_fields = {f.name for f in fields(JobSpec)}
    source_fields = {f.name for f in fields(Source)}
    unknown = set(record) - spec_fields - set(LEGACY_FORMAT_KEYS)
    if unknown:
        raise JobError(f"{where}: unknown spec keys {', '.join(sorted(unknown))}")
    sources = []
    for i, s in enumerate(record["sources"]):
        if not isinstance(s, Mapping) or "kind" not in s or set(s) - source_fields:
            raise JobError(f"{where}: sources[{i}] is not a source")
        sources.append(Source(**s))
    values = {k: v for k, v in record.items() if k in spec_fields - {"sources", "formats", "splits"}}
    return JobSpec(sources=tuple(sources), formats=parse_formats(record, where),
                   splits=parse_splits(record, where), **values)
