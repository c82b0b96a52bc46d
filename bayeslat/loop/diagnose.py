"""Closing the loop: residual -> the effect the model lacks -> refit -> error before and after.

1. Residual analysis (:func:`analyse_residuals`): per-output residual spectra against the
   noise level; whiteness across frequency (a complex Ljung-Box statistic over the first
   lags of the residual autocorrelation across neighbouring frequencies); band
   localisation (excess residual power in sliding windows of 1-16 frequencies against a
   robust, median-based noise level); coherence of the residuals with the inputs and the
   measured states (sliding windows); band-limited and simulated time-domain residuals.
2. Tracing (:func:`diagnose`): fit the base model; rank every candidate of the
   catalogue (:mod:`bayeslat.model.effects`) by the score (Lagrange-multiplier) statistic
   LM = g' F^{-1} g at the base fit with the effect's parameters at their null value,
   g = 2 Re sum_k J_k^H S^{-1} v_k and F = 2 Re sum_k J_k^H S^{-1} J_k over the base and
   effect parameters (no refit per candidate), p-value from chi-square with the effect's
   number of parameters k; refit the ``n_refit`` best; accept the best refit whose
   likelihood ratio passes

       2 dlnL > max(k ln n, chi2_k^{-1}(1 - alpha / N)),

   n = 2 m n_out real observations (BIC), N the number of identifiable candidates at this
   step (Bonferroni: family-wise false-alarm rate alpha per step); both statistics carry
   the small-sample factor 1 - p/(2 m n_out) (:func:`small_sample_factor`). On a zoom grid (spacing
   d_omega < 2 pi/T) both statistics and n are multiplied by c = T d_omega / (2 pi), the
   fraction of independent Fourier values. When the refit still leaves residual
   structure, its LR is multiplied by min(1, Wald_coloured / Wald) for the effect's
   parameters (:func:`coloured_ratio`); where a localised band persists, the LR must also
   pass with each output's flagged band left out (a candidate must not be accepted for
   soaking up part of a structure it does not explain). Two passing candidates whose
   fits the data cannot tell apart (Vuong's z within the two-sided alpha quantile) are
   reported as indistinguishable. After each acceptance every earlier effect must still
   pass the same test against the model without it, or it is dropped. One effect at a
   time, until nothing significant is left.
3. Report (:class:`LoopResult`): log-likelihood, per-output residual RMS in the frequency
   and time domains, parameter shifts with bounds, the prediction error on a second
   maneuver, the verdict, and where unexplained structure remains. ``to_json()`` is the
   LOOP.json document of interfaces.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
from scipy import stats

from bayeslat.aircraft import DERIVATIVE_NAMES, load_aircraft
from bayeslat.model.effects import (AccelerometerPosition, DerivativeChange, Drift, Effect,
                      FinBuildup, InputDelay, OutputSignal, SensorDelay, UnsteadyScale,
                      VanePosition, candidate_effects, compose, make_effect, make_likelihood,
                      short_name)
from bayeslat.errors import ModelError
from bayeslat.data.record import FlightData
from bayeslat.inference.likelihood import FrequencyData
from bayeslat.inference.mle import FitResult, equation_error_start, fit
from bayeslat.model.lateral import OUTPUT_NAMES, STATE_NAMES, Derivatives, LateralModel, UnsteadyAero

#: widths (in frequencies) of the windows of the band-localisation scan
BAND_WINDOWS = (1, 2, 4, 8, 16)
#: lags of the whiteness (Ljung-Box) statistic: min(MAX_LAG, m // 4)
MAX_LAG = 8
#: width of the coherence windows (frequencies)
COHERENCE_WINDOW = 8


# =========================================================================== residual analysis
@dataclass(frozen=True)
class Band:
    """A frequency band of one output where the residual power exceeds the noise level."""

    output: str
    omega: tuple[float, float]
    p_value: float
    power_ratio: float
    bins: tuple[int, ...]

    def as_dict(self) -> dict:
        return {"output": self.output, "omega_rad_s": [self.omega[0], self.omega[1]],
                "p_value": self.p_value, "power_ratio": self.power_ratio}


@dataclass(frozen=True)
class ResidualAnalysis:
    """Residual diagnostics of one fit (see the module docstring).

    ``residuals`` (m, 5) complex; ``noise_variance`` the fit's S diagonal and
    ``robust_variance`` the median-based level (median |v|^2 / ln 2, insensitive to a
    localised structure); ``rms`` the per-output residual RMS in the frequency domain
    (sqrt mean |v|^2), ``rms_band_time`` of the band-limited inverse transform;
    ``whiteness`` per output {statistic, dof, p_value}; ``bands`` the localised bands;
    ``coherence`` per output and regressor the most coherent window; ``threshold`` the
    family-wise level used for ``whiteness`` and ``bands``.
    """

    omega: np.ndarray
    residuals: np.ndarray
    noise_variance: np.ndarray
    robust_variance: np.ndarray
    rms: np.ndarray
    rms_band_time: np.ndarray
    whiteness: tuple[dict, ...]
    bands: tuple[Band, ...]
    coherence: dict
    alpha: float
    band_tests: int
    correlation_factor: float

    @property
    def white(self) -> tuple[bool, ...]:
        """Per output: does the whiteness test pass (at alpha/2 over the outputs)?"""
        level = self.alpha / 2 / len(OUTPUT_NAMES)
        return tuple(w["p_value"] >= level for w in self.whiteness)

    @property
    def structured(self) -> bool:
        """Does any output fail the whiteness or the band test?"""
        return bool(self.bands) or not all(self.white)

    def unexplained(self) -> list[dict]:
        """LOOP.json ``unexplained`` entries: output, band and a note."""
        out = []
        lo, hi = float(self.omega[0]), float(self.omega[-1])
        for i, name in enumerate(OUTPUT_NAMES):
            mine = [b for b in self.bands if b.output == name]
            w = self.whiteness[i]
            for b in mine:
                out.append({"output": name, "omega_rad_s": [b.omega[0], b.omega[1]],
                            "note": f"residual power {b.power_ratio:.3g} x the noise level "
                                    f"(p = {b.p_value:.2g}, {self.band_tests} windows tested)"})
            if not self.white[i]:
                where = ([min(b.omega[0] for b in mine), max(b.omega[1] for b in mine)]
                         if mine else [lo, hi])
                out.append({"output": name, "omega_rad_s": where,
                            "note": f"residuals correlated across neighbouring frequencies "
                                    f"(Ljung-Box Q = {w['statistic']:.3g} on {w['dof']} dof, "
                                    f"p = {w['p_value']:.2g})"})
        return out

    def as_dict(self) -> dict:
        return {
            "rms": _per_output(self.rms),
            "rms_band_limited_time": _per_output(self.rms_band_time),
            "noise_rms": _per_output(np.sqrt(self.noise_variance)),
            "whiteness": {n: w for n, w in zip(OUTPUT_NAMES, self.whiteness)},
            "bands": [b.as_dict() for b in self.bands],
            "coherence": self.coherence,
            "alpha": self.alpha,
            "structured": self.structured,
        }


def _per_output(x) -> dict:
    return {n: float(v) for n, v in zip(OUTPUT_NAMES, np.asarray(x, dtype=float))}


def grid_correlation_factor(data: FrequencyData) -> float:
    """c = T d_omega / (2 pi) <= 1: the fraction of the Fourier values that are independent."""
    if data.m < 2:
        return 1.0
    spacing = float(np.min(np.diff(data.omega)))
    return min(1.0, spacing * data.duration / (2 * math.pi))


def whiteness_test(v: np.ndarray, max_lag: int = MAX_LAG, stride: int = 1) -> dict:
    """Complex Ljung-Box statistic of a residual sequence across frequency.

    rho_l = sum_k v_k conj(v_{k+l}) / sum_k |v_k|^2; Q = 2 m^2 sum_{l=1}^{L} |rho_l|^2/(m-l)
    is chi-square with 2L degrees of freedom for independent complex Gaussian values.
    ``stride`` takes every stride-th value (a zoom grid's neighbours are correlated).
    """
    v = np.asarray(v)[::stride]
    m = v.size
    L = max(1, min(max_lag, m // 4))
    power = float(np.sum(np.abs(v) ** 2))
    if m < 4 or power <= 0:
        return {"statistic": 0.0, "dof": 2 * L, "p_value": 1.0, "lags": L,
                "rho1": 0.0}
    rho = np.array([np.sum(v[:-lag] * np.conj(v[lag:])) / power for lag in range(1, L + 1)])
    lags = np.arange(1, L + 1)
    Q = float(2 * m**2 * np.sum(np.abs(rho) ** 2 / (m - lags)))
    return {"statistic": Q, "dof": int(2 * L), "p_value": float(stats.chi2.sf(Q, 2 * L)),
            "lags": int(L), "rho1": float(np.abs(rho[0]))}


def band_scan(omega: np.ndarray, v: np.ndarray, alpha: float, stride: int = 1,
              windows: Sequence[int] = BAND_WINDOWS) -> tuple[list[Band], int]:
    """Localised excess residual power: windows of consecutive frequencies per output.

    e_k = |v_k|^2 / sigma^2 with sigma^2 = median |v|^2 / ln 2 (unbiased for complex
    Gaussian noise, and insensitive to a structure confined to a minority of the band).
    With a known sigma^2 the window mean of e over w frequencies would be chi-square(2w)/2w;
    the median's own scatter (relative variance 1/(m ln^2 2), that of a chi-square with
    nu = 2 m ln^2 2 dof) makes it F(2w, nu). Windows with p < alpha / N (N all windows of
    all widths and outputs) are merged into runs; each run is reported as its most
    significant window (``Band.omega``), its frequencies all listed in ``Band.bins``.
    Returns (bands, N).
    """
    omega = np.asarray(omega)[::stride]
    v = np.asarray(v)[::stride]
    m, n_out = v.shape
    widths = [w for w in windows if w <= max(1, m // 3)]
    n_tests = n_out * sum(m - w + 1 for w in widths)
    level = alpha / max(n_tests, 1)
    bands = []
    for i in range(n_out):
        power = np.abs(v[:, i]) ** 2
        sigma2 = np.median(power) / math.log(2)
        if sigma2 <= 0:
            continue
        e = power / sigma2
        flagged = np.zeros(m, bool)
        csum = np.concatenate([[0.0], np.cumsum(e)])
        nu = 2 * m * math.log(2) ** 2
        windows_found = []                      # (log p, start, width)
        for w in widths:
            with np.errstate(divide="ignore"):
                logp = stats.f.logsf((csum[w:] - csum[:-w]) / w, 2 * w, nu)
            for start in np.flatnonzero(logp < math.log(level)):
                flagged[start:start + w] = True
                windows_found.append((float(logp[start]), int(start), w))
        for run in _runs(flagged):
            # the flagged windows overhang the structure: report the most significant
            # window inside the run as the band (``bins``: the whole run)
            inside = [x for x in windows_found if run[0] <= x[1] <= run[-1]]
            logp, start, w = min(inside)
            core = slice(start, start + w)
            bins = tuple(int(k) * stride for k in run)
            bands.append(Band(OUTPUT_NAMES[i], (float(omega[start]), float(omega[start + w - 1])),
                              float(math.exp(logp)), float(np.mean(e[core])), bins))
    return bands, n_tests


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(idx, breaks)


def coherence_scan(omega: np.ndarray, v: np.ndarray, regressors: dict[str, np.ndarray],
                   window: int = COHERENCE_WINDOW, stride: int = 1) -> dict:
    """Per output and regressor, the window of ``window`` frequencies of highest coherence.

    gamma = |sum v conj(r)|^2 / (sum |v|^2 sum |r|^2) over the window; for residuals
    independent of the regressor, P(gamma > g) = (1 - g)^(w - 1). Also the full-band value.
    """
    omega = np.asarray(omega)[::stride]
    v = np.asarray(v)[::stride]
    m = v.shape[0]
    w = max(2, min(window, m))
    out: dict[str, dict] = {}
    for i, name in enumerate(OUTPUT_NAMES):
        entry = {}
        for rname, r in regressors.items():
            r = np.asarray(r)[::stride]
            cross = np.convolve(v[:, i] * np.conj(r), np.ones(w), "valid")
            pv = np.convolve(np.abs(v[:, i]) ** 2, np.ones(w), "valid")
            pr = np.convolve(np.abs(r) ** 2, np.ones(w), "valid")
            with np.errstate(invalid="ignore", divide="ignore"):
                gamma = np.where(pv * pr > 0, np.abs(cross) ** 2 / (pv * pr), 0.0)
            k = int(np.argmax(gamma))
            full_num = abs(np.sum(v[:, i] * np.conj(r))) ** 2
            full_den = np.sum(np.abs(v[:, i]) ** 2) * np.sum(np.abs(r) ** 2)
            full = float(full_num / full_den) if full_den > 0 else 0.0
            entry[rname] = {"coherence": float(gamma[k]),
                            "omega_rad_s": [float(omega[k]), float(omega[k + w - 1])],
                            "p_value": float((1 - min(gamma[k], 1.0)) ** (w - 1)),
                            "full_band": full,
                            "full_band_p_value": float((1 - min(full, 1.0)) ** (m - 1))}
        out[name] = entry
    return out


def band_limited_time_series(data: FrequencyData, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The band-limited signal whose finite transform on ``data.omega`` is ``v``: (n, 5).

    x(t) = (d_omega / pi) Re sum_k V_k e^{j omega_k t} (natural grid: the Fourier series).
    """
    omega = data.omega
    spacing = float(np.min(np.diff(omega))) if omega.size > 1 else 2 * math.pi / data.duration
    phase = np.exp(1j * np.outer(t - t[0], omega))
    return (spacing / math.pi) * np.real(phase @ v)


def analyse_residuals(likelihood, result: FitResult, *, alpha: float = 0.01) -> ResidualAnalysis:
    """Residual diagnostics of a fit on its likelihood's data (see :class:`ResidualAnalysis`).

    On a zoom grid (spacing below 2 pi/T) the whiteness, band and coherence tests use every
    ``round(1/c)``-th frequency, which are nearly independent.
    """
    data = likelihood.data
    v = likelihood.residuals(result.values)
    c = grid_correlation_factor(data)
    stride = max(1, int(round(1 / c)))
    S = np.real(np.diag(result.noise_covariance))
    robust = np.median(np.abs(v[::stride]) ** 2, axis=0) / math.log(2)
    rms = np.sqrt(np.mean(np.abs(v) ** 2, axis=0))
    t = np.linspace(0.0, data.duration, 512)
    band_time = band_limited_time_series(data, v, t)
    whiteness = tuple(whiteness_test(v[:, i], stride=stride) for i in range(v.shape[1]))
    bands, n_tests = band_scan(data.omega, v, alpha / 2, stride=stride)
    regressors = {"dr": data.U[:, 0], "da": data.U[:, 1]}
    regressors.update({s: data.Z[:, i] for i, s in enumerate(STATE_NAMES)})
    coherence = coherence_scan(data.omega, v, regressors, stride=stride)
    return ResidualAnalysis(
        omega=data.omega, residuals=v, noise_variance=S, robust_variance=robust, rms=rms,
        rms_band_time=np.sqrt(np.mean(band_time**2, axis=0)), whiteness=whiteness,
        bands=tuple(bands), coherence=coherence, alpha=alpha, band_tests=n_tests,
        correlation_factor=c)


# =========================================================================== time domain
class _ScaledIndicial:
    """keep + scale (f(t) - keep): an indicial function with its lag (or all of it) scaled."""

    def __init__(self, f, keep: float, scale: float):
        from bayeslat.aero.forms import steady_value

        self.f, self.keep, self.scale = f, float(keep), float(scale)
        self.ss = self.keep + self.scale * (steady_value(f) - self.keep)

    def __call__(self, t):
        return self.keep + self.scale * (np.asarray(self.f(t), dtype=float) - self.keep)


def reference_values(data: FlightData, seconds: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Trim reference of a record: mean outputs and inputs over its first ``seconds``."""
    n = max(1, int(round(seconds / data.dt)))
    return data.outputs[:n].mean(axis=0), data.inputs[:n].mean(axis=0)


def simulate_model(model: LateralModel, data: FlightData) -> np.ndarray:
    """Time-domain outputs of ``model`` (at its parameter values) for the inputs of ``data``.

    The simulator (:func:`bayeslat.sim.simulate.simulate`, independent of the frequency-domain
    model) integrates the derivatives and the unsteady terms from trim; the catalogue
    effects act as in time: input delays shift the inputs, the vane and accelerometer
    positions add (x r + z p)/U and (x r' + z p')/g (rates' derivatives by central
    differences), sensor delays shift the outputs, a drift adds d t. Inputs are taken as
    perturbations from their mean over the first 0.2 s (trim); outputs are perturbations
    from trim too (compare with ``data.outputs - reference_values(data)[0]``; a constant
    bias is removed by that reference). Returns ``(n, 5)``.
    """
    from bayeslat.aero.forms import steady_value
    from bayeslat.sim.simulate import simulate

    vals = dict(zip(model.parameter_set.names, model.parameter_set.values))
    derivs = {n: vals[n] for n in DERIVATIVE_NAMES}
    t = data.t - data.t[0]
    dt = data.dt
    _, u_ref = reference_values(data)
    u = data.inputs - u_ref
    case = model.case
    forms = model.forms
    scales = {}
    fin_scale = 0.0
    system: list[Effect] = []
    for piece in model.pieces:
        if isinstance(piece, (Derivatives, UnsteadyAero)):
            continue
        own = [vals[p.name] for p in piece.parameters]
        if isinstance(piece, DerivativeChange):
            derivs[piece.derivative] += own[0]
        elif isinstance(piece, UnsteadyScale):
            scales[piece.kind] = own[0]
            forms = piece.forms
        elif isinstance(piece, FinBuildup):
            fin_scale = own[0]
            forms = piece.forms
        elif isinstance(piece, InputDelay):
            u[:, piece.index] = _shift(t, u[:, piece.index], own[0])
        elif isinstance(piece, (SensorDelay, VanePosition, AccelerometerPosition, OutputSignal)):
            system.append(piece)
        else:
            raise ModelError(f"simulate_model: no time-domain form for piece '{piece.name}'")
    aircraft = model.aircraft.with_derivatives(**derivs)
    if scales:
        keep_aileron = case == "II"
        ks = scales.get("sidewash_lag", 0.0)
        ka = scales.get("aileron_vortex", 0.0)
        forms = dataclasses.replace(
            forms,
            sidewash_beta=_ScaledIndicial(forms.sidewash_beta, steady_value(forms.sidewash_beta), ks),
            sidewash_aileron=_ScaledIndicial(
                forms.sidewash_aileron,
                steady_value(forms.sidewash_aileron) if keep_aileron else 0.0, ka),
            downwash_aileron=_ScaledIndicial(
                forms.downwash_aileron,
                steady_value(forms.downwash_aileron) if keep_aileron else 0.0, ka))
        case = "I"
    buildup = fin_scale != 0.0
    if buildup:
        forms = dataclasses.replace(forms, fin_buildup=dataclasses.replace(
            forms.fin_buildup, y=forms.fin_buildup.y * fin_scale))
    y = simulate(aircraft, t, u, case=case, forms=forms, ay=model.ay, fin_buildup=buildup)
    k = model.constants
    system.sort(key=lambda p: p.order)
    for piece in system:
        own = [vals[p.name] for p in piece.parameters]
        if isinstance(piece, VanePosition):
            y[:, 0] += (own[0] * y[:, 2] + own[1] * y[:, 1]) / k.U
        elif isinstance(piece, AccelerometerPosition):
            y[:, 4] += (own[0] * np.gradient(y[:, 2], dt) + own[1] * np.gradient(y[:, 1], dt)) / k.g
        elif isinstance(piece, SensorDelay):
            y[:, piece.index] = _shift(t, y[:, piece.index], own[0])
        elif isinstance(piece, Drift):
            y[:, piece.index] += own[0] * t
    return y


def _shift(t: np.ndarray, x: np.ndarray, tau: float) -> np.ndarray:
    """x(t - tau) by cubic interpolation, trim (0) before the start, last value after."""
    from scipy.interpolate import CubicSpline

    if tau == 0:
        return x
    spline = CubicSpline(t, x)
    ts = t - tau
    out = spline(np.clip(ts, t[0], t[-1]))
    out[ts < t[0]] = 0.0
    return out


def time_domain_residuals(model: LateralModel, data: FlightData) -> np.ndarray:
    """Measured minus simulated outputs, both as perturbations from trim: (n, 5)."""
    z_ref, _ = reference_values(data)
    return (data.outputs - z_ref) - simulate_model(model, data)


# =========================================================================== fitting states
@dataclass(frozen=True)
class FitState:
    """One fitted model: its effects, the model at the estimates, likelihood and fit."""

    effects: tuple[Effect, ...]
    model: LateralModel
    likelihood: object
    result: FitResult

    @property
    def values(self) -> dict[str, float]:
        return dict(zip(self.result.names, self.result.values.tolist()))

    @property
    def log_likelihood(self) -> float:
        return float(self.result.log_likelihood)

    @property
    def label(self) -> str:
        return " + ".join([self.model.case] + [e.name for e in self.effects])


def _fit_state(base: LateralModel, effects: Sequence[Effect], data: FrequencyData, noise: str,
               start: dict[str, float] | None, S: np.ndarray | None = None,
               mask: np.ndarray | None = None) -> FitState:
    model = compose(base, effects)
    L = make_likelihood(model, data, noise=noise, mask=mask)
    if start is None:
        theta0 = equation_error_start(L)
    else:
        theta0 = np.array([start.get(n, v) for n, v in zip(L.names, L.theta0)])
    result = fit(L, theta0, S=S)
    fitted = model.with_parameters(**{n: result.value(n) for n in model.param_names})
    return FitState(tuple(effects), fitted, L, result)


# =========================================================================== score test
@dataclass
class Candidate:
    """One candidate effect at one step of the loop."""

    effect: str
    step: int
    n_parameters: int
    statistic: float = 0.0
    p_value: float = 1.0
    identifiable: bool = True
    note: str = ""
    refit: bool = False
    delta_log_likelihood: float | None = None
    lr_statistic: float | None = None
    threshold: float | None = None
    masked_lr_statistic: float | None = None
    coloured_ratio: float | None = None
    accepted: bool = False
    estimate: dict | None = None
    alternatives: list = field(default_factory=list)

    def as_dict(self) -> dict:
        out = {"effect": self.effect, "step": self.step, "n_parameters": self.n_parameters,
               "statistic": self.statistic, "p_value": self.p_value,
               "delta_log_likelihood": self.delta_log_likelihood,
               "accepted": self.accepted, "identifiable": self.identifiable}
        if self.refit:
            out.update({"lr_statistic": self.lr_statistic, "threshold": self.threshold,
                        "coloured_ratio": self.coloured_ratio})
            if self.masked_lr_statistic is not None:
                out["lr_statistic_without_unexplained_band"] = self.masked_lr_statistic
            out["estimate"] = self.estimate
        if self.alternatives:
            out["indistinguishable_from"] = self.alternatives
        if self.note:
            out["note"] = self.note
        return out


#: efficient information below this fraction of the raw information: "absorbed"
ABSORBED = 1e-6


def small_sample_factor(likelihood) -> float:
    """1 - p / (2 m n_out): the noise covariance comes from the same residuals, and each of
    the p real parameters (model and boundary nuisance) takes one of the 2 m n_out real
    degrees of freedom, so S is low and chi-square statistics high by about this factor."""
    n_real = 2 * likelihood.data.m * len(OUTPUT_NAMES)
    return max(0.5, 1.0 - likelihood.n / n_real)


def score_test(state: FitState, effect: Effect, data: FrequencyData, noise: str,
               correlation_factor: float = 1.0) -> tuple[float, float, str]:
    """Score (LM) statistic of ``effect`` at the fit ``state``, its parameters at null.

    Returns (LM, p-value, note); a note says why an effect is not identifiable (no
    sensitivity on these data, or absorbed exactly by the free parameters), and the
    statistic is then 0 with p-value 1.
    """
    model = compose(state.model, [effect])
    L = make_likelihood(model, data, noise=noise)
    current = state.values
    theta = np.array([current.get(n, v) for n, v in zip(L.names, L.theta0)])
    own = [L.names.index(p.name) for p in effect.parameters]
    theta[own] = effect.null
    v, J = L.residuals_and_jacobian(theta)
    Sinv = np.linalg.inv(state.result.noise_covariance)
    g = 2 * np.real(np.einsum("kip,ij,kj->p", J.conj(), Sinv, v))
    F = 2 * np.real(np.einsum("kip,ij,kjq->pq", J.conj(), Sinv, J))
    diag = np.diag(F)
    if np.any(diag[own] <= 1e-14 * max(diag.max(), 1e-300)):
        return 0.0, 1.0, "no sensitivity on these data"
    informative = np.flatnonzero(diag > 1e-14 * diag.max())
    scale = 1 / np.sqrt(diag[informative])
    Fs = F[np.ix_(informative, informative)] * np.outer(scale, scale)
    gs = g[informative] * scale
    pos = [int(np.flatnonzero(informative == i)[0]) for i in own]
    rest = [i for i in range(informative.size) if i not in pos]
    Fee = Fs[np.ix_(pos, pos)]
    if rest:
        Fer = Fs[np.ix_(pos, rest)]
        Frr = Fs[np.ix_(rest, rest)]
        efficient = Fee - Fer @ np.linalg.lstsq(Frr, Fer.T, rcond=1e-13)[0]
    else:
        efficient = Fee
    smallest = float(np.min(np.linalg.eigvalsh((efficient + efficient.T) / 2)))
    if smallest < ABSORBED:
        return 0.0, 1.0, (f"absorbed by the free parameters (efficient information "
                          f"{smallest:.1e} of its own)")
    step = np.linalg.lstsq(Fs, gs, rcond=1e-13)[0]
    lm = float(gs @ step) * correlation_factor * small_sample_factor(L)
    return lm, float(stats.chi2.sf(lm, len(own))), ""


def coloured_ratio(state: FitState, names: Sequence[str], max_lag: int = MAX_LAG) -> float:
    """How much coloured residuals shrink the evidence for parameters ``names`` of a fit.

    The Wald statistic of ``names`` with the coloured-residual covariance
    F^{-1} B F^{-1} (Morelli & Klein; B = 2 Re sum_{k,l} J_k^H S^{-1} R_{k-l} S^{-1} J_l with
    the residual autocorrelation R across frequency, Bartlett-tapered up to ``max_lag``)
    over the ordinary Wald statistic with F^{-1}. About 1 for white residuals; below 1 when
    residual structure the fit leaves in place inflates the ordinary statistic.
    """
    L, res = state.likelihood, state.result
    v, J = L.residuals_and_jacobian(res.values)
    Sinv = np.linalg.inv(res.noise_covariance)
    m = v.shape[0]
    lags = max(1, min(max_lag, m // 4))
    W = np.einsum("ij,kjp->kip", Sinv, J)
    B = np.zeros((J.shape[2], J.shape[2]))
    for lag in range(-lags, lags + 1):
        a = slice(max(0, lag), m + min(0, lag))
        b = slice(max(0, -lag), m - max(0, lag))
        R = np.einsum("ki,kj->ij", v[a], v[b].conj()) / m
        B += (1 - abs(lag) / (lags + 1)) * 2 * np.real(
            np.einsum("kip,ij,kjq->pq", W[a].conj(), R, W[b]))
    cov = res.covariance
    idx = [res.names.index(n) for n in names]
    good = np.isfinite(np.diag(cov))
    if not np.all(good[idx]):
        return 1.0
    keep = np.flatnonzero(good)
    C = cov[np.ix_(keep, keep)]
    Bk = B[np.ix_(keep, keep)]
    pos = [int(np.flatnonzero(keep == i)[0]) for i in idx]
    V = C[np.ix_(pos, pos)]
    Vc = (C @ Bk @ C)[np.ix_(pos, pos)]
    x = res.values[idx]
    wald = float(x @ np.linalg.solve(V, x))
    wald_c = float(x @ np.linalg.lstsq(Vc, x, rcond=1e-13)[0])
    if wald <= 0:
        return 1.0
    return wald_c / wald


def vuong_statistic(a: FitState, b: FitState) -> float:
    """Vuong's z for two non-nested fits on the same data (positive: ``a`` fits better).

    z = sum_k d_k / (sqrt(m) sd(d)), d_k the difference of the per-frequency
    log-likelihoods at each fit's own estimates and noise covariance; |z| below the
    normal quantile means the data cannot tell the two effects apart.
    """
    la = a.likelihood.per_frequency_loglike(a.result.values, a.result.noise_covariance)
    lb = b.likelihood.per_frequency_loglike(b.result.values, b.result.noise_covariance)
    d = la - lb
    sd = float(np.std(d))
    if sd <= 0:
        return 0.0
    return float(np.sum(d) / (math.sqrt(d.size) * sd))


# =========================================================================== the loop
@dataclass(frozen=True)
class LoopResult:
    """What the diagnosis loop found (``to_json()``: LOOP.json of interfaces.md)."""

    before: FitState
    after: FitState
    analysis_before: ResidualAnalysis
    analysis_after: ResidualAnalysis
    candidates: tuple[Candidate, ...]
    verdict: str
    unexplained: tuple[dict, ...]
    time_rms_before: np.ndarray | None
    time_rms_after: np.ndarray | None
    validation: dict | None
    settings: dict
    skipped: dict = field(default_factory=dict)
    history: tuple[str, ...] = ()

    @property
    def alternatives(self) -> dict[str, list[str]]:
        """For each added effect, the refitted candidates the data cannot tell from it."""
        final = set(self.added)
        return {c.effect: [a["effect"] for a in c.alternatives] for c in self.candidates
                if c.accepted and c.effect in final and c.alternatives}

    @property
    def added(self) -> tuple[str, ...]:
        """Names of the effects in the final model, in the order they were accepted."""
        return tuple(e.name for e in self.after.effects)

    def effect_estimate(self, name: str) -> dict[str, tuple[float, float]]:
        """{short parameter name: (value, crb)} of an added effect."""
        effect = next(e for e in self.after.effects if e.name == name)
        res = self.after.result
        return {short_name(p.name): (res.value(p.name), res.bound(p.name))
                for p in effect.parameters}

    def _snapshot(self, state: FitState, analysis: ResidualAnalysis, time_rms) -> dict:
        out = {"model": state.label,
               "log_likelihood": state.log_likelihood,
               "residual_rms": _per_output(analysis.rms),
               "residual_rms_time": None if time_rms is None else _per_output(time_rms),
               "parameters": state.result.as_dict(),
               "converged": bool(state.result.converged),
               "warnings": list(state.result.warnings),
               "residual_analysis": analysis.as_dict()}
        return out

    def parameter_shifts(self) -> dict[str, dict]:
        """Base-model parameters before and after, with bounds and the shift in bounds."""
        b, a = self.before.result, self.after.result
        out = {}
        for n in self.before.model.param_names:
            if n not in a.names:
                continue
            vb, va = b.value(n), a.value(n)
            cb, ca = b.bound(n), a.bound(n)
            out[n] = {"before": vb, "after": va, "shift": va - vb,
                      "crb_before": _finite(cb), "crb_after": _finite(ca),
                      "shift_in_crb": _finite((va - vb) / ca) if ca > 0 else None}
        return out

    def to_json(self) -> dict:
        after = self._snapshot(self.after, self.analysis_after, self.time_rms_after)
        after["parameter_shifts"] = self.parameter_shifts()
        added = []
        for e in self.after.effects:
            est = self.effect_estimate(e.name)
            params: dict = {k: v for k, (v, _) in est.items()}
            crb = {k: _finite(c) for k, (_, c) in est.items()}
            params["crb"] = next(iter(crb.values())) if len(crb) == 1 else crb
            added.append({"effect": e.name, "parameters": params,
                          "description": e.description})
        return {
            "before": self._snapshot(self.before, self.analysis_before, self.time_rms_before),
            "candidates": [c.as_dict() for c in self.candidates],
            "added": added,
            "after": after,
            "validation": self.validation,
            "verdict": self.verdict,
            "unexplained": list(self.unexplained),
            "settings": self.settings,
            "not_offered": self.skipped,
            "history": list(self.history),
        }


def _finite(x):
    return float(x) if x is not None and np.isfinite(x) else None


def acceptance_threshold(k: int, n_candidates: int, n_observations: float,
                         alpha: float) -> float:
    """max(k ln n, chi2_k quantile at 1 - alpha/N): BIC and a Bonferroni-corrected LR test."""
    bic = k * math.log(max(n_observations, 2.0))
    lr = float(stats.chi2.isf(alpha / max(n_candidates, 1), k))
    return max(bic, lr)


def diagnose(data: FlightData, aircraft=None, model_case: str = "III", *,
             model: LateralModel | None = None, validate: FlightData | None = None,
             validate_aircraft=None, band: tuple[float, float] = (0.1, 10.0),
             step: float | None = None, detrend: bool = False, noise: str = "diagonal",
             ay: str = "side_force", kinds: Iterable[str] | None = None,
             candidates: Iterable[str] | None = None, alpha: float = 0.01,
             n_refit: int = 3, max_effects: int = 4, time_domain: bool = True,
             progress=None) -> LoopResult:
    """Residual -> effect -> refit -> before/after, on one maneuver (module docstring).

    Parameters
    ----------
    data : FlightData
        The maneuver to analyse.
    aircraft : Aircraft or str, optional
        The airplane (ignored when ``model`` is given).
    model_case : {"I", "II", "III"}
        Case of the base model.
    model : LateralModel, optional
        A prebuilt base model (e.g. with other derivatives held fixed, or ``ay``).
    validate : FlightData, optional
        A second maneuver: its prediction error before and after is reported.
    validate_aircraft : Aircraft or str, optional
        The airplane at the second maneuver's flight condition (default: the same).
    band, step, detrend : see :meth:`FrequencyData.from_flight`.
    noise : {"diagonal", "full", "sidpac"}
        Noise covariance form of the likelihood.
    ay : {"side_force", "kinematic"}
        a_y output form of the base model built from ``aircraft``.
    kinds : iterable of str, optional
        Catalogue kinds to consider (default all).
    candidates : iterable of str, optional
        Explicit effect names instead of the catalogue's.
    alpha : float
        Family-wise false-alarm level per step, and of the residual-structure tests.
    n_refit : int
        Candidates refitted per step (those with the smallest score p-values).
    max_effects : int
        At most this many effects are added.
    time_domain : bool
        Also simulate the fits in the time domain (residual RMS, prediction error).
    progress : callable, optional
        Called with one line of text per step (e.g. ``print`` to stderr).
    """
    if model is None:
        model = LateralModel(load_aircraft(aircraft), model_case, ay=ay)
    say = progress or (lambda text: None)
    fdata = FrequencyData.from_flight(data, band, step=step, detrend=detrend)
    c = grid_correlation_factor(fdata)
    n_obs = c * 2 * fdata.m * len(OUTPUT_NAMES)
    if candidates is None:
        names, skipped = candidate_effects(model, fdata, kinds=kinds)
    else:
        names, skipped = list(candidates), {}
    pool = {n: make_effect(n, model.aircraft, base_case=model.case, forms=model.forms)
            for n in names}
    base = _fit_state(model, (), fdata, noise, None)
    say(f"base model {base.label}: ln L = {base.log_likelihood:.2f}")
    analysis_base = analyse_residuals(base.likelihood, base.result, alpha=alpha)
    state = base
    records: list[Candidate] = []
    history: list[str] = []
    for step_no in range(1, max_effects + 1):
        present = {e.name for e in state.effects}
        scored = []
        for name in names:
            if name in present:
                continue
            eff = pool[name]
            lm, p, note = score_test(state, eff, fdata, noise, c)
            rec = Candidate(name, step_no, len(eff.parameters), lm, p, not note, note)
            records.append(rec)
            scored.append(rec)
        # rank by log p-value: large statistics underflow p to 0 and would tie
        testable = sorted((r for r in scored if r.identifiable),
                          key=lambda r: float(stats.chi2.logsf(r.statistic, r.n_parameters)))
        if not testable:
            break
        n_tests = len(testable)
        analysis_now = analyse_residuals(state.likelihood, state.result, alpha=alpha)
        best = None
        passed = []
        for rec in testable[:n_refit]:
            eff = pool[rec.effect]
            trial = _fit_state(model, state.effects + (eff,), fdata, noise, state.values)
            dll = trial.log_likelihood - state.log_likelihood
            rec.refit = True
            rec.delta_log_likelihood = float(dll)
            trial_analysis = analyse_residuals(trial.likelihood, trial.result, alpha=alpha)
            ratio = coloured_ratio(trial, [p.name for p in eff.parameters])
            rec.coloured_ratio = float(ratio)
            # white residuals after the refit: the ratio is only estimation noise
            factor = min(1.0, ratio) if trial_analysis.structured else 1.0
            rec.lr_statistic = float(2 * dll * c * factor * small_sample_factor(trial.likelihood))
            rec.threshold = acceptance_threshold(rec.n_parameters, n_tests, n_obs, alpha)
            rec.estimate = {short_name(p.name): [trial.result.value(p.name),
                                                 _finite(trial.result.bound(p.name))]
                            for p in eff.parameters}
            passes = rec.lr_statistic > rec.threshold
            if passes and analysis_now.bands and trial_analysis.bands:
                passes = _passes_without_bands(model, state, trial, trial_analysis, fdata,
                                               noise, c, rec)
            if passes:
                passed.append((rec, trial))
            if passes and (best is None or rec.lr_statistic - rec.threshold >
                           best[0].lr_statistic - best[0].threshold):
                best = (rec, trial)
        if best is None:
            say(f"step {step_no}: nothing significant (best score {testable[0].effect}, "
                f"p = {testable[0].p_value:.2g})")
            break
        rec, chosen = best
        for other, trial in passed:
            if other is not rec:
                z = vuong_statistic(chosen, trial)
                if abs(z) < stats.norm.isf(alpha / 2):
                    rec.alternatives.append({"effect": other.effect, "vuong_z": z})
        state = chosen
        rec.accepted = True
        history.append(f"step {step_no}: added {rec.effect} (2 dlnL = {rec.lr_statistic:.1f} "
                       f"> {rec.threshold:.1f})" + "".join(
                           f"; indistinguishable from {a['effect']} (Vuong z = {a['vuong_z']:.2f})"
                           for a in rec.alternatives))
        say(history[-1])
        state = _backward(model, state, fdata, noise, c, n_obs, n_tests, alpha, history, say)
    analysis_final = analyse_residuals(state.likelihood, state.result, alpha=alpha)
    final_names = {e.name for e in state.effects}
    for rec in records:
        rec.accepted = rec.accepted and rec.effect in final_names
    if analysis_final.structured:
        verdict = "unexplained structure remains"
        unexplained = tuple(analysis_final.unexplained())
    elif state.effects:
        verdict, unexplained = "explained", ()
    else:
        verdict, unexplained = "no significant residual structure", ()
    time_before = time_after = None
    if time_domain:
        time_before = _rms(time_domain_residuals(base.model, data))
        time_after = _rms(time_domain_residuals(state.model, data))
    validation = None
    if validate is not None:
        validation = _validation(base, state, validate, validate_aircraft, band, step,
                                 detrend, noise, time_domain)
    settings = {"band_rad_s": [float(band[0]), float(band[1])], "n_frequencies": int(fdata.m),
                "grid": "natural 2*pi*k/T" if fdata.natural else f"uniform step {step} rad/s",
                "detrended": bool(detrend), "noise_form": noise,
                "correlation_factor": c, "alpha": alpha, "n_refit": n_refit,
                "acceptance": "2 dlnL > max(k ln n, chi2_k^-1(1 - alpha/N)), n = "
                              f"{n_obs:.0f} real observations, N identifiable candidates",
                "candidates": names}
    return LoopResult(base, state, analysis_base, analysis_final, tuple(records), verdict,
                      unexplained, time_before, time_after, validation, settings, skipped,
                      tuple(history))


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def _passes_without_bands(model, state, trial, after, fdata, noise, c, rec) -> bool:
    """Localised structure the candidate leaves in place: the LR must hold without it.

    The residuals of each output in its own flagged bands are left out (a 0/1 mask), both
    models are refitted at the noise covariance of the full-band base fit (a likelihood
    ratio with known noise), and the LR must pass the same threshold.
    """
    mask = np.ones((fdata.m, len(OUTPUT_NAMES)))
    stride = max(1, int(round(1 / after.correlation_factor)))
    for b in after.bands:
        mask[min(b.bins):max(b.bins) + stride, OUTPUT_NAMES.index(b.output)] = 0.0
    S = state.result.noise_covariance
    base_sub = _fit_state(model, state.effects, fdata, noise, state.values, S, mask)
    trial_sub = _fit_state(model, trial.effects, fdata, noise, trial.values, S, mask)
    lr = 2 * (trial_sub.log_likelihood - base_sub.log_likelihood) * c * \
        small_sample_factor(trial.likelihood)
    rec.masked_lr_statistic = float(lr)
    return lr > rec.threshold


def _backward(model, state, fdata, noise, c, n_obs, n_tests, alpha, history, say) -> FitState:
    """Drop earlier effects that are no longer significant given the later ones."""
    changed = True
    while changed and len(state.effects) > 1:
        changed = False
        for eff in state.effects[:-1]:
            rest = tuple(e for e in state.effects if e is not eff)
            without = _fit_state(model, rest, fdata, noise, state.values)
            lr = 2 * (state.log_likelihood - without.log_likelihood) * c * \
                small_sample_factor(state.likelihood)
            threshold = acceptance_threshold(len(eff.parameters), n_tests, n_obs, alpha)
            if lr <= threshold:
                history.append(f"dropped {eff.name}: no longer significant "
                               f"(2 dlnL = {lr:.1f} <= {threshold:.1f})")
                say(history[-1])
                state = without
                changed = True
                break
    return state


def _validation(base: FitState, after: FitState, data: FlightData, aircraft, band, step,
                detrend, noise, time_domain) -> dict:
    """Prediction error on a second maneuver with the parameters of each fit."""
    fdata = FrequencyData.from_flight(data, band, step=step, detrend=detrend)
    out = {"source": data.source}
    for key, state in (("before", base), ("after", after)):
        model = state.model
        if aircraft is not None:
            model = _with_aircraft(model, load_aircraft(aircraft))
        L = make_likelihood(model, fdata, noise=noise)
        v = _predict_residuals(L, state.result.noise_covariance)
        z_rms = np.sqrt(np.mean(np.abs(fdata.Z) ** 2, axis=0))
        rms = np.sqrt(np.mean(np.abs(v) ** 2, axis=0))
        entry = {"model": state.label, "residual_rms": _per_output(rms),
                 "relative_error": _per_output(rms / z_rms)}
        if time_domain:
            r = time_domain_residuals(model, data)
            z = data.outputs - reference_values(data)[0]
            entry["residual_rms_time"] = _per_output(_rms(r))
            entry["relative_error_time"] = _per_output(_rms(r) / _rms(z))
        out[key] = entry
    return out


def _with_aircraft(model: LateralModel, aircraft) -> LateralModel:
    """The same model structure and parameter values at another flight condition."""
    values = {p.name: {"value": p.value, "free": p.free} for p in model.parameter_set.parameters}
    derivs = {n: values[n]["value"] for n in DERIVATIVE_NAMES}
    fixed = [n for n in DERIVATIVE_NAMES if not values[n]["free"]]
    fresh = LateralModel(aircraft, model.case, forms=model.forms, ay=model.ay,
                         pieces=model.pieces_extra, fixed=fixed, derivatives=derivs)
    return fresh.with_parameters(**{n: v for n, v in values.items()
                                    if n in fresh.parameter_set.names})


def _predict_residuals(L, S: np.ndarray) -> np.ndarray:
    """Residuals of a model at fixed parameters, only the boundary nuisance fitted (linear)."""
    theta = L.theta0.copy()
    n_model = L.n_model
    if L.n == n_model:
        return L.residuals(theta)
    theta[n_model:] = 0.0
    v, J = L.residuals_and_jacobian(theta)
    W = np.linalg.cholesky(np.linalg.inv(S)).conj().T
    A = np.einsum("ij,kjp->kip", W, J[:, :, n_model:]).reshape(-1, L.n - n_model)
    b = np.einsum("ij,kj->ki", W, v).reshape(-1)
    sol = np.linalg.lstsq(np.concatenate([A.real, A.imag]), np.concatenate([b.real, b.imag]),
                          rcond=None)[0]
    theta[n_model:] = sol
    return L.residuals(theta)


def time_histories(result: LoopResult, data: FlightData, aircraft=None) -> dict:
    """Measured and simulated time histories before and after (for a figure).

    ``data`` may be the analysed maneuver or a second one (then pass its ``aircraft``,
    the flight condition it was flown at). Returns {"t", "measured", "before", "after",
    "before_label", "after_label"}, outputs as perturbations from trim (n, 5).
    """
    out = {"t": data.t - data.t[0], "measured": data.outputs - reference_values(data)[0],
           "before_label": result.before.label, "after_label": result.after.label}
    for key, state in (("before", result.before), ("after", result.after)):
        model = state.model if aircraft is None else _with_aircraft(state.model,
                                                                    load_aircraft(aircraft))
        out[key] = simulate_model(model, data)
    return out


# =========================================================================== Twin Otter
def twin_otter_loop(data_dir, *, band: tuple[float, float] | None = None,
                    step: float | None = None, detrend: bool = True, noise: str = "diagonal",
                    alpha: float = 0.01, progress=None) -> LoopResult:
    """The loop on the NASA Twin Otter: estimate on f1_017, validate on f1_014.

    Base model: the seed's simple model, i.e. case III with no Ixz inertia coupling,
    alpha0 = theta0 = 0, the kinematic a_y and no biases; Cyp and Cyda held fixed (as in
    SIDPAC's model). Defaults: 0.1-1.5 Hz on the natural grid 2 pi k/T (independent
    Fourier values: honest statistics) with end-point detrending, so no bias or drift
    can be seen (they are not offered).
    """
    from pathlib import Path

    from bayeslat.data.sidpac import load_twin_otter

    data_dir = Path(data_dir)
    est, ac = load_twin_otter(data_dir / "totter_f1_017_data.mat")
    val, ac_val = load_twin_otter(data_dir / "totter_f1_014_data.mat")
    simple = dict(Ixz=0.0, alpha0=0.0, theta0=0.0)
    ac, ac_val = ac.with_values(**simple), ac_val.with_values(**simple)
    band = band or (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9)
    model = LateralModel(ac, "III", ay="kinematic")
    return diagnose(est, model=model, validate=val, validate_aircraft=ac_val, band=band,
                    step=step, detrend=detrend, noise=noise, alpha=alpha, progress=progress)
