"""Output-error maximum likelihood in the frequency domain with Cramer-Rao bounds.

Levenberg-Marquardt on J(theta) = sum_k v_k^H S^{-1} v_k with exact sensitivities; the
noise covariance S is estimated from the start's residuals, Levenberg-Marquardt runs to
convergence at it, and from then on S is re-estimated from the residuals before every
Gauss-Newton step, the iterates Anderson-accelerated (docs/model.md section 6; the
iterations are :mod:`bayeslat.inference.iterations`). Convergence: S settled, and at that
S the relative cost change below ``rtol`` or every step below ``step_tol`` Cramer-Rao
bounds.

Bounds: CRB = sqrt(diag F^{-1}), F = 2 Re sum_k J_k^H S^{-1} J_k. Optionally
(``coloured=True``) Morelli & Klein's correction for coloured residuals: the covariance
F^{-1} (sum_k sum_l J_k^H S^{-1} R_{k-l} S^{-1} J_l) F^{-1} with the residual
autocorrelation R across neighbouring frequencies (lags up to ``max_lag``).

Gaussian priors on parameters (:mod:`bayeslat.inference.priors`) add their penalty
(theta - mu)^2 / (2 sd^2) to the cost, 1/sd^2 to the information and (theta - mu)/sd^2 to
the gradient: the estimate is then the MAP, and its bounds include the prior.

Identifiability is checked, not assumed: a parameter whose sensitivity is zero on the
data (e.g. a rudder derivative when the rudder never moved) gets no bound (NaN) and a
warning naming it; bounds larger than the value, and pairwise correlations above 0.98,
are warned about too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bayeslat.inference.grid_bounds import grid_corrected
from bayeslat.inference.iterations import (at_optimum, lm_fixed_noise, noise_floor,
                                           noise_updates, profile_polish, quadratic_cost,
                                           regularised)
from bayeslat.inference.likelihood import Likelihood, information, score
from bayeslat.inference.priors import GaussianPenalty, describe_priors
from bayeslat.inference.summary import parameter_table
from bayeslat.names import OUTPUT_NAMES


@dataclass(frozen=True)
class FitResult:
    """An MLE: estimates, Cramer-Rao bounds and everything needed to judge them."""

    names: tuple[str, ...]
    values: np.ndarray
    crb: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    noise_covariance: np.ndarray
    converged: bool
    iterations: int
    cost: float
    log_likelihood: float
    n_model: int
    fixed: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    crb_coloured: np.ndarray | None = None
    information: dict = field(default_factory=dict)
    #: the bound the package recommends for each parameter: the white-noise or
    #: process-noise bound, corrected for the correlation of bins on the grid
    recommended: np.ndarray | None = None
    #: how ``recommended`` was formed (a sentence for the reports)
    bound_method: str = "Cramer-Rao bound (white noise, bins independent)"
    #: the process-noise model as FIT.json reports it (None: white noise)
    noise_model: dict | None = None
    #: the fitted noise model the posterior reuses (a NoiseState, or None)
    noise_state: object = None
    #: the box (lower, upper) the estimates were held in, one entry per free parameter
    limits: tuple[np.ndarray, np.ndarray] | None = None
    #: the Gaussian priors of the fit, {name: (mean, sd)} (the estimate is their MAP)
    priors: dict = field(default_factory=dict)

    def summary(self) -> str:
        """The parameter table ``bayeslat estimate`` prints (see ``inference.summary``)."""
        return parameter_table(self)

    @property
    def model_values(self) -> np.ndarray:
        return self.values[:self.n_model]

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def bound(self, name: str) -> float:
        """The white-noise Cramer-Rao bound of ``name``."""
        return float(self.crb[self.names.index(name)])

    @property
    def bounds(self) -> np.ndarray:
        """The recommended bound of every free parameter (``crb`` if none was formed)."""
        return self.crb if self.recommended is None else self.recommended

    def recommended_bound(self, name: str) -> float:
        """The recommended bound of ``name`` (see ``recommended``)."""
        return float(self.bounds[self.names.index(name)])

    def as_dict(self) -> dict[str, dict]:
        """{name: {value, crb, fixed}} for free and fixed parameters alike."""
        out = {}
        for i, n in enumerate(self.names):
            entry = {"value": float(self.values[i]), "crb": _finite_or_none(self.crb[i]),
                     "bound": _finite_or_none(self.bounds[i]), "fixed": False}
            if self.crb_coloured is not None:
                entry["crb_coloured"] = _finite_or_none(self.crb_coloured[i])
            out[n] = entry
        for n, v in self.fixed.items():
            out[n] = {"value": float(v), "crb": None, "bound": None, "fixed": True}
        return out


def _finite_or_none(x: float):
    return float(x) if np.isfinite(x) else None



def fit(likelihood: Likelihood, theta0: np.ndarray | None = None, *, max_iter: int = 200,
        rtol: float = 1e-10, step_tol: float = 1e-6, s_tol: float = 1e-6,
        max_outer: int = 200, coloured: bool = False, max_lag: int = 10,
        S: np.ndarray | None = None) -> FitResult:
    """Maximum-likelihood estimate by Levenberg-Marquardt (see module docstring).

    Levenberg-Marquardt iterates at the start's noise covariance S until the relative
    cost change is below ``rtol`` or every step is below ``step_tol`` bounds; then S is
    re-estimated from the residuals before every further step (up to ``max_outer``
    updates; :func:`~bayeslat.inference.iterations.noise_updates`), until it changes by
    less than ``s_tol`` (relative Frobenius norm) and the step at it meets the same test.
    ``S`` given fixes the noise covariance instead (known noise). ``max_iter`` limits
    the steps in all. The result's S is the one of the final residuals.
    """
    L = likelihood
    theta = np.array(L.theta0 if theta0 is None else theta0, dtype=float)
    lo_m, hi_m = L.model.parameter_set.bounds
    lo = np.concatenate([lo_m, np.full(len(L.nuisance_names), -np.inf)])
    hi = np.concatenate([hi_m, np.full(len(L.nuisance_names), np.inf)])
    theta = np.clip(theta, lo, hi)          # a start outside the box (narrowed bounds)
    estimate_S = S is None
    penalty = GaussianPenalty(L)
    v, J = L.residuals_and_jacobian(theta)
    if estimate_S:
        S = regularised(L.noise_covariance(v), L.data.Z)
    warnings: list[str] = []
    state = {"lam": 1e-3}
    theta, v, J, total, inner_ok = lm_fixed_noise(
        L, theta, v, J, S, lo, hi, max_iter, rtol, step_tol, state, penalty)
    converged = inner_ok and not estimate_S
    if estimate_S and inner_ok:
        theta, v, J, S, steps, converged, inner_ok = noise_updates(
            L, theta, v, J, S, lo, hi, max_iter - total, max_outer, rtol, step_tol, s_tol,
            state, penalty)
        total += steps
    if not converged and estimate_S and inner_ok and "sidpac" not in L.noise:
        # the maximum-likelihood forms: finish on the profiled objective m ln det S(theta)
        # itself, whose gradient the sensitivities give
        theta, v, J, extra, converged = profile_polish(L, theta, lo, hi, penalty)
        total += extra
    if estimate_S:
        S = regularised(L.noise_covariance(v), L.data.Z)    # the final residuals' S
    if not converged and at_optimum(J, v, S, step_tol, penalty.gradient(theta),
                                    penalty.precision):
        # the noise-covariance loop may stall on data the model fits (almost) exactly,
        # while theta sits at the optimum: judge convergence by the optimum itself
        converged = True
    if not converged:
        warnings.append(f"not converged after {total} iterations "
                        f"(limit {max_iter}; noise covariance updates {max_outer})")
    it = total
    Sinv = np.linalg.inv(S)
    cost = quadratic_cost(v, Sinv) + penalty.value(theta)
    F = information(J, Sinv) + np.diag(penalty.precision)
    cov, crb, info_warn = _bounds(F, L.names, theta, L.n_model)
    warnings += info_warn
    corr = _correlation(cov)
    warnings += _correlation_warnings(corr, L.names[:L.n_model])
    warnings += _stability_warnings(L.model, theta[:L.n_model])
    if estimate_S:
        warnings += _noise_floor_warnings(S, L.data.Z, L.output_names)
    crb_col = None
    if coloured:
        cov_c = _coloured_covariance(J, v, Sinv, cov, max_lag)
        crb_col = np.sqrt(np.clip(np.diag(cov_c), 0, None))
        crb_col[~np.isfinite(crb)] = np.nan
    recommended_cov, method = grid_corrected(
        cov, L.grid_blocks(J, np.broadcast_to(S, (L.data.m,) + S.shape)),
        "Cramer-Rao bound (white noise)")
    recommended = np.sqrt(np.clip(np.diag(recommended_cov), 0, None))
    recommended[~np.isfinite(crb)] = np.nan
    at_bound = [n for n, x, a, b in zip(L.names, theta, lo, hi) if x <= a or x >= b]
    if at_bound:
        warnings.append(f"estimate at its bound: {', '.join(at_bound)}")
    ll = float(L.per_frequency_loglike(theta, S).sum())
    ps = L.model.parameter_set
    fixed = {p.name: p.value for p in ps.parameters if not p.free}
    priors = {p.name: p.prior for p in ps.parameters if p.free and p.prior is not None}
    return FitResult(
        names=L.names, values=theta, crb=crb, covariance=cov, correlation=corr,
        noise_covariance=S, converged=converged, iterations=it, cost=cost,
        log_likelihood=ll, n_model=L.n_model, fixed=fixed, warnings=tuple(warnings),
        crb_coloured=crb_col, recommended=recommended, bound_method=method, limits=(lo, hi),
        priors=priors,
        information={"fisher": F, "curvature": F, "recommended_covariance": recommended_cov})






def _stability_warnings(model, theta) -> list[str]:
    """Say so when the estimated model is unstable (a positive-real eigenvalue)."""
    eig = model.eigenvalues(theta)
    unstable = eig[(eig.real > 0) & (eig.imag >= -1e-9 * np.abs(eig))]
    if not unstable.size:
        return []
    modes = ", ".join(f"{e.real:.3g}" if abs(e.imag) <= 1e-9 * abs(e) else
                      f"{e.real:.3g}{e.imag:+.3g}j" for e in unstable)
    doubling = math.log(2) / float(np.max(unstable.real))
    return [f"the estimated model is unstable: eigenvalue(s) {modes} 1/s with positive real "
            f"part (amplitude doubles in {doubling:.3g} s); the frequency-domain fit holds on "
            "the finite record, a simulation of the model diverges"]


def _noise_floor_warnings(S, Z, outputs) -> list[str]:
    """Say so when an output's noise variance sits at the regularising floor."""
    floor = noise_floor(Z)
    at = [outputs[i] for i in range(S.shape[0]) if np.real(S[i, i]) <= 1.01 * floor[i]]
    if not at:
        return []
    return [f"noise variance of {', '.join(at)} at its floor (1e-12 of the output's power): "
            "noise-free or perfectly predicted, fitted as if noise-free; the bounds lean on it"]




#: a bound above max(|estimate|, this) flags a derivative as poorly identifiable
IDENTIFIABLE_SCALE = 0.1


def _bounds(F: np.ndarray, names, theta, n_model):
    n = F.shape[0]
    diag = np.diag(F)
    informative = diag > 1e-14 * max(diag.max(), 1e-300)
    warnings = []
    cov = np.full((n, n), np.nan)
    idx = np.flatnonzero(informative)
    sub = F[np.ix_(idx, idx)]
    cond = np.linalg.cond(sub) if idx.size else np.inf
    if cond > 1e14:
        warnings.append(f"information matrix near singular (condition {cond:.2g}): "
                        "some parameter combinations are not identifiable")
        inv = np.linalg.pinv(sub)
    else:
        inv = np.linalg.inv(sub)
    cov[np.ix_(idx, idx)] = inv
    crb = np.sqrt(np.clip(np.diag(cov), 0, None))
    crb[~informative] = np.nan
    for i in np.flatnonzero(~informative):
        warnings.append(f"{names[i]}: no information in these data (zero sensitivity: "
                        "the input or state it multiplies is not excited in the band); "
                        "held at its start value, no bound")
    for i in idx:
        if i < n_model and crb[i] > max(abs(theta[i]), IDENTIFIABLE_SCALE):
            warnings.append(f"{names[i]}: poorly identifiable (bound {crb[i]:.3g} exceeds "
                            f"the estimate {theta[i]:.3g})")
    return cov, crb, warnings


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        return cov / np.outer(d, d)


def _correlation_warnings(corr: np.ndarray, names) -> list[str]:
    out = []
    n = len(names)
    for i in range(n):
        for j in range(i + 1, n):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > 0.98:
                out.append(f"{names[i]} and {names[j]} highly correlated "
                           f"(r = {corr[i, j]:.3f}): estimated as a combination")
    return out


def _coloured_covariance(J, v, Sinv, cov, max_lag):
    """Morelli-Klein coloured-residual covariance (frequency-domain analogue)."""
    m = v.shape[0]
    W = np.einsum("ij,kjp->kip", Sinv, J)           # S^{-1} J_k: (m, 5, P)
    inner = np.zeros((J.shape[2], J.shape[2]))
    for lag in range(-max_lag, max_lag + 1):
        a = slice(max(0, lag), m + min(0, lag))
        b = slice(max(0, -lag), m - max(0, lag))
        R = np.einsum("ki,kj->ij", v[a], v[b].conj()) / m   # residual autocorrelation
        inner += 2 * np.real(np.einsum("kip,ij,kjq->pq", W[a].conj(), R, W[b]))
    good = np.isfinite(np.diag(cov))
    c = np.where(np.isfinite(cov), cov, 0)
    out = c @ inner @ c
    out[~good] = np.nan
    out[:, ~good] = np.nan
    return out


def equation_error_start(likelihood: Likelihood) -> np.ndarray:
    """Starting values from frequency-domain equation error (all states measured).

    Each state equation, ``s (M X)_r - (F_kin X)_r = Q_r (Cx_r X + Cu_r U)`` with the
    measured X, is linear in the derivatives (the derivative piece is linear; other
    pieces stay at their values), so a least-squares regression per equation gives a
    start close enough for output error on real data. Boundary terms enter as extra
    regressors. Parameters the regression cannot see keep their model values.
    """
    theta = likelihood.theta0.copy()
    theta[:likelihood.n_model] = equation_error_values((likelihood,))
    return theta


def equation_error_values(likelihoods) -> np.ndarray:
    """The model parameters :func:`equation_error_start` gives, from the equations of
    one or several maneuvers (segments) stacked: the derivatives shared, each segment's
    boundary term its own regressors."""
    first = likelihoods[0]
    model = first.model
    theta = model.theta0.copy()
    rows = [_equation_rows(L) for L in likelihoods]
    for r in range(3):
        cols = [p for p in range(theta.size)
                if any(np.any(np.abs(reg[p, :, r]) > 0) for _, reg, _, _ in rows)]
        if not cols:
            continue
        # each segment's boundary columns its own: block-diagonal beside the shared ones
        widths = [extra.shape[1] for _, _, _, extra in rows]
        blocks = []
        for i, (_, reg, Q, extra) in enumerate(rows):
            m = extra.shape[0]
            blocks.append(np.concatenate([Q[r] * reg[cols, :, r].T,      # (m, k)
                                          np.zeros((m, sum(widths[:i])), complex), extra,
                                          np.zeros((m, sum(widths[i + 1:])), complex)], axis=1))
        Afull = np.concatenate(blocks)
        b = np.concatenate([lhs[:, r] for lhs, _, _, _ in rows])
        Areal = np.concatenate([Afull.real, Afull.imag])
        breal = np.concatenate([b.real, b.imag])
        sol = np.linalg.lstsq(Areal, breal, rcond=None)[0]
        theta[cols] = sol[:len(cols)]
    lo, hi = model.parameter_set.bounds
    return np.clip(theta, lo * 0.99, hi * 0.99)


def _equation_rows(L: Likelihood):
    """One maneuver's state equations as regressions: the left sides less the pieces
    other than theta (m, 3), the regressors (P, m, 3), Q (3,) and the boundary columns."""
    model, data = L.model, L.data
    X = data.Z[:, :4]
    U = data.U
    th0 = model.theta0.copy()
    eq = model.state_equation(th0, data.omega)
    s = 1j * data.omega
    Q = eq.Q
    lhs_all = s[:, None] * (X @ eq.M.T) - X @ eq.F_kin.T                 # (m, 4)
    base_x = np.einsum("mrc,mc->mr", eq.Cx, X) + np.einsum("mrc,mc->mr", eq.Cu, U)
    reg = (np.einsum("pmrc,mc->pmr", eq.dCx, X)
           + np.einsum("pmrc,mc->pmr", eq.dCu, U))                       # (P, m, 3)
    lin = base_x - np.einsum("p,pmr->mr", th0, reg)                      # pieces other than theta
    lhs = np.stack([lhs_all[:, r] - Q[r] * lin[:, r] for r in range(3)], axis=1)
    return lhs, reg, Q, _boundary_regressors(L)


def _boundary_regressors(L: Likelihood) -> np.ndarray:
    """Columns for the unknown boundary term of one state equation (none: no columns)."""
    if L.boundary == "none":
        return np.zeros((L.data.m, 0), complex)
    if L.boundary == "delta":
        return np.ones((L.data.m, 1), complex)
    return np.stack([np.ones(L.data.m, complex),
                     np.exp(-1j * L.data.omega * L.data.duration)], axis=1)


def fit_json(result: FitResult, likelihood: Likelihood) -> dict:
    """The FIT.json document of a fit: per parameter value, crb (white-noise bound), bound
    (the recommended one), fixed; the noise model; the labelled correlation matrix."""
    model, data = likelihood.model, likelihood.data
    return {
        "model": model.case,
        "aircraft": model.aircraft.name,
        **data_json(likelihood),
        **result_json(result, OUTPUT_NAMES, model),
        "source": data.source,
        "aileron_sign": aileron_sign(data),
    }


def data_json(likelihood: Likelihood) -> dict:
    """What FIT.json says of one maneuver's frequency data and boundary and noise forms."""
    data = likelihood.data
    return {
        "band_rad_s": [data.band[0], data.band[1]],
        "n_frequencies": int(data.m),
        "grid": "natural 2*pi*k/T" if data.natural else
                f"uniform step {data.settings.get('step_rad_s')} rad/s",
        "detrended": bool(data.detrended),
        "boundary": likelihood.boundary,
        "noise_form": likelihood.noise,
    }


def aileron_sign(data) -> str:
    """The aileron sign convention of a maneuver's data, as FIT.json states it."""
    return (data.settings.get("aileron_sign", "bayeslat") + ": positive da gives a positive "
            "rolling moment (SIDPAC's Clda, Cnda have the opposite sign)")


def result_json(result: FitResult, outputs, model) -> dict:
    """What FIT.json says of a fit: convergence, parameters, noise, priors (of ``model``),
    correlation, warnings (``outputs`` labels the rows of the noise covariance)."""
    params = result.as_dict()
    return {
        "converged": bool(result.converged),
        "iterations": int(result.iterations),
        "cost": float(result.cost),
        "log_likelihood": float(result.log_likelihood),
        "parameters": params,
        "free_parameters": list(result.names),
        "noise_covariance": np.real(result.noise_covariance).tolist(),
        "outputs": list(outputs),
        "priors": describe_priors(model),
        "correlation": {"parameters": list(result.names[:result.n_model]),
                        "matrix": [[_finite_or_none(c) for c in row[:result.n_model]]
                                   for row in result.correlation[:result.n_model]]},
        "warnings": list(result.warnings),
        "bound_method": result.bound_method,
        "noise_model": result.noise_model or {"decision": "off", "mode": "off"},
    }


def prediction_error(likelihood: Likelihood, theta: np.ndarray) -> dict[str, float]:
    """Relative output error of a model on (other) data: ||Z - Y|| / ||Z|| per output.

    ``theta`` holds the model parameters (nuisance boundary parameters, if the
    likelihood has any, are fitted by linear least squares here, since another
    maneuver's boundary values are not predictions). Frequency-domain, over the
    likelihood's band; also the mean over outputs as ``"mean"``.
    """
    L = likelihood
    theta = np.asarray(theta, float)[:L.n_model]
    full = np.concatenate([theta, L.nuisance0])
    if L.nuisance_names:
        v, J = L.residuals_and_jacobian(full)
        Jn = J[..., L.n_model:].reshape(-1, len(L.nuisance_names))
        A = np.concatenate([Jn.real, Jn.imag])
        b = np.concatenate([v.ravel().real, v.ravel().imag])
        full[L.n_model:] += np.linalg.lstsq(A, b, rcond=None)[0]
    v = L.residuals(full)
    err = np.linalg.norm(v, axis=0) / np.linalg.norm(L.data.Z, axis=0)
    out = dict(zip(OUTPUT_NAMES, err.tolist()))
    out["mean"] = float(np.mean(err))
    return out
