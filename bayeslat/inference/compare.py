"""Comparisons of posteriors: with the MLE, with the truth, with each other, between models.

:func:`crosscheck` sets each posterior against the MLE and its Cramer-Rao bound (where the
posterior is near Gaussian its mean lies within 0.2 CRB of the MLE and its sd within
[0.8, 1.25] CRB); :func:`posterior_shifts` against true and equivalent values;
:func:`overlap` and :func:`overlaps` measure how much two posteriors agree;
:func:`compare_models` ranks models by PSIS-LOO; :func:`format_table` prints any of these
row lists.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from bayeslat.errors import ModelError
from bayeslat.inference.arviz_io import loo
from bayeslat.inference.mle import FitResult
from bayeslat.inference.posterior import PosteriorResult

#: cross-check tolerances where the posterior is near Gaussian: |mean - MLE| in CRBs ...
CROSSCHECK_SHIFT = 0.2
#: ... and the range of sd / CRB
CROSSCHECK_SD_RATIO = (0.8, 1.25)


def crosscheck(fit_result: FitResult, posterior_result: PosteriorResult) -> list[dict]:
    """Posterior against MLE and its recommended bound, per parameter.

    The bound is ``fit_result.bounds`` (the white-noise CRB on the natural grid; the
    grid-corrected or process-noise bound where the fit formed one); the keys keep the
    name ``crb``. Each row: ``parameter, mean, sd, mle, crb, shift_crb = (mean - MLE)/CRB,
    sd_crb = sd/CRB, skewness`` (sample standardised third moment), ``flagged`` and
    ``reason``. A row is flagged when ``|shift_crb| > 0.2`` or ``sd_crb`` lies outside
    [0.8, 1.25] (or there is no CRB): there the posterior is not the Gaussian the bound
    describes, and the skewness helps say why.
    """
    if tuple(fit_result.names) != tuple(posterior_result.names):
        raise ModelError("the fit and the posterior have different parameters")
    mean, sd = posterior_result.mean, posterior_result.sd
    skew = stats.skew(posterior_result.flat, axis=0)
    rows = []
    for i, name in enumerate(fit_result.names):
        crb, mle = float(fit_result.bounds[i]), float(fit_result.values[i])
        with np.errstate(divide="ignore", invalid="ignore"):
            shift, ratio = (mean[i] - mle) / crb, sd[i] / crb
        reasons = []
        if not (np.isfinite(crb) and crb > 0):
            reasons.append("no Cramer-Rao bound")
        else:
            if abs(shift) > CROSSCHECK_SHIFT:
                reasons.append(f"|mean - MLE| = {abs(shift):.2f} CRB > {CROSSCHECK_SHIFT}")
            lo, hi = CROSSCHECK_SD_RATIO
            if not lo <= ratio <= hi:
                reasons.append(f"sd/CRB = {ratio:.2f} outside [{lo}, {hi}]")
        rows.append({"parameter": name, "mean": float(mean[i]), "sd": float(sd[i]),
                     "mle": mle, "crb": crb, "shift_crb": float(shift),
                     "sd_crb": float(ratio), "skewness": float(skew[i]),
                     "flagged": bool(reasons), "reason": "; ".join(reasons)})
    return rows


def posterior_shifts(results_by_case: dict[str, PosteriorResult], truth: dict[str, float],
                     equivalent: dict | None = None) -> list[dict]:
    """Where each case's posterior sits relative to the truth and the equivalent values.

    Parameters
    ----------
    results_by_case : dict of {str: PosteriorResult}
        Posteriors keyed by case (e.g. "I", "II", "III").
    truth : dict of {str: float}
        True derivative values.
    equivalent : dict, optional
        Equivalent (quasi-steady) values: ``{name: value}`` for every case, or
        ``{case: {name: value}}`` per case.

    Returns
    -------
    list of dict
        One row per (derivative, case), derivatives in model order: ``parameter, case,
        mean, sd, truth, z_truth = (mean - truth)/sd, equivalent,
        z_equivalent = (mean - equivalent)/sd`` (None where no value is given). Only
        model parameters (not the boundary nuisance) are listed.
    """
    equivalent = equivalent or {}
    per_case = bool(equivalent) and all(isinstance(v, dict) for v in equivalent.values())
    names: list[str] = []
    for res in results_by_case.values():
        model_names = res.names[:res.posterior.likelihood.n_model]
        names += [nm for nm in model_names if nm not in names]
    rows = []
    for name in names:
        for case, res in results_by_case.items():
            if name not in res.names:
                continue
            draws = res.samples(name)
            mean, sd = float(draws.mean()), float(draws.std(ddof=1))
            eq_map = equivalent.get(case, {}) if per_case else equivalent
            t, e = truth.get(name), eq_map.get(name)
            rows.append({"parameter": name, "case": case, "mean": mean, "sd": sd,
                         "truth": None if t is None else float(t),
                         "z_truth": None if t is None else (mean - t) / sd,
                         "equivalent": None if e is None else float(e),
                         "z_equivalent": None if e is None else (mean - e) / sd})
    return rows


def overlap(samples_a: np.ndarray, samples_b: np.ndarray, *, grid_points: int = 512,
            max_samples: int = 10000) -> float:
    """Bhattacharyya coefficient of two 1-D posteriors: 1 identical, 0 disjoint.

    ``BC = integral sqrt(p_a(x) p_b(x)) dx`` with each density a Gaussian KDE (scipy,
    Scott's bandwidth) evaluated on one common grid spanning both samples plus 4
    bandwidths, integrated by the trapezoid rule. Samples longer than ``max_samples``
    are thinned evenly (deterministic). The KDE's smoothing widens both densities a
    little, which biases BC slightly upward (for N(0,1) vs N(1,1) and 10000 draws:
    +0.003 on exp(-1/8)).
    """
    a, b = (_evenly(np.asarray(x, float).ravel(), max_samples) for x in (samples_a, samples_b))
    if a.size < 2 or b.size < 2:
        raise ModelError("overlap needs at least two samples of each posterior")
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        raise ModelError("overlap needs samples that vary (a constant sample has no density)")
    kde_a, kde_b = stats.gaussian_kde(a), stats.gaussian_kde(b)
    pad = 4 * max(math.sqrt(kde_a.covariance[0, 0]), math.sqrt(kde_b.covariance[0, 0]))
    grid = np.linspace(min(a.min(), b.min()) - pad, max(a.max(), b.max()) + pad, grid_points)
    bc = np.trapezoid(np.sqrt(kde_a(grid) * kde_b(grid)), grid)
    return float(min(bc, 1.0))


def _evenly(x: np.ndarray, limit: int) -> np.ndarray:
    return x if x.size <= limit else x[np.linspace(0, x.size - 1, limit).astype(int)]


def overlaps(result_a: PosteriorResult, result_b: PosteriorResult) -> dict[str, float]:
    """:func:`overlap` for every parameter the two posteriors share."""
    return {name: overlap(result_a.samples(name), result_b.samples(name))
            for name in result_a.names if name in result_b.names}


def compare_models(idatas: dict) -> list[dict]:
    """PSIS-LOO per model on the per-frequency log-likelihood, ranked best first.

    PSIS-LOO is :func:`bayeslat.inference.arviz_io.loo`; ``d_elpd`` and ``d_se`` are the
    difference to the best model and its standard error from the pointwise differences
    (as arviz's compare does). Rows: ``model, rank, elpd_loo, se, p_loo, d_elpd, d_se,
    max_pareto_k, n_bad_k`` (k above ``good_k``: 0.7, or arviz 1.x's sample-size
    threshold), ``warning`` and ``messages`` (arviz's warnings, recorded, not hidden).
    """
    if not idatas:
        raise ModelError("compare_models needs at least one model")
    rows, pointwise = [], {}
    for label, idata in idatas.items():
        res = loo(idata)
        k = res["pareto_k"]
        rows.append({"model": label, "elpd_loo": res["elpd_loo"], "se": res["se"],
                     "p_loo": res["p_loo"], "max_pareto_k": float(np.max(k)),
                     "n_bad_k": int(np.sum(k > res["good_k"])), "good_k": res["good_k"],
                     "warning": res["warning"], "messages": res["messages"]})
        pointwise[label] = res["elpd_i"]
    rows.sort(key=lambda r: -r["elpd_loo"])
    best = pointwise[rows[0]["model"]]
    for rank, row in enumerate(rows, start=1):
        diff = best - pointwise[row["model"]]
        row["rank"] = rank
        row["d_elpd"] = float(diff.sum())
        row["d_se"] = float(math.sqrt(diff.size * np.var(diff))) if rank > 1 else 0.0
    return rows


def format_table(rows: list[dict], columns: list[str] | None = None, digits: int = 4) -> str:
    """A plain-text table of rows (as returned by the functions above)."""
    if not rows:
        return ""
    columns = columns or [c for c in rows[0] if not isinstance(rows[0][c], (list, dict))]

    def cell(v):
        if isinstance(v, float):
            return f"{v:.{digits}g}"
        return "" if v is None else str(v)

    text = [[cell(r.get(c)) for c in columns] for r in rows]
    width = [max(len(c), *(len(t[j]) for t in text)) for j, c in enumerate(columns)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, width))]
    lines += ["  ".join(t.rjust(w) for t, w in zip(row, width)) for row in text]
    return "\n".join(lines)
