"""The estimate a user asks for: the MLE, with turbulence in the noise when the data say so.

:func:`estimate` fits the white-noise output-error model (:func:`bayeslat.inference.mle.fit`),
then, unless ``process_noise="off"``, adds disturbances to the noise model
(:mod:`bayeslat.inference.process_noise`) by forward selection on evidence: each
candidate channel is fitted jointly with the derivatives, and kept when twice the gain
in log-likelihood exceeds the critical value of the boundary test. The intensity
sigma^2 = 0 of a new channel lies on the boundary of its parameter space, so under the
null the likelihood-ratio statistic is a 50:50 mixture of chi-square with 0 and 1
degrees of freedom: the critical value at level alpha is the chi-square(1) quantile at
2 alpha (alpha shared among the candidates of a round, Bonferroni). ``process_noise="on"``
always models the first candidate (a lateral gust in sideslip) and selects the others.

The result's ``recommended`` bound is the process-noise Cramer-Rao bound (from the joint
Fisher information of derivatives and noise parameters) when turbulence is modelled, the
white-noise bound otherwise, both corrected for the bins' correlation on the grid
(:mod:`bayeslat.inference.grid_bounds`); ``crb`` stays the white-noise bound at the
reported estimate.

A :class:`~bayeslat.inference.joint.JointLikelihood` (several maneuvers) is selected the
same way on the joint likelihood (:mod:`bayeslat.inference.joint_noise`): a channel is
added to every segment's noise model, each segment with its own intensity, so the test
of one channel has N intensities on their boundary (N segments). Their statistics are
asymptotically independent (the segments' data are; the shared derivatives couple them
only at second order), so under the null 2 dlnL is the binomial mixture
sum_j C(N, j) 2^-N chi2(j), and the critical value is its quantile
(:func:`mixture_threshold`; N = 1 gives the 50:50 mixture above).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from bayeslat.errors import ModelError
from bayeslat.inference.joint import JointLikelihood, fit_joint
from bayeslat.inference.joint_noise import noise_likelihood, white_state
from bayeslat.inference.likelihood import Likelihood, information
from bayeslat.inference.grid_bounds import grid_corrected
from bayeslat.inference.mle import FitResult, equation_error_start, fit
from bayeslat.inference.process_noise import NoiseState, ProcessNoiseLikelihood
from bayeslat.names import PROCESS_NOISE_MODES

#: channels tried by default, in order: a lateral gust, process noise on p and r, the gust
#: gradients in roll and yaw (the evidence picks among them)
CANDIDATES = ("beta_gust", "p_process", "r_process", "p_gust", "r_gust")
ALPHA = 0.01


def mixture_threshold(alpha: float, n_tests: int = 1, n_boundary: int = 1) -> float:
    """Critical value of 2 dlnL for ``n_boundary`` independent intensities on their
    boundary: the quantile of sum_j C(N, j) 2^-N chi2(j) at level alpha / n_tests
    (N = 1: the 50:50 mixture of chi2_0 and chi2_1, by :func:`chi2_one_isf`)."""
    level = alpha / max(n_tests, 1)
    if n_boundary == 1:
        return chi2_one_isf(2 * level)
    # several maneuvers only: scipy here, not at the start-up of every estimate
    from scipy.optimize import brentq
    from scipy.special import comb
    from scipy.stats import chi2

    weights = comb(n_boundary, np.arange(1, n_boundary + 1)) / 2.0 ** n_boundary

    def excess(c):
        return float(np.sum(weights * chi2.sf(c, np.arange(1, n_boundary + 1)))) - level

    return float(brentq(excess, 0.0, float(chi2.isf(level / 10, n_boundary)) + 10.0))


def chi2_one_isf(q: float) -> float:
    """x with P(chi2_1 > x) = q for 0 < q <= 1.

    P(chi2_1 > x) = erfc(sqrt(x / 2)), so x = 2 z^2 with erfc(z) = q; z by Newton's method
    on ln erfc(z) - ln q, which is concave and decreasing in z: from z = sqrt(-ln q), at or
    beyond the root since erfc(z) <= exp(-z^2), the iterates fall monotonically onto it.
    In the standard library rather than through scipy.stats, whose import would dominate
    the start-up of an estimate.
    """
    if not 0.0 < q <= 1.0:
        raise ValueError(f"tail probability {q} outside (0, 1]")
    target = math.log(q)
    z = math.sqrt(-target)
    for _ in range(200):
        tail = math.erfc(z)
        step = (math.log(tail) - target) * tail / (-2 / math.sqrt(math.pi) * math.exp(-z * z))
        z -= step
        if step <= 4e-16 * z:
            break
    return 2 * z * z


def estimate(likelihood: Likelihood, start: np.ndarray | None = None, *,
             process_noise: str = "auto", candidates=CANDIDATES, alpha: float = ALPHA,
             **fit_options) -> FitResult:
    """The MLE with the noise model chosen as the module docstring says."""
    if process_noise not in PROCESS_NOISE_MODES:
        raise ModelError(f"unknown process-noise mode '{process_noise}'; expected one of "
                         f"{', '.join(PROCESS_NOISE_MODES)}")
    L = likelihood
    if isinstance(L, JointLikelihood):
        white, segments = fit_joint(L, start, **fit_options), L.segments
    else:
        white = fit(L, equation_error_start(L) if start is None else start, **fit_options)
        segments = (L,)
    if process_noise == "off":
        return white
    forms = sorted({seg.noise for seg in segments} - {"diagonal"})
    masked = any(seg.mask is not None for seg in segments)
    if forms or masked:
        note = (f"process noise not modelled: it needs the diagonal measurement-noise form "
                f"(noise form here '{', '.join(forms) or 'diagonal'}'"
                + (", masked residuals" if masked else "") + ")")
        return replace(white, warnings=white.warnings + (note,),
                       noise_model={"decision": "off", "reason": note})
    return _select(L, white, process_noise, tuple(candidates), alpha)


def fit_noise_model(likelihood: Likelihood, channels, start: np.ndarray,
                    state: NoiseState | None = None, **fit_options) -> FitResult:
    """The MLE with a given set of disturbance ``channels`` in the noise model (no
    selection): the white fit from ``start``, then the joint fit of derivatives and noise
    model — from ``start`` and ``state`` when ``state`` has these channels (a fit with
    this noise model, e.g. of a smaller model), else from the white fit. Every fit of one loop run shares the noise
    model's channels this way, so their likelihoods compare."""
    L = likelihood
    white = fit(L, start, **fit_options)
    channels = tuple(channels)
    if not channels:
        return white
    if state is not None and state.channels == channels:
        # from ``start`` (the estimates of a fit with this noise model), not from the
        # white fit's, which turbulence biases; a level fitted negative starts at zero
        P = noise_likelihood(L, channels)
        psi0 = P.pack(np.asarray(start, float), state)
        levels = [level for level, _ in P.level_tau_pairs()]
        psi0[levels] = np.maximum(psi0[levels], 0.0)
        lower, upper = P.bounds()
        psi, ll, F, converged, iterations = P.fit(psi0, lower, upper)
    else:
        P, psi, ll, F, converged, iterations = _fit_channels(
            L, channels, white.values, white_state(L, white.noise_covariance))
    decision = {"decision": "on", "mode": "given", "channels": list(channels),
                "test": "none: the channels were chosen before this fit"}
    return _result(L, white, (P, psi, F, converged, iterations), decision)


def residual_spectra(likelihood: Likelihood, result: FitResult) -> np.ndarray:
    """The residual spectral covariance S_k (m, 5, 5) of a fit: its noise covariance at
    every frequency, or R + T sum_c Phi_c g g^H with its noise model's disturbances.

    Of a :class:`~bayeslat.inference.joint.JointLikelihood`: (m, 5 N, 5 N), each
    segment's S_k in its diagonal block on the rows of its frequencies, and on the
    zero-padded rows beyond them its measurement noise (those rows' residuals and
    sensitivities are zero, so they add nothing to a statistic weighted by S_k^-1)."""
    state = result.noise_state
    m = likelihood.data.m
    if state is None or not state.channels:
        return np.broadcast_to(result.noise_covariance, (m,) + result.noise_covariance.shape)
    if isinstance(likelihood, JointLikelihood):
        S = np.zeros((m,) + result.noise_covariance.shape, complex)
        for s, (seg, own) in enumerate(zip(likelihood.segments, state.segments)):
            block = slice(5 * s, 5 * s + 5)
            theta_s = likelihood.segment_theta(result.values, s)
            S[:, block, block] = np.diag(own.R)
            S[:seg.data.m, block, block] = noise_spectra(seg, theta_s, own)
        return S
    return noise_spectra(likelihood, result.values, state)


def noise_spectra(likelihood: Likelihood, theta: np.ndarray, state: NoiseState) -> np.ndarray:
    """S_k = R + T sum_c Phi_c g_kc g_kc^H (m, 5, 5) of one maneuver's model at ``theta``
    with the noise model ``state``."""
    P = ProcessNoiseLikelihood(likelihood, state.channels)
    _, _, G, _ = P._spectra(theta, False)
    return P.covariance(G, state)


def per_frequency_loglike(likelihood: Likelihood, result: FitResult) -> np.ndarray:
    """ln p_k (m,) of a fit at its own estimates and noise model (of a joint likelihood:
    every segment's frequencies, concatenated)."""
    state = result.noise_state
    if state is None or not state.channels:
        return likelihood.per_frequency_loglike(result.values, result.noise_covariance)
    P = noise_likelihood(likelihood, state.channels)
    return P.per_frequency_loglike(P.pack(result.values, state))


def _fit_channels(L, channels, theta, state):
    """Joint fit of theta and a noise model with ``channels``, from ``state`` (its
    channels a prefix of ``channels``)."""
    P = noise_likelihood(L, channels)
    lower, upper = P.bounds()
    psi, ll, F, converged, iterations = P.fit(P.start(theta, state), lower, upper)
    return P, psi, ll, F, converged, iterations


def _select(L: Likelihood, white: FitResult, mode: str, candidates, alpha) -> FitResult:
    theta = white.values.copy()
    state = white_state(L, white.noise_covariance)
    n_boundary = len(L.segments) if isinstance(L, JointLikelihood) else 1
    ll_current = white.log_likelihood
    current: tuple[str, ...] = ()
    tests = []
    best = None
    remaining = list(candidates)
    while remaining:
        trials = []
        for c in remaining:
            P, psi, ll, F, conv, it = _fit_channels(L, current + (c,), theta, state)
            trials.append((ll, c, P, psi, F, conv, it))
        forced = mode == "on" and not current
        chosen = trials[0] if forced else max(trials, key=lambda x: x[0])
        ll, c, P, psi, F, conv, it = chosen
        statistic = 2 * (ll - ll_current)
        threshold = mixture_threshold(alpha, len(remaining), n_boundary)
        accepted = bool(statistic > threshold or forced)
        tests.append({"disturbance": c, "statistic": float(statistic),
                      "threshold": threshold, "accepted": accepted,
                      "forced": bool(forced and statistic <= threshold),
                      "converged": bool(conv), "iterations": int(it)})
        if not accepted:
            break
        theta_all, state = P.unpack(psi)
        theta, current, ll_current = theta_all, current + (c,), ll
        best = (P, psi, F, conv, it)
        remaining.remove(c)
    decision = {"decision": "on" if current else "off", "mode": mode, "tests": tests,
                "test": "likelihood ratio, 50:50 mixture of chi2(0) and chi2(1) per "
                        f"intensity on its boundary, alpha {alpha} shared per round"
                        + (f"; {n_boundary} intensities per channel (one per segment): "
                           "their binomial mixture" if n_boundary > 1 else "")}
    if best is None:
        return replace(white, noise_model=decision)
    return _result(L, white, best, decision)


def _result(L: Likelihood, white: FitResult, best, decision: dict) -> FitResult:
    P, psi, F, converged, iterations = best
    theta, state = P.unpack(psi)
    n = L.n
    names = P.names
    diag = np.diag(F)
    informative = diag > 1e-14 * max(diag.max(), 1e-300)
    cov_all = np.full(F.shape, np.nan)
    idx = np.flatnonzero(informative)
    cov_all[np.ix_(idx, idx)] = np.linalg.pinv(F[np.ix_(idx, idx)])
    sd_all = np.sqrt(np.clip(np.diag(cov_all), 0, None))
    sd_all[~informative] = np.nan
    cov = cov_all[:n, :n]
    _, _, S, J = P.score_and_information(psi)[1:]
    blocks = (L.segment_blocks(J, S) if isinstance(L, JointLikelihood)
              else L.grid_blocks(J, S))
    cov_bound, method = grid_corrected(cov_all[:n, :n], blocks,
                                       "process-noise Cramer-Rao bound (joint with the noise "
                                       "model)")
    bound = np.sqrt(np.clip(np.diag(cov_bound), 0, None))
    bound[~np.isfinite(sd_all[:n])] = np.nan
    # the white-noise bound at this estimate, for comparison
    v = L.residuals(theta)
    R = L.noise_covariance(v)
    Jw = L.residuals_and_jacobian(theta)[1]
    Fw = information(Jw, np.linalg.inv(R)) + np.diag(P.penalty.precision)
    with np.errstate(invalid="ignore"):
        crb = np.sqrt(np.clip(np.diag(np.linalg.pinv(Fw)), 0, None))
    crb[~np.isfinite(white.crb)] = np.nan
    sd = np.where(np.isfinite(sd_all[:n]), sd_all[:n], np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    model_dict = dict(decision)
    model_dict.update(P.describe(psi, cov_all))
    model_dict["log_likelihood_white"] = float(white.log_likelihood)
    warnings = tuple(w for w in white.warnings if "not converged" not in w)
    if not converged:
        warnings += (f"the joint fit with the noise model did not converge in {iterations} "
                     "iterations",)
    ll = float(P.loglike(psi))
    return replace(white, values=theta, crb=crb, covariance=cov, correlation=corr,
                   converged=bool(converged and white.converged),
                   iterations=white.iterations + iterations, log_likelihood=ll,
                   warnings=warnings, recommended=bound, bound_method=method,
                   noise_model=model_dict, noise_state=state,
                   information={"fisher": F, "names": names, "curvature": F[:n, :n],
                                "recommended_covariance": cov_bound})

