"""SPEC §8's scoring of choices and the simulation that validates the protocol. No I/O.

Scoring: the chosen item gains 3 points, the 3 others lose 1; all 4 gain a test;
an item's score is ``points / (tests + 1)``.

A simulated session is the web survey's session (``web/survey.js``): its trials come
from :func:`~vaserender.survey.design.adaptive_choose` with a
:class:`~vaserender.survey.prng.SessionRandom` seeded per session and are shuffled
into screen order as the page does, so a simulated run and a web session without
attention checks, with the same seed and the same answers, see the same trials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vaserender.survey import TRIAL_SIZE
from vaserender.survey.design import adaptive_choose
from vaserender.survey.prng import MASK, SessionRandom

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


@dataclass(frozen=True, kw_only=True)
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


@dataclass(frozen=True, kw_only=True)
class SimulationResult:
    spearman: np.ndarray  # (runs,) Spearman of derived scores with the truth
    trials: np.ndarray  # (runs,) trials each session took
    reached: np.ndarray  # (runs,) bool: the std target was reached before max_trials
    scores: np.ndarray  # (runs, n_items) final scores
    seeds: np.ndarray  # (runs,) the session seed of each run


def record_choice(points: np.ndarray, tests: np.ndarray, items: np.ndarray, chosen: int) -> None:
    """Score one trial in place: ``items (4,)`` each gain a test and lose 1 point; item ``chosen`` gains 4."""
    points[items] += LOSS_POINTS
    tests[items] += 1
    points[chosen] += WIN_POINTS - LOSS_POINTS


def simulate(truth: np.ndarray, *, params: SimulationParams, rng: np.random.Generator,
             groups: np.ndarray | None = None) -> SimulationResult:
    """Run ``params.runs`` independent sessions of the adaptive protocol on ``truth (n_items,)``.

    ``rng`` draws each session's seed (first, all runs at once) and the participant's noise;
    ``groups (n_items,)`` keeps items of one group off a shared screen (``adaptive_choose``).
    """
    truth = np.asarray(truth, dtype=float)
    if truth.ndim != 1 or truth.size < params.size:
        raise ValueError(f"truth must be (n_items,) with at least {params.size} items, got shape {truth.shape}")
    if not np.all(np.isfinite(truth)):
        raise ValueError("truth holds a non-finite score")
    runs, n = params.runs, truth.size
    seeds = rng.integers(0, MASK, size=runs, endpoint=True)
    points = np.zeros((runs, n))
    tests = np.zeros((runs, n))
    done = np.zeros(runs, dtype=np.int64)
    for r in range(runs):
        random = SessionRandom(int(seeds[r]))
        while done[r] < params.max_trials and points[r].std() < params.target_std:
            pick = adaptive_choose(points=points[r], tests=tests[r], random=random, size=params.size, groups=groups)
            pick = np.array(random.shuffle(pick))  # screen order, as the page draws it
            utility = truth[pick]
            if params.noise > 0:
                utility = utility + params.noise * rng.gumbel(size=utility.shape)
            record_choice(points[r], tests[r], pick, int(pick[np.argmax(utility)]))
            done[r] += 1
    scores = points / (tests + 1.0)
    return SimulationResult(spearman=spearman_rows(scores, truth), trials=done,
                            reached=points.std(axis=1) >= params.target_std, scores=scores, seeds=seeds)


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


@dataclass(frozen=True, kw_only=True)
class RecoveryPlan:
    """The trials per session that :func:`simulate` needs for a recovery target.

    ``trials`` is the smallest number of scored trials (None: not reached by
    ``max_trials``) at which at least ``share`` of ``runs`` sessions give a Spearman
    correlation of at least ``spearman`` with the truth; ``reached`` is that share.
    """

    spearman: float
    share: float
    runs: int
    noise: float
    trials: int | None
    reached: float


def trials_needed(truth: np.ndarray, *, spearman: float = 0.8, share: float = 0.95, runs: int = 100, noise: float = 0.0,
                  max_trials: int = 5000, seed: int = 0, groups: np.ndarray | None = None) -> RecoveryPlan:
    """Smallest session length (scored trials) that recovers ``truth (n_items,)`` as asked.

    Each candidate length runs ``runs`` sessions of exactly that many trials with the
    same seed (common random numbers); lengths are doubled from ``ceil(n / 4)`` until
    the target holds, then bisected.
    """
    truth = np.asarray(truth, dtype=float)

    def achieved(n_trials: int) -> float:
        params = SimulationParams(runs=runs, target_std=np.inf, max_trials=n_trials, noise=noise)
        result = simulate(truth, params=params, rng=np.random.default_rng(seed), groups=groups)
        return float(np.mean(result.spearman >= spearman))

    def plan(trials: int | None, reached: float) -> RecoveryPlan:
        return RecoveryPlan(spearman=spearman, share=share, runs=runs, noise=noise, trials=trials, reached=reached)

    low, high = 0, max(1, -(-truth.size // TRIAL_SIZE))
    while (got := achieved(high)) < share:
        if high >= max_trials:
            return plan(None, got)
        low, high = high, min(2 * high, max_trials)
    best = got
    while high - low > 1:
        mid = (low + high) // 2
        value = achieved(mid)
        if value >= share:
            high, best = mid, value
        else:
            low = mid
    return plan(high, best)
