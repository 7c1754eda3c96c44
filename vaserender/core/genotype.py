"""Vase genotypes (SPEC §1): five Bézier genes and three optional breaks.

A batch of ``n`` genotypes is two arrays: ``x`` of shape ``(n, 5)`` (float64, the
radial coordinates of the control points) and ``breaks`` of shape ``(n, 3)``
(int64, the node index of a corner at control points 2, 3 and 4, or 0 for none).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from vaserender.errors import GenotypeError

N_GENES = 5
N_BREAKS = 3
#: Lowest allowed non-zero value of each break (1-based node index); each range spans 16 nodes.
BREAK_LOW = np.array([2, 18, 34], dtype=np.int64)
BREAK_SPAN = 15
BREAK_HIGH = BREAK_LOW + BREAK_SPAN
#: Probability that a random genotype has a given break.
BREAK_PROBABILITY = 0.2
#: Largest gene magnitude a genotype file may hold (random genes are N(0, 1); larger ones overflow the measures).
MAX_GENE = 1e6


@dataclass(frozen=True, kw_only=True, eq=False)
class Genotypes:
    """A validated batch of genotypes.

    Attributes:
        x: ``(n, 5)`` float64 genes.
        breaks: ``(n, 3)`` int64 break nodes, 0 for none.
    """

    x: np.ndarray
    breaks: np.ndarray

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=np.float64)
        breaks = np.asarray(self.breaks)
        if x.ndim != 2 or x.shape[1] != N_GENES:
            raise GenotypeError(f"x must have shape (n, {N_GENES}), got {x.shape}")
        if breaks.ndim != 2 or breaks.shape[1] != N_BREAKS:
            raise GenotypeError(f"breaks must have shape (n, {N_BREAKS}), got {breaks.shape}")
        if breaks.shape[0] != x.shape[0]:
            raise GenotypeError(
                f"x has {x.shape[0]} rows but breaks has {breaks.shape[0]}"
            )
        if breaks.dtype.kind not in "iu":
            if breaks.dtype.kind != "f" or not np.all(np.isfinite(breaks)) or np.any(
                breaks != np.round(breaks)
            ):
                bad = _first_bad_row(~_is_integral(breaks))
                raise GenotypeError("must hold integers", index=bad, field="breaks")
        breaks = breaks.astype(np.int64)
        finite = np.isfinite(x)
        if not finite.all():
            row, col = np.argwhere(~finite)[0]
            raise GenotypeError(f"must be finite, got {x[row, col]}", index=int(row), field=f"x[{col}]")
        ok = (breaks == 0) | ((breaks >= BREAK_LOW) & (breaks <= BREAK_HIGH))
        if not ok.all():
            row, col = np.argwhere(~ok)[0]
            raise GenotypeError(
                f"= {breaks[row, col]} is out of range; allowed 0 or {BREAK_LOW[col]}..{BREAK_HIGH[col]}",
                index=int(row), field=f"breaks[{col}]",
            )
        x.setflags(write=False)
        breaks.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "breaks", breaks)

    def __len__(self) -> int:
        return self.x.shape[0]

    def __getitem__(self, index: Any) -> "Genotypes":
        """Select rows with a slice, an index array or a boolean mask."""
        if isinstance(index, (int, np.integer)):
            index = [index]
        return Genotypes(x=self.x[index], breaks=self.breaks[index])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Genotypes):
            return NotImplemented
        return np.array_equal(self.x, other.x) and np.array_equal(self.breaks, other.breaks)

    @property
    def has_corner(self) -> np.ndarray:
        """``(n,)`` bool: the genotype has at least one break."""
        return (self.breaks != 0).any(axis=1)

    def flip(self) -> "Genotypes":
        """Turn every vase upside down (reverse genes, mirror breaks ``b -> 51 - b``)."""
        mirrored = np.where(self.breaks != 0, 51 - self.breaks, 0)
        return Genotypes(x=self.x[:, ::-1], breaks=mirrored[:, ::-1])

    def ids(self) -> list[str]:
        """Stable content ids: a 12-hex-digit hash of the genes (rounded to 1e-12) and breaks."""
        return [genotype_id(x, b) for x, b in zip(self.x, self.breaks)]

    def records(self) -> list[dict[str, Any]]:
        """One ``{"id", "x", "breaks"}`` dict per genotype, JSON-ready."""
        return [
            {"id": gid, "x": [float(v) for v in x], "breaks": [int(v) for v in b]}
            for gid, x, b in zip(self.ids(), self.x, self.breaks)
        ]

    @staticmethod
    def concatenate(parts: Iterable["Genotypes"]) -> "Genotypes":
        parts = list(parts)
        if not parts:
            return empty()
        return Genotypes(
            x=np.concatenate([p.x for p in parts]), breaks=np.concatenate([p.breaks for p in parts])
        )


def empty() -> Genotypes:
    return Genotypes(x=np.zeros((0, N_GENES)), breaks=np.zeros((0, N_BREAKS), dtype=np.int64))


def _is_integral(a: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(a) & (a == np.round(a))


def _first_bad_row(bad: np.ndarray) -> int:
    return int(np.argwhere(bad)[0][0])


def genotype_id(x: np.ndarray, breaks: np.ndarray) -> str:
    """Content hash of one genotype, independent of platform and batch position."""
    genes = ",".join(f"{v:.12e}" for v in np.round(np.asarray(x, dtype=np.float64), 12) + 0.0)
    text = genes + "|" + ",".join(str(int(b)) for b in breaks)
    return hashlib.blake2b(text.encode(), digest_size=6).hexdigest()


def sample(rng: np.random.Generator, n: int) -> Genotypes:
    """``n`` random genotypes: genes ``N(0, 1)``; each break present with probability 0.2."""
    if n < 0:
        raise GenotypeError(f"n must be >= 0, got {n}")
    x = rng.standard_normal((n, N_GENES))
    present = rng.random((n, N_BREAKS)) < BREAK_PROBABILITY
    breaks = random_break_values(rng, (n, N_BREAKS))
    return Genotypes(x=x, breaks=np.where(present, breaks, 0))


def random_break_values(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Break values ``round(U(0,1) * 15) + low`` for each of the 3 break slots; shape ``(m, 3)``."""
    return np.round(rng.random(shape) * BREAK_SPAN).astype(np.int64) + BREAK_LOW


def from_records(records: Iterable[Mapping[str, Any]]) -> Genotypes:
    """Validate dicts with ``x`` (5 finite numbers) and ``breaks`` (3 integers).

    A :class:`GenotypeError` gives the record's 0-based position as ``index`` and the
    field at fault as ``field``. Other keys (such as ``id``) are ignored here.
    """
    xs: list[list[float]] = []
    bs: list[list[int]] = []
    for i, rec in enumerate(records):
        xs.append(_parse_genes(rec, i))
        bs.append(_parse_breaks(rec, i))
    if not xs:
        return empty()
    return Genotypes(x=np.array(xs, dtype=np.float64), breaks=np.array(bs, dtype=np.int64))


def _parse_genes(rec: Mapping[str, Any], index: int) -> list[float]:
    if not isinstance(rec, Mapping):
        raise GenotypeError(f"expected an object with 'x' and 'breaks', got {type(rec).__name__}", index=index)
    if "x" not in rec:
        raise GenotypeError("is missing", index=index, field="x")
    x = rec["x"]
    if not isinstance(x, (list, tuple)) or len(x) != N_GENES:
        raise GenotypeError(f"must be a list of {N_GENES} numbers, got {x!r}", index=index, field="x")
    out = []
    for j, v in enumerate(x):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise GenotypeError(f"must be a number, got {v!r}", index=index, field=f"x[{j}]")
        if isinstance(v, float) and not math.isfinite(v):
            raise GenotypeError(f"must be finite, got {v!r}", index=index, field=f"x[{j}]")
        if abs(v) > MAX_GENE:
            raise GenotypeError(f"= {_short(v)} is out of range (at most {MAX_GENE:g} in magnitude)",
                                index=index, field=f"x[{j}]")
        out.append(float(v))
    return out


def _short(value: Any) -> str:
    """``repr(value)``, cut to 24 characters (an integer of 10,000 digits is not shown whole)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**24 else f"{str(value)[:20]}..."
    return text if len(text) <= 24 else text[:20] + "..."


def _parse_breaks(rec: Mapping[str, Any], index: int) -> list[int]:
    breaks = rec.get("breaks", None)
    if "breaks" not in rec:
        raise GenotypeError("is missing", index=index, field="breaks")
    if not isinstance(breaks, (list, tuple)) or len(breaks) != N_BREAKS:
        raise GenotypeError(f"must be a list of {N_BREAKS} integers, got {breaks!r}", index=index, field="breaks")
    out = []
    for j, v in enumerate(breaks):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not v.is_integer()):
            raise GenotypeError(f"must be an integer, got {_short(v)}", index=index, field=f"breaks[{j}]")
        v = int(v)
        if v != 0 and not BREAK_LOW[j] <= v <= BREAK_HIGH[j]:
            raise GenotypeError(
                f"= {v} is out of range; allowed 0 or {BREAK_LOW[j]}..{BREAK_HIGH[j]}",
                index=index, field=f"breaks[{j}]",
            )
        out.append(v)
    return out
