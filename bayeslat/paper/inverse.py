"""What lag the paper's Table 1 implies: the scales of Eqs. 1-3 fitted to its cases II/III.

Three scales, each 1 for our physics (the fitted forms of :mod:`bayeslat.aero.indicial`):

- ``time``: the aileron vortex system's lags (Eqs. 2 and 3) run ``time`` times faster
  (the forms' speed u times ``time``: the wake reaches the tail ``time`` times sooner, the
  effective delay of Eq. 2 is divided by it);
- ``beta_transient``: the sideslip sidewash transient of Eq. 1 (its D and F) times it;
- ``lagging``: the fraction of the aileron sidewash that lags (Eq. 2's I times it; the
  rest acts at once).

No scale changes a steady value, so the case II and III models, which see only the
steady vortex terms, are the same for every scale: only the case I data change. The
objective: noise-free case I data simulated with the scaled forms, fitted by case II (on
noise-free data the MLE is the equivalent-derivative limit the paper's estimates tend to);
case III's estimates are case II's with the Eq. 18 offsets added to the aileron
derivatives (the two cases are one model reparametrised); the misfit is the sum over
cases II/III and the 14 derivatives of ((ours - paper) / paper's bound)^2.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import quad
from scipy.optimize import least_squares
from scipy.stats import spearmanr

from bayeslat.aero.forms import UnsteadyForms
from bayeslat.aero.indicial import unsteady_forms
from bayeslat.aircraft import load_aircraft
from bayeslat.model.equivalent import aileron_offsets
from bayeslat.paper import published
from bayeslat.paper.experiments import StudySettings, fit_on_forms

SCALE_NAMES = ("time", "beta_transient", "lagging")
PHYSICAL = (1.0, 1.0, 1.0)
#: the paper's case II/III estimates and bounds: case -> derivative -> (estimate, bound)
SEED = {"II": published.TABLE1_CASE2, "III": published.TABLE1_CASE3}
NAMES = tuple(published.TABLE1_TRUE)
#: the two input forms of the Table 3 check
TABLE3_FORMS = ("paper", "3211")


def lag_forms(forms: UnsteadyForms, time: float = 1.0, beta_transient: float = 1.0,
              lagging: float = 1.0) -> UnsteadyForms:
    """The fitted Eq. 1-3 forms with their lags scaled (module docstring); steady values kept."""
    f1, f2, f3 = forms.sidewash_beta, forms.sidewash_aileron, forms.downwash_aileron
    return dataclasses.replace(
        forms,
        sidewash_beta=dataclasses.replace(f1, D=f1.D * beta_transient, F=f1.F * beta_transient),
        sidewash_aileron=dataclasses.replace(f2, u=f2.u * time, I=f2.I * lagging),
        downwash_aileron=dataclasses.replace(f3, u=f3.u * time))


def effective_delay(form) -> float:
    """The lag integral int_0^inf (1 - d_sigma2(t)/ss) dt of an Eq. 2 form, s."""
    value, _ = quad(lambda t: 1.0 - float(form(np.array([t]))[0]) / form.ss, 0.0, np.inf,
                    limit=200)
    return value


def estimates_at(settings: StudySettings, scales: Sequence[float] = PHYSICAL,
                 input: str | None = None, data=None) -> dict[str, dict[str, float]]:
    """Our noise-free case II and III estimates on case I data with the scaled lags.

    ``data``: that case I maneuver if already simulated (at :data:`PHYSICAL` scales it is
    :func:`bayeslat.paper.experiments.simulate_truth`'s). Returns {"II": {derivative:
    estimate}, "III": {...}} (case III from case II and the Eq. 18 offsets).
    """
    ac = load_aircraft(settings.aircraft)
    forms = lag_forms(unsteady_forms(ac), *scales)
    r = fit_on_forms(settings, forms, "II", input=input, aircraft=ac, data=data)
    two = {n: r.value(n) for n in NAMES}
    offsets = aileron_offsets(ac, forms)
    return {"II": two, "III": {n: v + offsets.get(n, 0.0) for n, v in two.items()}}


def seed_z(estimates: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """(ours - paper) / paper's bound per case (II, III) and derivative."""
    return {c: {n: (estimates[c][n] - SEED[c][n][0]) / SEED[c][n][1] for n in NAMES}
            for c in SEED}


def misfit(estimates: dict[str, dict[str, float]]) -> float:
    """Sum over cases II/III and the 14 derivatives of ((ours - paper) / bound)^2."""
    return float(sum(z**2 for case in seed_z(estimates).values() for z in case.values()))


def objective(settings: StudySettings, scales: Sequence[float] = PHYSICAL) -> float:
    """:func:`misfit` of :func:`estimates_at` ``scales``."""
    return misfit(estimates_at(settings, scales))


class _BudgetSpent(Exception):
    """Raised by :func:`fit_scales`' objective when its evaluations are used up."""


def fit_scales(settings: StudySettings, grid: dict[str, Sequence[float]], max_evaluations: int,
               evaluate: Callable | None = None) -> dict:
    """The scales that minimise :func:`objective`: a small grid, then least squares.

    ``grid`` gives the values of ``time`` and ``beta_transient`` tried (``lagging`` 1);
    from the best grid point a trust-region least squares (scipy's ``trf``) on the 28
    residuals (ours - paper) / paper's bound refines all three scales, in log(time),
    beta_transient and lagging (bounded to [0, 1]), with a forward-difference Jacobian
    (3 evaluations), until the step is below 1e-3 of the scales or ``max_evaluations``
    evaluations in all (the grid is evaluated in full whatever the budget).
    ``evaluate(scales) -> estimates`` defaults to :func:`estimates_at`.

    Returns {"scales": best (time, beta_transient, lagging), "misfit": its misfit,
    "estimates": its estimates, "history": [(scales, misfit)] in evaluation order,
    "evaluated": {scales: estimates}}.
    """
    evaluate = evaluate or (lambda sc: estimates_at(settings, sc))
    memo: dict = {}
    history: list = []
    limit = [math.inf]                 # no budget while the grid is evaluated

    def run(scales) -> np.ndarray:
        """The residuals at ``scales`` (rounded to 1e-6: revisited points cost nothing)."""
        key = tuple(round(float(v), 6) for v in scales)
        if key not in memo:
            if len(memo) >= limit[0]:
                raise _BudgetSpent
            est = evaluate(key)
            memo[key] = (misfit(est), est)
            history.append((key, memo[key][0]))
        z = seed_z(memo[key][1])
        return np.array([z[c][n] for c in SEED for n in NAMES])

    for t in grid["time"]:
        for b in grid["beta_transient"]:
            run((t, b, 1.0))
    best = min(memo, key=lambda k: memo[k][0])
    limit[0] = max_evaluations
    if len(memo) < max_evaluations:
        x0 = np.array([math.log(best[0]), best[1], best[2]])
        try:
            least_squares(lambda x: run((math.exp(x[0]), x[1], x[2])), x0, method="trf",
                          bounds=([-np.inf, -np.inf, 0.0], [np.inf, np.inf, 1.0]),
                          diff_step=1e-3, xtol=1e-3, ftol=1e-6)
        except _BudgetSpent:
            pass
    best = min(memo, key=lambda k: memo[k][0])
    return {"scales": best, "misfit": memo[best][0], "estimates": memo[best][1],
            "history": history, "evaluated": {k: v[1] for k, v in memo.items()}}


def table3_changes(settings: StudySettings, scales: Sequence[float],
                   forms: tuple[str, str] = TABLE3_FORMS,
                   first: dict | None = None, second_data=None) -> dict[str, dict[str, float]]:
    """% change of the noise-free case II/III estimates between two input forms.

    As the paper's Table 3 (100 |b - a| / |a|), on noise-free data: the systematic part of
    the change, which the 5 % noise of the paper's table adds scatter to. ``first``: the
    estimates on the first form if known (:func:`estimates_at`); ``second_data``: the case
    I maneuver flown with the second form, if already simulated.
    """
    a = first if first is not None else estimates_at(settings, scales, input=forms[0])
    b = estimates_at(settings, scales, input=forms[1], data=second_data)
    return {c: {n: 100 * abs(b[c][n] - a[c][n]) / max(abs(a[c][n]), 1e-12) for n in a[c]}
            for c in ("II", "III")}


def table3_agreement(changes: dict[str, dict[str, float]]) -> dict[str, float]:
    """How our case II/III % changes agree with the paper's Table 3 (its 9 derivatives each).

    ``within_factor_2``: how many of the 18 are within a factor 2 of the paper's;
    ``median_log10_ratio``: median |log10(ours / paper)|; ``rank_correlation``: Spearman's
    rho over the 18 pairs.
    """
    ours, theirs = [], []
    for c in ("II", "III"):
        for n, v in published.TABLE3[c].items():
            ours.append(max(changes[c][n], 1e-6))
            theirs.append(v)
    ours, theirs = np.array(ours), np.array(theirs)
    ratio = np.abs(np.log10(ours / theirs))
    rho = float(spearmanr(ours, theirs).statistic)
    return {"within_factor_2": int(np.sum(ratio <= math.log10(2))), "pairs": len(ours),
            "median_log10_ratio": float(np.median(ratio)), "rank_correlation": rho}
