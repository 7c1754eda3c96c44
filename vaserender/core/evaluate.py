"""Everything known about a batch of vases under one weight table: profiles, measures, scores.

One vase, two views, one record (SPEC §4): the measures are computed once, on the vase
as stored; the inverted view has the same style values and the exact negatives of the
orientation values. Every part of vaserender that scores or shows a vase both ways up
goes through :func:`evaluate`.

Every record names the measure definition it was computed with
(:data:`~vaserender.core.measures.MEASURE_VERSION`), and :func:`evaluate` refuses a
standardisation table of another version: its means and spreads describe other numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from vaserender.errors import WeightsError
from vaserender.core.genotype import Genotypes
from vaserender.core.measures import CHUNK, MEASURE_VERSION, ORIENTATION_MEASURES, profile_measures
from vaserender.core.profile import Profiles, profiles
from vaserender.core.scores import MAX_RADIUS, Standardisation, Weights, constrained, orientation_score, style_score

ORIENTATIONS = ("upright", "inverted")
#: Fitness of each evolution method (SPEC §6): style plus orientation, style alone, or Birkhoff alone.
FITNESS = ("first", "final", "birkhoff")


def inverted_raw(raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The raw measures of the inverted view: style values kept, orientation values negated."""
    return {k: (-np.asarray(v) if k in ORIENTATION_MEASURES else np.asarray(v)) for k, v in raw.items()}


@dataclass(frozen=True, kw_only=True, eq=False)
class View:
    """One way up of ``n`` vases: measures (name -> ``(n,)``) and scores ``(n,)``."""

    raw: Mapping[str, np.ndarray]
    standardised: Mapping[str, np.ndarray]
    style: np.ndarray
    orientation: np.ndarray


def _view(raw: Mapping[str, np.ndarray], weights: Weights, standardisation: Standardisation) -> View:
    std = standardisation.apply(raw)
    return View(raw=dict(raw), standardised=std, style=style_score(std, weights),
                orientation=orientation_score(std, weights))


@dataclass(frozen=True, kw_only=True, eq=False)
class Evaluation:
    """``n`` vases as stored: their profiles ``(n, 50)``, both views and widest radius ``(n,)``."""

    profiles: Profiles
    upright: View
    inverted: View
    max_radius: np.ndarray

    def __len__(self) -> int:
        return len(self.max_radius)

    def view(self, orientation: str) -> View:
        if orientation not in ORIENTATIONS:
            raise ValueError(f"orientation must be one of {ORIENTATIONS}, got {orientation!r}")
        return self.upright if orientation == "upright" else self.inverted

    @property
    def prefers_upright(self) -> np.ndarray:
        """``(n,)`` bool: the vase as stored scores at least as well on orientation as inverted."""
        return self.upright.orientation >= self.inverted.orientation

    @property
    def exceeds_max_radius(self) -> np.ndarray:
        return self.max_radius > MAX_RADIUS

    def fitness(self, method: str, *, limit: float | None = MAX_RADIUS) -> np.ndarray:
        """``(n,)`` fitness of the vase as stored under ``method`` (SPEC §6), −40 over the radius limit.

        ``limit`` is the widest radius allowed; ``None`` lifts the rule (every vase keeps its score).
        """
        if method == "first":
            score = self.upright.style + self.upright.orientation
        elif method == "final":
            score = self.upright.style
        elif method == "birkhoff":
            score = np.asarray(self.upright.raw["birkhoff_modified"])
        else:
            raise ValueError(f"method must be one of {FITNESS}, got {method!r}")
        return score if limit is None else constrained(score, self.max_radius, limit=limit)

    def __getitem__(self, index) -> "Evaluation":
        """The rows ``index`` (a slice, an index array or a boolean mask)."""
        index = [index] if isinstance(index, (int, np.integer)) else index
        return Evaluation(profiles=_profile_rows(self.profiles, index), upright=_view_rows(self.upright, index),
                          inverted=_view_rows(self.inverted, index), max_radius=self.max_radius[index])

    @staticmethod
    def concatenate(parts: Sequence["Evaluation"]) -> "Evaluation":
        """The records of several batches, in order (at least one batch)."""
        p = [e.profiles for e in parts]
        return Evaluation(
            profiles=Profiles(radius=np.concatenate([q.radius for q in p]), height=np.concatenate([q.height for q in p]),
                              corner=np.concatenate([q.corner for q in p]),
                              edge_degree=np.concatenate([q.edge_degree for q in p]), subdivisions=p[0].subdivisions),
            upright=_view_concatenate([e.upright for e in parts]),
            inverted=_view_concatenate([e.inverted for e in parts]),
            max_radius=np.concatenate([e.max_radius for e in parts]),
        )

    def turned(self, which: np.ndarray) -> "Evaluation":
        """The records after turning the vases where ``which`` (``(n,)`` bool) upside down.

        No vase is measured again: a turned vase's two views swap, and its profile is
        mirrored, so it keeps its style values (SPEC §4, one vase, two views, one record).
        """
        which = np.asarray(which, dtype=bool)
        p, f = self.profiles, self.profiles.flip()
        rows = which[:, None]
        return Evaluation(
            profiles=Profiles(radius=np.where(rows, f.radius, p.radius), height=np.where(rows, f.height, p.height),
                              corner=np.where(rows, f.corner, p.corner),
                              edge_degree=np.where(rows, f.edge_degree, p.edge_degree), subdivisions=p.subdivisions),
            upright=_view_where(which, self.inverted, self.upright),
            inverted=_view_where(which, self.upright, self.inverted),
            max_radius=self.max_radius,
        )

    def records(self, ids: Sequence[str]) -> list[dict]:
        """One JSON-ready dict per vase: its upright view, the way up it is stored.

        ``orientation_score_inverted`` is the other view's orientation score; the
        preferred orientation is the view with the higher one. ``measure_version`` is
        the measure definition (:data:`~vaserender.core.measures.MEASURE_VERSION`).
        """
        up = self.upright
        rows = []
        for i, gid in enumerate(ids):
            rows.append({
                "id": gid,
                "measure_version": MEASURE_VERSION,
                "measures": {k: float(v[i]) for k, v in up.raw.items()},
                "standardised": {k: float(v[i]) for k, v in up.standardised.items()},
                "style_score": float(up.style[i]),
                "orientation_score": float(up.orientation[i]),
                "orientation_score_inverted": float(self.inverted.orientation[i]),
                "preferred_orientation": "upright" if self.prefers_upright[i] else "inverted",
                "max_radius": float(self.max_radius[i]),
                "exceeds_max_radius": bool(self.exceeds_max_radius[i]),
            })
        return rows



def _profile_rows(p: Profiles, rows) -> Profiles:
    return Profiles(radius=p.radius[rows], height=p.height[rows], corner=p.corner[rows],
                    edge_degree=p.edge_degree[rows], subdivisions=p.subdivisions)


def _view_rows(v: View, rows) -> View:
    return View(raw={k: np.asarray(a)[rows] for k, a in v.raw.items()},
                standardised={k: np.asarray(a)[rows] for k, a in v.standardised.items()},
                style=v.style[rows], orientation=v.orientation[rows])


def _view_concatenate(views: Sequence[View]) -> View:
    return View(raw={k: np.concatenate([v.raw[k] for v in views]) for k in views[0].raw},
                standardised={k: np.concatenate([v.standardised[k] for v in views]) for k in views[0].standardised},
                style=np.concatenate([v.style for v in views]),
                orientation=np.concatenate([v.orientation for v in views]))


def _view_where(which: np.ndarray, a: View, b: View) -> View:
    """Rows of ``a`` where ``which``, else of ``b``."""
    return View(raw={k: np.where(which, a.raw[k], b.raw[k]) for k in b.raw},
                standardised={k: np.where(which, a.standardised[k], b.standardised[k]) for k in b.standardised},
                style=np.where(which, a.style, b.style), orientation=np.where(which, a.orientation, b.orientation))


def check_measure_version(standardisation: Standardisation) -> None:
    """Refuse a standardisation table computed with another measure definition."""
    found = standardisation.measure_version
    if found != MEASURE_VERSION:
        raise WeightsError(
            f"the standardisation table is of measure version {found}, but vaserender measures with version "
            f"{MEASURE_VERSION}: its means and spreads describe other numbers. Use the shipped table (leave out "
            f"--standardisation) or rebuild yours with `vaserender calibrate -o FILE`"
        )


def evaluate(genotypes: Genotypes, *, weights: Weights, standardisation: Standardisation) -> Evaluation:
    """Profiles, measures (once) and scores of ``n`` genotypes, upright as stored and inverted.

    Raises :class:`~vaserender.errors.WeightsError` when ``standardisation`` was computed
    with another measure definition than :data:`~vaserender.core.measures.MEASURE_VERSION`.
    """
    check_measure_version(standardisation)
    shapes = profiles(genotypes)
    parts = [profile_measures(_profile_rows(shapes, slice(i, i + CHUNK))) for i in range(0, max(len(shapes), 1), CHUNK)]
    raw = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    return Evaluation(
        profiles=shapes,
        upright=_view(raw, weights, standardisation),
        inverted=_view(inverted_raw(raw), weights, standardisation),
        max_radius=shapes.max_radius,
    )
