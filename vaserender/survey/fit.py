"""Strengths and weights from choices (SPEC §9 and its successors). Pure NumPy, no I/O.

* :func:`plackett_luce`: a strength per item from top-1 choices (``choix``), with
  standard errors from the inverse Hessian of the penalised log-likelihood.
* :func:`spearman_weights`: the original's method (SPEC §9).
* :func:`logit_weights`: a conditional-logit fit of the choices on the standardised
  measures of the shown items (``statsmodels`` ``ConditionalLogit``); its
  coefficients are weights (log-odds per standard deviation) with standard errors.

Both fits guard their result with notes (and ``summary["trustworthy"]``) when it
should not steer evolution: too few data for the number of measures (logit: fewer
than :data:`TRIALS_PER_MEASURE` trials a measure, the events-per-variable rule of
thumb; Spearman: fewer than :data:`MIN_VASES` vases with a score), or weights that
are all indistinguishable from 0 (logit: the likelihood-ratio test of all weights
against 0, or every single weight, at p >= :data:`NULL_ALPHA`; Spearman: no style or
orientation measure passes the cut-off and smoothness is not significant either).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

#: SPEC §9's cut-off on the p-value of a correlation.
P_CUTOFF = 0.2
#: The level below which a weight (or all weights together) differs from 0.
NULL_ALPHA = 0.05
#: Logit: trials a measure below which the data are too few.
TRIALS_PER_MEASURE = 10
#: Spearman: vases below which the data are too few.
MIN_VASES = 20


def measure_groups(names: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """Split a 9-measure set (M1..M9 order, as the weight tables) into style 1–5, smoothness, orientation 7–9."""
    names = tuple(names)
    if len(names) != 9:
        raise ValueError(f"the Spearman method needs the 9 measures M1..M9, got {len(names)}: {', '.join(names)}")
    return names[:5], names[5:6], names[6:]


def plackett_luce(*, trials: np.ndarray, chosen: np.ndarray, n_items: int, alpha: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Strengths ``(n_items,)`` (log scale, mean 0) and their standard errors ``(n_items,)``.

    ``trials (n, k)`` item indices, ``chosen (n,)`` the chosen slot. The estimate is
    the maximum of the top-1 Plackett–Luce log-likelihood minus ``alpha * |theta|^2``
    (the objective of ``choix.opt_top1``), found by Newton's method; the prior keeps
    items that always win or always lose finite. Standard errors come from the
    inverse Hessian at the optimum.
    """
    trials = np.asarray(trials, dtype=np.int64)
    chosen = np.asarray(chosen, dtype=np.int64)
    if trials.ndim != 2 or chosen.shape != (trials.shape[0],):
        raise ValueError(f"trials must be (n, k) and chosen (n,), got {trials.shape} and {chosen.shape}")
    if alpha <= 0:
        raise ValueError("alpha must be positive (strengths are only defined up to a constant)")
    rows = np.arange(len(trials))
    winners = trials[rows, chosen]
    win_counts = np.bincount(winners, minlength=n_items).astype(float)

    def objective(theta):
        u = theta[trials]
        top = u.max(axis=1)
        return float(np.sum(top + np.log(np.exp(u - top[:, None]).sum(axis=1))) - theta[winners].sum() + alpha * theta @ theta)

    def probabilities(theta):
        u = theta[trials]
        z = np.exp(u - u.max(axis=1, keepdims=True))
        return z / z.sum(axis=1, keepdims=True)

    def hessian(p):
        hess = 2 * alpha * np.eye(n_items)
        np.add.at(hess, (trials, trials), p)
        np.add.at(hess, (trials[:, :, None], trials[:, None, :]), -p[:, :, None] * p[:, None, :])
        return hess

    theta = np.zeros(n_items)
    value = objective(theta)
    for _ in range(100):
        p = probabilities(theta)
        grad = np.bincount(trials.ravel(), weights=p.ravel(), minlength=n_items) - win_counts + 2 * alpha * theta
        step = np.linalg.solve(hessian(p), grad)
        t = 1.0
        while t > 1e-8:
            trial_theta = theta - t * step
            trial_value = objective(trial_theta)
            if trial_value <= value:
                break
            t /= 2
        theta, value = trial_theta, trial_value
        if np.abs(t * step).max() < 1e-10:
            break
    cov = np.linalg.inv(hessian(probabilities(theta)))
    centre = np.eye(n_items) - 1.0 / n_items  # strengths are reported with mean 0
    cov = centre @ cov @ centre
    return theta - theta.mean(), np.sqrt(np.clip(np.diag(cov), 0, None))


@dataclass(frozen=True, kw_only=True)
class WeightFit:
    """Fitted weights per measure with what backs them."""

    method: str
    weights: Mapping[str, float]
    details: Mapping[str, Mapping[str, float | None]]  # per measure: correlation / se / p_value ...
    notes: tuple[str, ...]
    summary: Mapping[str, float | bool]  # numbers of the fit; "trustworthy": False when a guard spoke


def spearman_weights(
    *, names: Sequence[str], upright: np.ndarray, score_upright: np.ndarray, score_inverted: np.ndarray, cutoff: float = P_CUTOFF
) -> WeightFit:
    """SPEC §9: weights from rank correlations, per vase.

    ``upright (n_vases, 9)`` the measures of each vase's upright view (M1..M9 order);
    ``score_upright, score_inverted (n_vases,)`` SPEC §8 scores, NaN where a view was
    not tested. Style measures 1–5 against the better score (one-sided, ``p < cutoff``);
    smoothness two-sided without cut-off; orientation measures 7–9 against
    ``score_upright - score_inverted`` (one-sided, ``p < cutoff``; vases with both views).
    """
    from scipy.stats import spearmanr

    style, smooth, orient = measure_groups(names)
    upright = np.asarray(upright, dtype=float)
    best = np.fmax(score_upright, score_inverted)
    diff = np.asarray(score_upright, dtype=float) - np.asarray(score_inverted, dtype=float)
    weights, details, notes = {}, {}, []
    for j, name in enumerate(names):
        if name in orient:
            target, alternative, cut = diff, "greater", cutoff
        elif name in smooth:
            target, alternative, cut = best, "two-sided", None
        else:
            target, alternative, cut = best, "greater", cutoff
        ok = np.isfinite(target)
        x, y = upright[ok, j], target[ok]
        if ok.sum() < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
            weights[name] = 0.0
            details[name] = {"correlation": None, "p_value": None, "n": int(ok.sum())}
            notes.append(f"{name}: constant or fewer than 3 vases ({int(ok.sum())}); weight 0")
            continue
        res = spearmanr(x, y, alternative=alternative)
        rho, p = float(res.statistic), float(res.pvalue)
        keep = cut is None or p < cut
        weights[name] = rho if keep else 0.0
        details[name] = {"correlation": rho, "p_value": p, "n": int(ok.sum()), "kept": bool(keep), "test": alternative}
    scored = int(np.isfinite(best).sum())
    guards = []
    if scored < MIN_VASES:
        guards.append(f"too few data: {scored} vases with a score (fewer than {MIN_VASES}); the correlations are unreliable")
    cut_kept = [n for n in names if n not in smooth and details[n].get("kept")]
    smooth_p = [details[n]["p_value"] for n in smooth if details[n].get("p_value") is not None]
    if not cut_kept and all(p >= NULL_ALPHA for p in smooth_p):
        guards.append(f"no weight is distinguishable from 0: no style or orientation measure passes p < {cutoff:g} and "
                      f"smoothness has p >= {NULL_ALPHA:g}; the scores look like noise, do not evolve with these weights")
    return WeightFit(method="spearman", weights=weights, details=details, notes=tuple(notes + guards),
                     summary={"vases": float(len(upright)), "cutoff": cutoff, "trustworthy": not guards})


def conditional_logit(*, features: np.ndarray, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Maximum-likelihood conditional logit by Newton's method.

    ``features (n, k, m)``, ``chosen (n,)`` -> coefficients ``(m,)``, standard errors
    ``(m,)`` (inverse observed information) and the log-likelihood.
    """
    n, k, m = features.shape
    rows = np.arange(n)
    picked = features[rows, chosen].sum(axis=0)

    def loglike(w):
        u = features @ w
        top = u.max(axis=1)
        return float(u[rows, chosen].sum() - np.sum(top + np.log(np.exp(u - top[:, None]).sum(axis=1))))

    def moments(w):
        u = features @ w
        z = np.exp(u - u.max(axis=1, keepdims=True))
        p = z / z.sum(axis=1, keepdims=True)
        mean = np.einsum("nk,nkm->nm", p, features)
        info = np.einsum("nk,nkm,nkl->ml", p, features, features) - mean.T @ mean
        return picked - mean.sum(axis=0), info

    w = np.zeros(m)
    value = loglike(w)
    for _ in range(100):
        grad, info = moments(w)
        step = np.linalg.lstsq(info, grad, rcond=None)[0]
        t = 1.0
        while t > 1e-8:
            trial_w = w + t * step
            trial_value = loglike(trial_w)
            if trial_value >= value - 1e-12:
                break
            t /= 2
        w, value = trial_w, trial_value
        if np.abs(t * step).max() < 1e-10:
            break
    _, info = moments(w)
    cov = np.linalg.pinv(info)
    return w, np.sqrt(np.clip(np.diag(cov), 0, None)), value


def logit_weights(*, names: Sequence[str], features: np.ndarray, chosen: np.ndarray, engine: str = "newton") -> WeightFit:
    """Conditional logit: ``P(choose j | trial) ∝ exp(w · m_j)``.

    ``features (n_trials, k, n_measures)`` standardised measures of the shown items,
    ``chosen (n_trials,)`` the chosen slot. ``engine`` is ``newton`` (NumPy, fast) or
    ``statsmodels`` (``ConditionalLogit``, same estimate, slower). A measure that is
    constant within every trial cannot be identified: it gets weight 0 and a note.
    """
    from scipy.stats import chi2, norm

    features = np.asarray(features, dtype=float)
    chosen = np.asarray(chosen, dtype=np.int64)
    n, k, m = features.shape
    if chosen.shape != (n,):
        raise ValueError(f"chosen must be ({n},), got {chosen.shape}")
    if len(names) != m:
        raise ValueError(f"{len(names)} names for {m} measures")
    within = features - features.mean(axis=1, keepdims=True)
    usable = np.abs(within).max(axis=(0, 1)) > 1e-12
    notes = [f"{names[j]}: does not vary within any trial; weight 0" for j in np.flatnonzero(~usable)]
    x = features[:, :, usable]
    if engine == "newton":
        params, bse, llf = conditional_logit(features=x, chosen=chosen)
    elif engine == "statsmodels":
        params, bse, llf = _statsmodels_logit(x, chosen)
    else:
        raise ValueError(f"unknown engine {engine!r}: use newton or statsmodels")
    weights, details = {}, {}
    cols = iter(range(int(usable.sum())))
    for j, name in enumerate(names):
        if usable[j]:
            c = next(cols)
            z = float(params[c] / bse[c]) if bse[c] > 0 else None
            weights[name] = float(params[c])
            details[name] = {"weight": float(params[c]), "se": float(bse[c]), "z": z,
                             "p_value": float(2 * norm.sf(abs(z))) if z is not None else None}
        else:
            weights[name] = 0.0
            details[name] = {"weight": 0.0, "se": None, "z": None, "p_value": None}
    null = float(-n * np.log(k))
    free = int(usable.sum())
    lr_p = float(chi2.sf(max(2 * (llf - null), 0.0), free)) if free else 1.0
    singles = [d["p_value"] for d in details.values() if d["p_value"] is not None]
    guards = []
    if n < TRIALS_PER_MEASURE * m:
        guards.append(f"too few data: {n} trials for {m} measures (fewer than {TRIALS_PER_MEASURE} a measure); "
                      f"the weights are unreliable")
    if lr_p >= NULL_ALPHA or all(p >= NULL_ALPHA for p in singles):
        smallest = f"{min(singles):.2g}" if singles else "none"
        guards.append(f"no weight is distinguishable from 0 (all weights against 0: likelihood-ratio p = {lr_p:.2g}; "
                      f"smallest single p = {smallest}); the choices look like noise, do not evolve with these weights")
    summary = {"trials": float(n), "log_likelihood": float(llf), "null_log_likelihood": null,
               "likelihood_ratio_p": lr_p, "trustworthy": not guards}
    return WeightFit(method="logit", weights=weights, details=details, notes=tuple(notes + guards), summary=summary)


def _statsmodels_logit(x: np.ndarray, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    import warnings

    from statsmodels.discrete.conditional_models import ConditionalLogit

    n, k, m = x.shape
    endog = np.zeros((n, k))
    endog[np.arange(n), chosen] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = ConditionalLogit(endog.ravel(), x.reshape(n * k, m), groups=np.repeat(np.arange(n), k))
        result = model.fit(disp=False, method="newton", maxiter=100)
    return np.asarray(result.params), np.asarray(result.bse), float(result.llf)
