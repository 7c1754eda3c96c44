"""Trial designs: which 4 items a trial shows (SPEC §8). Pure NumPy, no I/O.

Two designs:

* :func:`balanced_design`: a fixed list of trials made in advance (print kits, and
  the web kit's ``balanced`` mode). Every item appears about equally often (counts
  differ by at most one where ``n_trials * 4`` allows) and partners vary: each slot
  takes, among the least-shown items, the one that has met the trial's items least.
* :func:`adaptive_choose`: SPEC §8's protocol for one session. **Our reading**: the
  fewest-tested item (the anchor) is always one of the 4; the other 3 are drawn at
  random from the window ``[s - q, s + q]`` around its points ``s``, with ``q`` the
  smallest integer that puts at least 4 items (the anchor included) in the window.

The adaptive draw is the web survey's (``web/survey.js``), step for step, with the
session's :class:`~vaserender.survey.prng.SessionRandom`:

1. the anchor is ``fewest[below(len(fewest))]``, ``fewest`` the items with the fewest
   tests in ascending index order;
2. ``q = ceil(d_4)``, ``d_4`` the 4th smallest ``|points - s|`` (the anchor's 0 counts);
3. the others are ``draw(window, 3)``, ``window`` the items other than the anchor with
   ``|points - s| <= q``, in ascending index order.

The trial is ``[anchor, *others]``; the page shuffles it into screen order.

**Views on one screen.** SPEC §8 makes both orientations of a vase separate items
and draws the 4 at random, so by default both views of one vase may share a screen.
With ``groups`` (the vase of each item) a screen shows at most one view per vase:
the window leaves out the anchor's vase, ``q`` is the smallest integer that puts 3
other vases in it, and the others are drawn by :func:`draw_apart`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from vaserender.survey import TRIAL_SIZE
from vaserender.survey.prng import SessionRandom


def balanced_design(*, n_items: int, n_trials: int, rng: np.random.Generator, size: int = TRIAL_SIZE,
                    groups: np.ndarray | None = None) -> np.ndarray:
    """Trials of ``size`` distinct item indices; ``(n_trials, size)`` int64, positions shuffled.

    ``groups (n_items,)``, when given, keeps items of one group (one vase's two views) apart;
    the counts may then differ by two where the least-shown items are each other's twins.
    """
    if n_items < size:
        raise ValueError(f"a design of {size} items a trial needs at least {size} items, got {n_items}")
    groups = None if groups is None else np.asarray(groups)
    if groups is not None and len(np.unique(groups)) < size:
        raise ValueError(f"keeping groups apart needs at least {size} groups, got {len(np.unique(groups))}")
    if n_trials < 1:
        raise ValueError(f"n_trials must be at least 1, got {n_trials}")
    shown = np.zeros(n_items, dtype=np.int64)
    met = np.zeros((n_items, n_items), dtype=np.int64)
    trials = np.empty((n_trials, size), dtype=np.int64)
    for t in range(n_trials):
        jitter = rng.random(n_items)
        chosen: list[int] = []
        for _ in range(size):
            partners = met[:, chosen].sum(axis=1) if chosen else np.zeros(n_items)
            key = shown * (size * n_trials + 1.0) + partners + jitter
            key[chosen] = np.inf
            if groups is not None and chosen:
                key[np.isin(groups, groups[chosen])] = np.inf
            pick = int(np.argmin(key))
            chosen.append(pick)
        idx = np.array(chosen)
        shown[idx] += 1
        met[np.ix_(idx, idx)] += 1
        trials[t] = rng.permutation(idx)
    return trials


def draw_apart(random: SessionRandom, seq: Sequence[int], k: int, groups: Sequence[int]) -> list[int]:
    """``k`` members of ``seq`` of ``k`` different groups: pick ``seq[below(len)]``, drop its group, repeat."""
    pool = list(seq)
    out = []
    for _ in range(k):
        if not pool:
            raise ValueError(f"cannot draw {k} items of different groups from {len(seq)}")
        pick = pool[random.below(len(pool))]
        out.append(pick)
        pool = [i for i in pool if groups[i] != groups[pick]]
    return out


def adaptive_choose(*, points: np.ndarray, tests: np.ndarray, random: SessionRandom, size: int = TRIAL_SIZE,
                    groups: np.ndarray | None = None) -> np.ndarray:
    """The next trial of one session: ``points, tests (n_items,)`` -> ``(size,)`` item indices, anchor first.

    ``groups (n_items,)``, when given: at most one item of each group (see the module docstring).
    """
    points = np.asarray(points, dtype=float)
    tests = np.asarray(tests, dtype=float)
    if points.ndim != 1 or points.shape != tests.shape:
        raise ValueError(f"points and tests must both be (n_items,), got {points.shape} and {tests.shape}")
    if points.size < size:
        raise ValueError(f"a trial of {size} needs at least {size} items, got {points.size}")
    fewest = np.flatnonzero(tests == tests.min())
    anchor = int(fewest[random.below(len(fewest))])
    distance = np.abs(points - points[anchor])
    if groups is not None:
        groups = np.asarray(groups)
        others = np.flatnonzero(groups != groups[anchor])
        nearest = {}
        for i in others:
            nearest[groups[i]] = min(nearest.get(groups[i], np.inf), distance[i])
        if len(nearest) < size - 1:
            raise ValueError(f"a trial of {size} items of different groups needs {size} groups, got {len(nearest) + 1}")
        q = np.ceil(sorted(nearest.values())[size - 2])
        window = [int(i) for i in others if distance[i] <= q]
        return np.array([anchor, *draw_apart(random, window, size - 1, groups)], dtype=np.int64)
    q = np.ceil(np.partition(distance, size - 1)[size - 1])
    window = [int(i) for i in np.flatnonzero(distance <= q) if i != anchor]
    return np.array([anchor, *random.draw(window, size - 1)], dtype=np.int64)
