"""Everything known about a batch of vases under one weight table: measures and scores."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vaserender.core.genotype import Genotypes
from vaserender.core.measures import measures
from vaserender.core.profile import profiles
from vaserender.core.scores import MAX_RADIUS, Standardisation, Weights, orientation_score, style_score


@dataclass(frozen=True, eq=False)
class Assessment:
    """Measures and scores of ``n`` vases, upright as given; arrays are ``(n,)``.

    ``orientation_inverted`` is the orientation score of the flipped vase: the
    preferred orientation is the one with the higher orientation score.
    """

    raw: dict[str, np.ndarray]
    standardised: dict[str, np.ndarray]
    style: np.ndarray
    orientation: np.ndarray
    orientation_inverted: np.ndarray
    max_radius: np.ndarray

    @property
    def prefers_upright(self) -> np.ndarray:
        return self.orientation >= self.orientation_inverted

    @property
    def exceeds_max_radius(self) -> np.ndarray:
        return self.max_radius > MAX_RADIUS

    def records(self, ids: list[str]) -> list[dict]:
        """One JSON-ready dict per vase (the ``measure`` command's rows)."""
        rows = []
        for i, gid in enumerate(ids):
            rows.append(
                {
                    "id": gid,
                    "measures": {k: float(v[i]) for k, v in self.raw.items()},
                    "standardised": {k: float(v[i]) for k, v in self.standardised.items()},
                    "style_score": float(self.style[i]),
                    "orientation_score": float(self.orientation[i]),
                    "orientation_score_inverted": float(self.orientation_inverted[i]),
                    "preferred_orientation": "upright" if self.prefers_upright[i] else "inverted",
                    "max_radius": float(self.max_radius[i]),
                    "exceeds_max_radius": bool(self.exceeds_max_radius[i]),
                }
            )
        return rows


def assess(genotypes: Genotypes, *, weights: Weights, standardisation: Standardisation) -> Assessment:
    """Measure ``n`` vases in both orientations and score them with ``weights``."""
    raw = measures(genotypes)
    std = standardisation.apply(raw)
    std_flipped = standardisation.apply(measures(genotypes.flip()))
    return Assessment(
        raw=raw,
        standardised=std,
        style=style_score(std, weights),
        orientation=orientation_score(std, weights),
        orientation_inverted=orientation_score(std_flipped, weights),
        max_radius=profiles(genotypes).max_radius,
    )


def spanning_indices(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` rows of ``points`` ``(m, k)`` that spread over its range (farthest-point order).

    Starts from the row nearest the mean, then repeatedly takes the row farthest from
    all rows taken so far (Euclidean distance).
    """
    if not 1 <= count <= len(points):
        raise ValueError(f"count must be in 1..{len(points)}, got {count}")
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    nearest = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(chosen)
