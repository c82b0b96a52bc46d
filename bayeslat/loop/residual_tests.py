"""Residual tests of one fit: is anything left in the residuals, and where?

Per output, on the fit's residuals v_k = Z_k - Y_k(theta) (frequency-domain):

- spectra against the noise level: the residual RMS sqrt(mean |v|^2) against the fit's
  noise variance S_ii, and a robust, median-based level median |v|^2 / ln 2 (unbiased for
  complex Gaussian noise, insensitive to structure confined to a minority of the band);
- whiteness across frequency (:func:`whiteness_test`): a complex Ljung-Box statistic over
  the first lags of the residual autocorrelation across neighbouring frequencies;
- band localisation (:func:`band_scan`): excess residual power in sliding windows of
  1-16 frequencies against the robust noise level;
- coherence with the inputs and the measured states (:func:`coherence_scan`) in sliding
  windows;
- time localisation (:func:`bayeslat.loop.time_scan.time_scan`): the short-time energy of
  the band-limited inverse transform of the residual standardised by the noise model,
  against its noise expectation, in the whole band and its halves;
- the band-limited time-domain residual (:func:`band_limited_time_series`).

With a noise model that carries disturbances (turbulence), the residual spectrum is
S_k,ii rather than a constant: the tests then see each output's residual divided by
sqrt(S_k,ii) (white under that noise model), and the coherence is with the inputs only:
a residual coherent with an input beyond chance (:func:`input_coherence_flags`, at
alpha/2 of its own) is structure turbulence cannot make, and counts as structure left
even where a smooth residual spectrum would hide it.

On a zoom grid (spacing d_omega < 2 pi/T) neighbouring Fourier values are correlated:
only the fraction c = T d_omega / (2 pi) of them is independent
(:func:`grid_correlation_factor`), and the tests use every ``round(1/c)``-th frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import stats

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import FitResult
from bayeslat.loop.time_scan import TimeSpan, fourier_sum, time_scan
from bayeslat.names import OUTPUT_NAMES, STATE_NAMES

#: widths (in frequencies) of the windows of the band-localisation scan
BAND_WINDOWS = (1, 2, 4, 8, 16)
#: lags of the whiteness (Ljung-Box) statistic and of the coloured-residual covariance:
#: min(MAX_LAG, m // 4) (:func:`n_lags`)
MAX_LAG = 8
#: width of the coherence windows (frequencies)
COHERENCE_WINDOW = 8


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

    ``residuals`` (m, 5) complex; ``noise_variance`` the fit's S diagonal (with
    disturbances in the noise model: its mean over the frequencies), ``noise_level``
    (m, 5) sqrt(S_k,ii) at every frequency, and ``robust_variance`` the median-based level (median |v|^2 / ln 2, insensitive to a
    localised structure); ``rms`` the per-output residual RMS in the frequency domain
    (sqrt mean |v|^2), ``rms_band_time`` of the band-limited inverse transform;
    ``whiteness`` per output {statistic, dof, p_value, lags, rho1}; ``bands`` the localised
    bands; ``coherence`` per output and regressor the most coherent window; ``alpha`` the
    family-wise level, split evenly between the whiteness and the band tests (the time
    scan has alpha/2 of its own); ``band_tests`` the number of windows the band scan
    tested; ``correlation_factor`` c of the grid; ``time_spans`` where in time (and in
    which band) the residual energy exceeds the noise's, of ``time_tests`` windows.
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
    time_spans: tuple[TimeSpan, ...]
    time_tests: int
    #: sqrt(S_k,ii) (m, 5): the noise model's level per frequency (flat when white)
    noise_level: np.ndarray | None = None
    #: with a coloured noise model: outputs whose residual is coherent with an input
    #: beyond chance (:func:`input_coherence_flags`)
    coherent: tuple[dict, ...] = ()

    @property
    def white(self) -> tuple[bool, ...]:
        """Per output: does the whiteness test pass (at alpha/2 over the outputs)?"""
        level = self.alpha / 2 / len(OUTPUT_NAMES)
        return tuple(w["p_value"] >= level for w in self.whiteness)

    @property
    def structured(self) -> bool:
        """Does any output fail the whiteness or the band test, or (with a coloured noise
        model) carry structure coherent with an input?"""
        return bool(self.bands) or not all(self.white) or bool(self.coherent)

    @property
    def anything_left(self) -> bool:
        """Structure in frequency (:attr:`structured`) or localised in time?"""
        return self.structured or bool(self.time_spans)

    def unexplained(self) -> list[dict]:
        """LOOP.json ``unexplained`` entries: output, band, time span (``t_s``, seconds from
        the start of the record; None where the structure is not localised in time), note."""
        out = []
        lo, hi = float(self.omega[0]), float(self.omega[-1])
        for i, name in enumerate(OUTPUT_NAMES):
            mine = [b for b in self.bands if b.output == name]
            w = self.whiteness[i]
            for b in mine:
                out.append({"output": name, "omega_rad_s": [b.omega[0], b.omega[1]],
                            "t_s": None,
                            "note": f"residual power {b.power_ratio:.3g} x the noise level "
                                    f"(p = {b.p_value:.2g}, {self.band_tests} windows tested)"})
            if not self.white[i]:
                where = ([min(b.omega[0] for b in mine), max(b.omega[1] for b in mine)]
                         if mine else [lo, hi])
                out.append({"output": name, "omega_rad_s": where, "t_s": None,
                            "note": f"residuals correlated across neighbouring frequencies "
                                    f"(Ljung-Box Q = {w['statistic']:.3g} on {w['dof']} dof, "
                                    f"p = {w['p_value']:.2g})"})
            for flag in self.coherent:
                if flag["output"] == name:
                    out.append({"output": name, "omega_rad_s": flag["omega_rad_s"],
                                "t_s": None,
                                "note": f"residual coherent with the input {flag['input']} "
                                        f"(gamma^2 = {flag['coherence']:.2f}, p = "
                                        f"{flag['p_value']:.2g} of {flag['tests']} windows "
                                        "tested): structure the inputs drive, which "
                                        "turbulence does not"})
            for span in self.time_spans:
                if span.output == name:
                    out.append({"output": name, "omega_rad_s": list(span.omega),
                                "t_s": list(span.t),
                                "note": f"short-time residual energy {span.energy_ratio:.3g} x "
                                        f"its noise expectation (p = {span.p_value:.2g}, "
                                        f"{self.time_tests} windows tested)"})
        return out

    def rms_by_output(self) -> dict:
        """{output: frequency-domain residual RMS} (LOOP.json ``residual_rms``)."""
        return per_output(self.rms)

    def as_dict(self) -> dict:
        return {
            "rms": per_output(self.rms),
            "rms_band_limited_time": per_output(self.rms_band_time),
            "noise_rms": per_output(np.sqrt(self.noise_variance)),
            "whiteness": {n: w for n, w in zip(OUTPUT_NAMES, self.whiteness)},
            "bands": [b.as_dict() for b in self.bands],
            "coherence": self.coherence,
            "time_spans": [s.as_dict() for s in self.time_spans],
            "coherent_with_inputs": list(self.coherent),
            "alpha": self.alpha,
            "structured": self.structured,
        }


def per_output(x) -> dict:
    """{output name: float} of one value per output."""
    return {n: float(v) for n, v in zip(OUTPUT_NAMES, np.asarray(x, dtype=float))}


def rms(x) -> np.ndarray:
    """sqrt(mean |x|^2) down the first axis: per-channel RMS of real or complex values."""
    return np.sqrt(np.mean(np.abs(np.asarray(x)) ** 2, axis=0))


def robust_noise_variance(v: np.ndarray) -> np.ndarray:
    """median |v|^2 / ln 2 down the first axis: the noise variance of complex Gaussian
    residuals (|v|^2 / sigma^2 is exponential, median ln 2), insensitive to structure
    confined to a minority of the values."""
    return np.median(np.abs(v) ** 2, axis=0) / math.log(2)


def grid_correlation_factor(data: FrequencyData) -> float:
    """c = T d_omega / (2 pi) <= 1: the fraction of the Fourier values that are independent."""
    if data.m < 2:
        return 1.0
    spacing = float(np.min(np.diff(data.omega)))
    return min(1.0, spacing * data.duration / (2 * math.pi))


def independent_stride(correlation_factor: float) -> int:
    """round(1/c): every this-many-th Fourier value of a grid is nearly independent."""
    return max(1, int(round(1 / correlation_factor)))


def n_lags(m: int, max_lag: int = MAX_LAG) -> int:
    """Lags of an autocorrelation across m frequencies: min(max_lag, m // 4), at least 1."""
    return max(1, min(max_lag, m // 4))


def whiteness_test(v: np.ndarray, max_lag: int = MAX_LAG, stride: int = 1) -> dict:
    """Complex Ljung-Box statistic of a residual sequence across frequency.

    rho_l = sum_k v_k conj(v_{k+l}) / sum_k |v_k|^2; Q = 2 m^2 sum_{l=1}^{L} |rho_l|^2/(m-l)
    is chi-square with 2L degrees of freedom for independent complex Gaussian values.
    ``stride`` takes every stride-th value (a zoom grid's neighbours are correlated).
    """
    v = np.asarray(v)[::stride]
    m = v.size
    L = n_lags(m, max_lag)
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

    e_k = |v_k|^2 / sigma^2 with sigma^2 = median |v|^2 / ln 2 (:func:`robust_noise_variance`).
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
    sigma2 = robust_noise_variance(v)
    bands = []
    for i in range(n_out):
        if sigma2[i] <= 0:
            continue
        e = np.abs(v[:, i]) ** 2 / sigma2[i]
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
    return (spacing / math.pi) * fourier_sum(omega, v, t - t[0])


def input_coherence_flags(coherence: dict, inputs, m: int, alpha: float,
                          window: int = COHERENCE_WINDOW) -> tuple[dict, ...]:
    """The (output, input) pairs of a :func:`coherence_scan` whose most coherent window
    is beyond chance at family-wise level ``alpha``: its p-value (1 - gamma^2)^(w - 1)
    times the windows tested (m - w + 1 per pair, over every output and input:
    Bonferroni) below ``alpha``. ``m`` the (independent) frequencies scanned."""
    w = max(2, min(window, m))
    n_tests = len(OUTPUT_NAMES) * len(inputs) * max(m - w + 1, 1)
    out = []
    for name in OUTPUT_NAMES:
        for u in inputs:
            entry = coherence[name][u]
            if entry["p_value"] * n_tests < alpha:
                out.append({"output": name, "input": u, "omega_rad_s": entry["omega_rad_s"],
                            "coherence": entry["coherence"], "p_value": entry["p_value"],
                            "tests": n_tests})
    return tuple(out)


def analyse_residuals(likelihood: Likelihood, result: FitResult, *, alpha: float = 0.01,
                      spectra: np.ndarray | None = None) -> ResidualAnalysis:
    """Residual diagnostics of a fit on its likelihood's data (see :class:`ResidualAnalysis`).

    On a zoom grid (spacing below 2 pi/T) the whiteness, band and coherence tests use every
    ``round(1/c)``-th frequency, which are nearly independent. With ``spectra`` (the fit's
    frequency-dependent residual covariance S_k (m, 5, 5), from a noise model with
    disturbances) the tests see each output's residual standardised by sqrt(S_k,ii), so
    the colour the noise model explains is not flagged, and the coherence is with the
    inputs only: a disturbance drives the measured states, and only structure coherent
    with the inputs is a missing effect's. The time scan sees the residual divided by the
    noise model's sqrt(S_ii) (white) or sqrt(S_k,ii) (with disturbances).
    """
    data = likelihood.data
    v = likelihood.residuals(result.values)
    c = grid_correlation_factor(data)
    stride = independent_stride(c)
    if spectra is None:
        S = np.real(np.diag(result.noise_covariance))
        level = np.broadcast_to(S, v.shape)
        tested = v
        standardised = v / np.sqrt(S)
    else:
        level = np.real(np.diagonal(spectra, axis1=1, axis2=2))       # (m, 5)
        S = level.mean(axis=0)
        tested = standardised = v / np.sqrt(level)
    robust = robust_noise_variance(v[::stride])
    t = np.linspace(0.0, data.duration, 512)
    band_time = band_limited_time_series(data, v, t)
    whiteness = tuple(whiteness_test(tested[:, i], stride=stride) for i in range(v.shape[1]))
    bands, n_tests = band_scan(data.omega, tested, alpha / 2, stride=stride)
    regressors = {"dr": data.U[:, 0], "da": data.U[:, 1]}
    if spectra is None:
        regressors.update({s: data.Z[:, i] for i, s in enumerate(STATE_NAMES)})
    coherence = coherence_scan(data.omega, tested, regressors, stride=stride)
    spans, time_tests = time_scan(data.omega, standardised, data.duration, alpha / 2,
                                  stride=stride)
    coherent = (() if spectra is None else
                input_coherence_flags(coherence, ("dr", "da"), data.omega[::stride].size,
                                      alpha / 2))
    return ResidualAnalysis(
        omega=data.omega, residuals=v, noise_variance=S, robust_variance=robust, rms=rms(v),
        rms_band_time=rms(band_time), whiteness=whiteness,
        bands=tuple(bands), coherence=coherence, alpha=alpha, band_tests=n_tests,
        correlation_factor=c, time_spans=tuple(spans), time_tests=time_tests,
        noise_level=np.sqrt(level), coherent=coherent)
