"""Standardised measures, weight tables and the style and orientation scores (SPEC §4–6).

Weights map measure names to numbers. Style measures (SPEC M1–M6) add up to the
style score ``S``; orientation measures (M7–M9) to the orientation score ``O``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from vaserender.errors import WeightsError
from vaserender.core.measures import MEASURE_NAMES, ORIENTATION_MEASURES, STYLE_MEASURES

#: Score of a vase whose widest radius exceeds :data:`MAX_RADIUS` (SPEC §6).
RADIUS_PENALTY = -40.0
MAX_RADIUS = 2.0
#: Largest weight magnitude a weights table may hold (larger ones make scores overflow).
MAX_WEIGHT = 1e6


@dataclass(frozen=True, kw_only=True)
class Weights:
    """A weight per measure name (missing names weigh 0)."""

    values: Mapping[str, float]
    name: str = "custom"

    def __post_init__(self) -> None:
        clean = {}
        for key, value in dict(self.values).items():
            if key not in MEASURE_NAMES:
                raise WeightsError(
                    f"unknown measure {key!r} in weights {self.name!r}; known: {', '.join(MEASURE_NAMES)}"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise WeightsError(f"weight {key!r} in {self.name!r} must be a number, got {value!r}")
            if not (isinstance(value, int) or math.isfinite(float(value))):
                raise WeightsError(f"weight {key!r} in {self.name!r} must be finite, got {value!r}")
            if abs(value) > MAX_WEIGHT:
                raise WeightsError(f"weight {key!r} in {self.name!r} is out of range (at most {MAX_WEIGHT:g} "
                                   "in magnitude)")
            clean[key] = float(value)
        object.__setattr__(self, "values", MappingProxyType(clean))

    def get(self, key: str) -> float:
        return self.values.get(key, 0.0)

    def replace(self, **changes: float) -> "Weights":
        return Weights(values={**self.values, **changes}, name=self.name)

    def to_dict(self) -> dict[str, float]:
        return dict(self.values)


#: Table A, the first global measure (SPEC §5).
FIRST = Weights(
    values={
        "birkhoff_modified": 0.0486,
        "curvature_signed": 0.0,
        "inflection_spacing": 0.1628,
        "max_width_inside": 0.0,
        "product_of_distances": 0.0594,
        "smoothness": 0.3035,
        "end_angles": 0.3970,
        "balance_unweighted": 0.0859,
        "centre_of_mass": 0.0,
    },
    name="first",
)
#: Table B, the final measure (SPEC §5); ``few_points`` is drawn per evolution run.
FINAL = Weights(
    values={
        "birkhoff_original": 0.2082,
        "curvature_abs": 0.0916,
        "inflection_spacing": 0.1628,
        "few_points": 0.1,
        "product_of_distances": 0.0594,
        "smoothness": 0.3035,
        "end_angles": 0.3970,
        "balance": 0.1891,
        "centre_of_mass": 0.0,
    },
    name="final",
)
PRESETS = {"first": FIRST, "final": FINAL}


def weights_from_mapping(data: Any, *, name: str) -> Weights:
    """Weights from a parsed JSON object ``{measure: weight}``; ``name`` labels errors."""
    if not isinstance(data, Mapping):
        raise WeightsError(f"weights {name!r} must be a JSON object of measure name -> number")
    if "weights" in data and isinstance(data["weights"], Mapping):  # a run record or fit output
        data = data["weights"]
    return Weights(values=dict(data), name=name)


@dataclass(frozen=True, kw_only=True)
class Standardisation:
    """Per-measure mean and standard deviation used to standardise raw measures.

    ``info`` describes the table; its ``measure_version`` names the measure definition
    the table was computed with (a table without one predates the key: version 1).
    """

    mean: Mapping[str, float]
    std: Mapping[str, float]
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def measure_version(self) -> int:
        """Version of the measure definition (:data:`~vaserender.core.measures.MEASURE_VERSION`) of this table."""
        return int(self.info.get("measure_version", 1))

    def apply(self, raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Standardised values ``(M - mean) / std`` of every measure in :data:`MEASURE_NAMES`."""
        return {k: (np.asarray(raw[k]) - self.mean[k]) / self.std[k] for k in MEASURE_NAMES}

    def to_dict(self) -> dict[str, Any]:
        return {
            **dict(self.info),
            "measures": {k: {"mean": self.mean[k], "std": self.std[k]} for k in MEASURE_NAMES},
        }


def standardisation_from_mapping(data: Mapping[str, Any], *, name: str) -> Standardisation:
    try:
        table = data["measures"]
        mean = {k: float(table[k]["mean"]) for k in MEASURE_NAMES}
        std = {k: float(table[k]["std"]) for k in MEASURE_NAMES}
    except (KeyError, TypeError, ValueError) as err:
        raise WeightsError(f"standardisation {name!r} lacks a valid entry ({err})") from None
    for k in MEASURE_NAMES:
        if not (math.isfinite(mean[k]) and math.isfinite(std[k]) and std[k] > 0):
            raise WeightsError(f"standardisation {name!r}: measure {k!r} needs finite mean and std > 0")
    info = {k: v for k, v in data.items() if k != "measures"}
    version = info.get("measure_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise WeightsError(f"standardisation {name!r}: 'measure_version' must be a positive integer, got {version!r}")
    return Standardisation(mean=mean, std=std, info=info)


def fit_standardisation(raw: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> Standardisation:
    """Mean and std (ddof 0) of each measure over a sample; a constant measure gets std 1."""
    mean = {k: float(np.mean(raw[k])) for k in MEASURE_NAMES}
    std = {k: float(np.std(raw[k])) or 1.0 for k in MEASURE_NAMES}
    return Standardisation(mean=mean, std=std, info=dict(info))


def style_score(standardised: Mapping[str, np.ndarray], weights: Weights) -> np.ndarray:
    """``S = Σ w_i m_i`` over the style measures; ``(n,)``."""
    return _weighted(standardised, weights, STYLE_MEASURES)


def orientation_score(standardised: Mapping[str, np.ndarray], weights: Weights) -> np.ndarray:
    """``O = Σ w_i m_i`` over the orientation measures; ``(n,)``; positive favours upright."""
    return _weighted(standardised, weights, ORIENTATION_MEASURES)


def _weighted(standardised: Mapping[str, np.ndarray], weights: Weights, names) -> np.ndarray:
    n = len(next(iter(standardised.values())))
    total = np.zeros(n)
    for k in names:
        w = weights.get(k)
        if w:
            total = total + w * np.asarray(standardised[k])
    return total


def constrained(score: np.ndarray, max_radius: np.ndarray, *, limit: float = MAX_RADIUS) -> np.ndarray:
    """The score, or -40 where the vase's widest radius exceeds ``limit`` (SPEC §6)."""
    return np.where(np.asarray(max_radius) > limit, RADIUS_PENALTY, score)
