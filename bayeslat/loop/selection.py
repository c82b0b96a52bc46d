"""Fit states and the statistics that choose an effect: score test, thresholds, LR, backward.

The loop fits the base model, ranks every candidate of the catalogue
(:mod:`bayeslat.model.effects`) by the score (Lagrange-multiplier) statistic
LM = g' F^{-1} g at the base fit with the effect's parameters at their null value,
g = 2 Re sum_k J_k^H S^{-1} v_k and F = 2 Re sum_k J_k^H S^{-1} J_k over the base and
effect parameters (no refit per candidate; p-value from chi-square with the effect's
number of parameters k), refits the best few and accepts the best refit whose likelihood
ratio passes

    2 dlnL > max(k ln n, chi2_k^{-1}(1 - alpha / N)),

n = 2 m n_out real observations (BIC), N the number of identifiable candidates at this
step (Bonferroni: family-wise false-alarm rate alpha per step). Both statistics carry the
small-sample factor 1 - p/(2 m n_out) (:func:`small_sample_factor`). On a zoom grid
(spacing d_omega < 2 pi/T) both statistics and n are multiplied by c = T d_omega / (2 pi),
the fraction of independent Fourier values. When the refit still leaves residual
structure, its LR is multiplied by min(1, Wald_coloured / Wald) for the effect's
parameters (:func:`coloured_ratio`); where a localised band persists, the LR must also
pass with each output's flagged band left out (:meth:`Selection.passes_without_bands`).
Two passing candidates whose fits the data cannot tell apart (:func:`vuong_statistic`)
are reported as indistinguishable; after each acceptance every earlier effect must still
pass the same test against the model without it (:meth:`Selection.backward`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Sequence

import numpy as np
from scipy import stats

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.estimate import (estimate, fit_noise_model, per_frequency_loglike,
                                         residual_spectra)
from bayeslat.inference.joint import JointLikelihood, equation_error_start_of
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import FitResult, fit
from bayeslat.inference.process_noise import NoiseState
from bayeslat.loop.residual_tests import (MAX_LAG, ResidualAnalysis, grid_correlation_factor,
                                          independent_stride, n_lags)
from bayeslat.model.effects import compose, short_name
from bayeslat.model.pieces import Piece
from bayeslat.names import OUTPUT_NAMES
from bayeslat.model.lateral import LateralModel


@dataclass(frozen=True)
class FitState:
    """One fitted model: its effects, the model at the estimates, likelihood and fit.

    Of several maneuvers ``likelihood`` is their
    :class:`~bayeslat.inference.joint.JointLikelihood` and ``model`` the first segment's
    (:mod:`bayeslat.loop.segments` gives each segment's own view)."""

    effects: tuple[Piece, ...]
    model: LateralModel
    likelihood: Likelihood
    result: FitResult

    @property
    def values(self) -> dict[str, float]:
        return dict(zip(self.result.names, self.result.values.tolist()))

    @property
    def log_likelihood(self) -> float:
        return float(self.result.log_likelihood)

    @property
    def label(self) -> str:
        """The case, the pieces the base model already had (declared sensors), then the
        loop's effects in the order they were accepted: ``III + sensor_delay:p``."""
        declared = [p.name for p in self.model.pieces_extra
                    if not any(p is e for e in self.effects)]
        return " + ".join([self.model.case] + declared + [e.name for e in self.effects])

    @property
    def coloured(self) -> bool:
        """Does the fit's noise model carry disturbances (a frequency-dependent S_k)?"""
        state = self.result.noise_state
        return state is not None and bool(state.channels)

    @property
    def joint(self) -> bool:
        """Is this a fit of several maneuvers?"""
        return isinstance(self.likelihood, JointLikelihood)

    @cached_property
    def spectra(self) -> np.ndarray:
        """The residual spectral covariance S_k (m, 5, 5) the fit's noise model gives
        ((m, 5 N, 5 N) block-diagonal for N maneuvers)."""
        return residual_spectra(self.likelihood, self.result)

    def per_frequency_loglike(self) -> np.ndarray:
        """ln p_k (m,) at the fit's estimates and noise model."""
        return per_frequency_loglike(self.likelihood, self.result)


def start_values(likelihood: Likelihood, values: dict[str, float]) -> np.ndarray:
    """theta of ``likelihood`` from ``values`` by name, its own start where a name is new."""
    return np.array([values.get(n, v) for n, v in zip(likelihood.names, likelihood.theta0)])


def finite_or_none(x):
    """float(x), or None for None and non-finite values (strict JSON)."""
    return float(x) if x is not None and np.isfinite(x) else None


def effect_estimate(result: FitResult, effect: Piece) -> dict[str, tuple[float, float]]:
    """{short parameter name: (value, crb)} of an effect's parameters in a fit."""
    return {short_name(p.name): (result.value(p.name), result.bound(p.name))
            for p in effect.parameters}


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
    #: accepted with equivalent candidates: every member (this one first), as
    #: :func:`bayeslat.loop.groups.member_report` gives them, and what would separate them
    group: list = field(default_factory=list)
    separate_by: str = ""
    #: accepted: the refits within the noise of this one that are not equivalent to it
    competing: list = field(default_factory=list)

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
        if self.group:
            out["equivalent_to"] = [m["effect"] for m in self.group[1:]]
        if self.note:
            out["note"] = self.note
        return out


#: efficient information below this fraction of the raw information: "absorbed"
ABSORBED = 1e-6


def small_sample_factor(likelihood: Likelihood) -> float:
    """1 - p / (2 m n_out): the noise covariance comes from the same residuals, and each of
    the p real parameters (model and boundary nuisance) takes one of the 2 m n_out real
    degrees of freedom, so S is low and chi-square statistics high by about this factor
    (m the frequencies of every maneuver of a joint likelihood)."""
    n_real = 2 * likelihood.n_frequencies * len(OUTPUT_NAMES)
    return max(0.5, 1.0 - likelihood.n / n_real)


def with_effects(likelihood, effects: Sequence[Piece], masks=None):
    """The likelihood of the same data, noise form and boundary treatment with ``effects``
    added to its model (to every segment's of a joint likelihood); ``masks`` one 0/1
    residual mask per segment (None: none)."""
    if isinstance(likelihood, JointLikelihood):
        masks = [None] * len(likelihood.segments) if masks is None else masks
        return JointLikelihood([with_effects(seg, effects, [mask])
                                for seg, mask in zip(likelihood.segments, masks)],
                               likelihood.labels)
    return Likelihood(compose(likelihood.model, effects), likelihood.data,
                      boundary=likelihood.boundary, noise=likelihood.noise,
                      mask=None if masks is None else masks[0])


def null_sensitivities(state: FitState, effect: Piece
                       ) -> tuple[Likelihood, np.ndarray, np.ndarray, list[int]]:
    """``state``'s model with ``effect`` added at its null: the likelihood, residuals
    (m, 5), sensitivities dY/dtheta (m, 5, n) and the columns of the effect's parameters
    (of several maneuvers: side by side, :class:`~bayeslat.inference.joint.
    JointLikelihood`)."""
    L = with_effects(state.likelihood, [effect])
    theta = start_values(L, state.values)
    own = [L.names.index(p.name) for p in effect.parameters]
    theta[own] = effect.null
    v, J = L.residuals_and_jacobian(theta)
    return L, v, J, own


def score_test(state: FitState, effect: Piece, correlation_factor: float = 1.0
               ) -> tuple[float, float, str]:
    """Score (LM) statistic of ``effect`` at the fit ``state``, its parameters at null.

    Returns (LM, p-value, note); a note says why an effect is not identifiable (no
    sensitivity on these data, or absorbed exactly by the free parameters), and the
    statistic is then 0 with p-value 1.
    """
    L, v, J, own = null_sensitivities(state, effect)
    W = np.linalg.solve(state.spectra, J)                              # S_k^-1 J_k
    g = 2 * np.real(np.einsum("kip,ki->p", W.conj(), v))
    F = 2 * np.real(np.einsum("kip,kiq->pq", J.conj(), W))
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
    F^{-1} B F^{-1} (Morelli & Klein; B = 2 Re sum_{k,l} J_k^H S_k^{-1} R_{k-l} S_l^{-1} J_l
    with the residual autocorrelation R across frequency, Bartlett-tapered up to
    ``max_lag``, formed on the residuals whitened by the fit's S_k)
    over the ordinary Wald statistic with F^{-1}. About 1 for white residuals; below 1 when
    residual structure the fit leaves in place inflates the ordinary statistic.

    Of several maneuvers R is each segment's own (its block, over its own frequencies,
    with its own number of lags): residuals of different maneuvers are independent.
    """
    L, res = state.likelihood, state.result
    v, J = L.residuals_and_jacobian(res.values)
    # whitened by the Cholesky factor of S_k: e_k = C_k^-1 v_k, W_k = C_k^-1 J_k
    C = np.linalg.cholesky(state.spectra)
    e = np.linalg.solve(C, v[..., None])[..., 0]
    W = np.linalg.solve(C, J)
    m = v.shape[0]
    rows = np.repeat([seg.data.m for seg in _segments(L)], len(OUTPUT_NAMES))
    same = np.equal.outer(np.arange(rows.size) // len(OUTPUT_NAMES),
                          np.arange(rows.size) // len(OUTPUT_NAMES))
    lags = n_lags(int(rows.min()), max_lag)
    B = np.zeros((J.shape[2], J.shape[2]))
    for lag in range(-lags, lags + 1):
        a = slice(max(0, lag), m + min(0, lag))
        b = slice(max(0, -lag), m - max(0, lag))
        R = np.einsum("ki,kj->ij", e[a], e[b].conj()) / rows * same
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


def _segments(likelihood) -> tuple[Likelihood, ...]:
    """The one-maneuver likelihoods of ``likelihood`` (itself for one maneuver)."""
    return (likelihood.segments if isinstance(likelihood, JointLikelihood)
            else (likelihood,))


def vuong_statistic(a: FitState, b: FitState) -> float:
    """Vuong's z for two non-nested fits on the same data (positive: ``a`` fits better).

    z = sum_k d_k / (sqrt(m) sd(d)), d_k the difference of the per-frequency
    log-likelihoods at each fit's own estimates and noise covariance; |z| below the
    normal quantile means the data cannot tell the two effects apart.
    """
    d = a.per_frequency_loglike() - b.per_frequency_loglike()
    sd = float(np.std(d))
    if sd <= 0:
        return 0.0
    return float(np.sum(d) / (math.sqrt(d.size) * sd))


def acceptance_threshold(k: int, n_candidates: int, n_observations: float,
                         alpha: float) -> float:
    """max(k ln n, chi2_k quantile at 1 - alpha/N): BIC and a Bonferroni-corrected LR test."""
    bic = k * math.log(max(n_observations, 2.0))
    lr = float(stats.chi2.isf(alpha / max(n_candidates, 1), k))
    return max(bic, lr)


@dataclass(frozen=True)
class Selection:
    """The fits and tests of one loop run: base model, data, noise form and family-wise alpha.

    Every fit composes ``base`` with a tuple of effects and fits it on ``data`` with the
    ``noise`` form of the likelihood; every test runs at level ``alpha``. With a
    ``process_noise`` state (chosen once, at the base model, by :meth:`with_noise_model`)
    every fit also carries that noise model's disturbances, their intensities and time
    constants refitted jointly: the null hypothesis of each test then has the residual
    colour turbulence gives.

    With ``others`` (further maneuvers: (base model, data) each, at their own flight
    conditions) every fit is of the joint likelihood of all
    (:class:`~bayeslat.inference.joint.JointLikelihood`, segments labelled ``labels``):
    the effects' parameters shared like the derivatives, each segment its own boundary
    nuisance and noise model.
    """

    base: LateralModel
    data: FrequencyData
    noise: str
    alpha: float
    process_noise: NoiseState | None = None
    others: tuple[tuple[LateralModel, FrequencyData], ...] = ()
    labels: tuple[str, ...] | None = None

    @property
    def segments(self) -> tuple[tuple[LateralModel, FrequencyData], ...]:
        """(base model, data) of every maneuver, the first one's first."""
        return ((self.base, self.data),) + tuple(self.others)

    @property
    def segment_labels(self) -> tuple[str, ...]:
        """The maneuvers' labels: ``labels``, or s1, s2, ..."""
        return self.labels or tuple(f"s{i}" for i in range(1, len(self.segments) + 1))

    @property
    def coloured(self) -> bool:
        return self.process_noise is not None and bool(self.process_noise.channels)

    @property
    def correlation_factor(self) -> float:
        """c = T d_omega / (2 pi) <= 1 of the data's grid (:func:`grid_correlation_factor`;
        of several maneuvers their mean weighted by their frequencies)."""
        factors = [grid_correlation_factor(data) for _, data in self.segments]
        if len(factors) == 1:
            return factors[0]
        m = [data.m for _, data in self.segments]
        return float(np.dot(factors, m) / sum(m))

    @property
    def n_observations(self) -> float:
        """n = c 2 m n_out: the independent real observations (BIC's n), summed over the
        maneuvers."""
        return float(sum(grid_correlation_factor(data) * 2 * data.m * len(OUTPUT_NAMES)
                         for _, data in self.segments))

    def likelihood(self, effects: Sequence[Piece] = (), masks=None):
        """The likelihood of base + ``effects``: one maneuver's, or the joint likelihood of
        all; ``masks`` one 0/1 residual mask (m_s, 5) per maneuver (None: none)."""
        masks = [None] * len(self.segments) if masks is None else masks
        parts = [Likelihood(compose(model, effects), data, noise=self.noise, mask=mask)
                 for (model, data), mask in zip(self.segments, masks)]
        return JointLikelihood(parts, self.segment_labels) if self.others else parts[0]

    def with_noise_model(self, mode: str) -> tuple[FitState, "Selection"]:
        """The base fit with its noise model chosen by ``mode`` ("auto", "on", "off":
        :func:`bayeslat.inference.estimate.estimate`), and the selection whose fits
        carry that noise model."""
        L = self.likelihood()
        result = estimate(L, equation_error_start_of(L), process_noise=mode)
        state = result.noise_state
        chosen = replace(self, process_noise=state if state is not None and state.channels
                         else None)
        return chosen._state((), L, result), chosen

    def fit(self, effects: Sequence[Piece], start: dict[str, float] | None = None,
            S: np.ndarray | None = None, masks=None) -> FitState:
        """Fit base + ``effects``: from ``start`` by name (None: the equation-error start),
        at a fixed noise covariance ``S`` if given, with residuals weighted by ``masks``
        (one per maneuver; both white-noise fits), else with the selection's noise model."""
        L = self.likelihood(effects, masks)
        theta0 = equation_error_start_of(L) if start is None else start_values(L, start)
        if self.coloured and S is None and masks is None:
            result = fit_noise_model(L, self.process_noise.channels, theta0,
                                     self.process_noise)
        else:
            result = fit(L, theta0, S=S)
        return self._state(tuple(effects), L, result)

    @staticmethod
    def _state(effects, L, result) -> FitState:
        model = L.model
        fitted = model.with_parameters(**{n: result.value(n) for n in model.param_names})
        return FitState(tuple(effects), fitted, L, result)

    def score(self, state: FitState, effect: Piece) -> tuple[float, float, str]:
        """:func:`score_test` of ``effect`` at ``state`` on these data."""
        return score_test(state, effect, self.correlation_factor)

    def lr_statistic(self, larger: FitState, smaller: FitState, factor: float = 1.0) -> float:
        """2 (ln L_larger - ln L_smaller) c ``factor`` (1 - p/(2 m n_out)), p of ``larger``."""
        return float(2 * (larger.log_likelihood - smaller.log_likelihood)
                     * self.correlation_factor * factor
                     * small_sample_factor(larger.likelihood))

    def threshold(self, k: int, n_candidates: int) -> float:
        """:func:`acceptance_threshold` for k parameters among ``n_candidates``."""
        return acceptance_threshold(k, n_candidates, self.n_observations, self.alpha)

    def passes_without_bands(self, state: FitState, trial: FitState, after: ResidualAnalysis,
                             threshold: float) -> tuple[bool, float]:
        """Localised structure the candidate leaves in place: the LR must hold without it.

        The residuals of each output in its own flagged bands of ``after`` (the trial's
        analysis) are left out (a 0/1 mask), both ``state`` and ``trial`` are refitted at
        the noise covariance of the full-band ``state`` fit (a likelihood ratio with known
        noise), and that LR must pass ``threshold``. Returns (passes, LR).
        """
        parts = after.parts if self.others else (after,)
        masks = []
        for (_, data), part in zip(self.segments, parts):
            mask = np.ones((data.m, len(OUTPUT_NAMES)))
            stride = independent_stride(part.correlation_factor)
            for b in part.bands:
                mask[min(b.bins):max(b.bins) + stride, OUTPUT_NAMES.index(b.output)] = 0.0
            masks.append(mask)
        S = state.result.noise_covariance
        base_sub = self.fit(state.effects, state.values, S, masks)
        trial_sub = self.fit(trial.effects, trial.values, S, masks)
        lr = self.lr_statistic(trial_sub, base_sub)
        return lr > threshold, lr

    def backward(self, state: FitState, n_candidates: int) -> tuple[FitState, list[str]]:
        """Drop earlier effects that are no longer significant given the later ones.

        Each effect but the last added must still pass the acceptance test against the
        model without it; the first that fails is dropped and the check starts over.
        Returns the final state and one message per dropped effect.
        """
        dropped: list[str] = []
        changed = True
        while changed and len(state.effects) > 1:
            changed = False
            for eff in state.effects[:-1]:
                rest = tuple(e for e in state.effects if e is not eff)
                without = self.fit(rest, state.values)
                lr = self.lr_statistic(state, without)
                threshold = self.threshold(len(eff.parameters), n_candidates)
                if lr <= threshold:
                    dropped.append(f"dropped {eff.name}: no longer significant "
                                   f"(2 dlnL = {lr:.1f} <= {threshold:.1f})")
                    state = without
                    changed = True
                    break
        return state, dropped
