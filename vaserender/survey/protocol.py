"""SPEC §8's scoring of choices and the simulation that validates the protocol. No I/O.

Scoring: the chosen item gains 3 points, the 3 others lose 1; all 4 gain a test;
an item's score is ``points / (tests + 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vaserender.survey import TRIAL_SIZE
from vaserender.survey.design import adaptive_choose

WIN_POINTS = 3.0
LOSS_POINTS = -1.0


def tally(*, trials: np.ndarray, chosen: np.ndarray, n_items: int) -> dict[str, np.ndarray]:
    """Counts and SPEC §8 scores from ``trials (n, 4)`` item indices and ``chosen (n,)`` slots 0..3.

    Returns ``shown, wins, points, score``, each ``(n_items,)``.
    """
    trials = np.asarray(trials, dtype=np.int64)
    chosen = np.asarray(chosen, dtype=np.int64)
    if trials.ndim != 2 or chosen.shape != (trials.shape[0],):
        raise ValueError(f"trials must be (n, k) and chosen (n,), got {trials.shape} and {chosen.shape}")
    shown = np.bincount(trials.ravel(), minlength=n_items).astype(float)
    winners = trials[np.arange(len(trials)), chosen]
    wins = np.bincount(winners, minlength=n_items).astype(float)
    points = WIN_POINTS * wins + LOSS_POINTS * (shown - wins)
    return {"shown": shown, "wins": wins, "points": points, "score": points / (shown + 1.0)}


@dataclass(frozen=True)
class SimulationParams:
    """A simulated session: stop when the points' std reaches ``target_std`` (or ``max_trials``).

    ``noise`` is the scale of Gumbel noise added to the true scores at each choice
    (0: the original's participant, who always picks the highest true score).
    """

    runs: int = 80
    target_std: float = 4.0
    max_trials: int = 100_000
    size: int = TRIAL_SIZE
    noise: float = 0.0


@dataclass(frozen=True)
class SimulationResult:
    spearman: np.ndarray  # (runs,) Spearman of derived scores with the truth
    trials: np.ndarray  # (runs,) trials each session took
    reached: np.ndarray  # (runs,) bool: the std target was reached before max_trials
    scores: np.ndarray  # (runs, n_items) final scores


def simulate(truth: np.ndarray, *, params: SimulationParams, rng: np.random.Generator) -> SimulationResult:
    """Run ``params.runs`` independent sessions of the adaptive protocol on ``truth (n_items,)``."""
    truth = np.asarray(truth, dtype=float)
    if truth.ndim != 1 or truth.size < params.size:
        raise ValueError(f"truth must be (n_items,) with at least {params.size} items, got shape {truth.shape}")
    if not np.all(np.isfinite(truth)):
        raise ValueError("truth holds a non-finite score")
    runs, n = params.runs, truth.size
    points = np.zeros((runs, n))
    tests = np.zeros((runs, n))
    done = np.zeros(runs, dtype=np.int64)
    active = np.ones(runs, dtype=bool)
    for _ in range(params.max_trials):
        if not active.any():
            break
        rows = np.flatnonzero(active)
        pick = adaptive_choose(points=points[rows], tests=tests[rows], rng=rng, size=params.size)
        utility = truth[pick]
        if params.noise > 0:
            utility = utility + params.noise * rng.gumbel(size=utility.shape)
        winner = pick[np.arange(len(rows)), np.argmax(utility, axis=1)]
        r = rows[:, None]
        points[r, pick] += LOSS_POINTS
        tests[r, pick] += 1
        points[rows, winner] += WIN_POINTS - LOSS_POINTS
        done[rows] += 1
        active[rows] = points[rows].std(axis=1) < params.target_std
    scores = points / (tests + 1.0)
    return SimulationResult(spearman_rows(scores, truth), done, ~active, scores)


def spearman_rows(scores: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Spearman correlation of each row of ``scores (runs, n)`` with ``truth (n,)`` (average ranks)."""
    from scipy.stats import rankdata

    a = rankdata(scores, axis=1)
    b = rankdata(truth)
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean()
    denom = np.sqrt((a**2).sum(axis=1) * (b**2).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, (a * b).sum(axis=1) / np.where(denom > 0, denom, 1), 0.0)
