"""The numbers behind the figures of ``bayeslat report``: time histories with fitted initial
states and biases, output and residual spectra, the parameters a legible corner plot shows.

Time histories: given the parameters, the simulated outputs are linear in the initial
state x0 = [beta, p, r, phi](0) and in a constant bias per output,
``y(t) = y_u(t) + sum_i x0_i y_i(t) + b``, where ``y_u`` is the response to the record's
inputs from trim and ``y_i`` the free response to a unit initial state ``i`` (the
difference of two simulations, so output pieces such as sensor biases cancel). The 4 + 5
unknowns are fitted by linear least squares, each output weighted by 1 / its standard
deviation so that no unit dominates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeslat.data.record import FlightData
from bayeslat.inference.estimate import noise_spectra
from bayeslat.inference.likelihood import Likelihood
from bayeslat.loop.replay import fit_time_domain
from bayeslat.model.lateral import LateralModel
from bayeslat.names import OUTPUT_NAMES, STATE_NAMES
from bayeslat.report.source import (loop_likelihoods, noise_state_of, segment_parameters,
                                    theta_of)

#: corner and trace plots show at most this many parameters unless asked for all
LEGIBLE_PARAMETERS = 8
#: how the legible subset is chosen (a sentence for the report)
SUBSET_RULE = ("the {k} least informed parameters: largest posterior standard deviation "
               "relative to |posterior mean|")


@dataclass(frozen=True)
class TimeFit:
    """Measured outputs and the model's, with the fitted initial state and biases.

    ``t`` (n,) from the record's start; ``measured`` and ``model`` (n, 5) in the record's
    units (biases included); ``x0`` (4,) over ``STATE_NAMES``; ``bias`` (5,) over
    ``OUTPUT_NAMES``; ``rms`` (5,) the residual RMS; ``fit_percent`` (5,) the share of
    each output's variance the model explains, 100 (1 - var(residual) / var(measured)).
    """

    t: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    x0: np.ndarray
    bias: np.ndarray
    rms: np.ndarray
    fit_percent: np.ndarray
    label: str = ""


def fit_time_history(model: LateralModel, flight: FlightData, label: str = "") -> TimeFit:
    """The model's outputs for the record's inputs with x0 and biases fitted
    (:func:`bayeslat.loop.replay.fit_time_domain`, each output weighted by 1/its standard
    deviation), with the share of each output's variance the model explains."""
    variance = np.var(np.asarray(flight.outputs, float), axis=0)
    fit = fit_time_domain(model, flight, np.where(variance > 0, variance, 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        explained = 100 * (1 - np.var(fit.residuals, axis=0) / variance)
    return TimeFit(t=fit.t, measured=fit.measured, model=fit.predicted, x0=fit.x0,
                   bias=fit.bias, rms=fit.rms, fit_percent=explained, label=label)


def initial_state_rows(fit: TimeFit) -> list[list]:
    """Rows (quantity, value) of the fitted initial state and biases, for a table."""
    return ([[f"x0 {s}", float(v)] for s, v in zip(STATE_NAMES, fit.x0)]
            + [[f"bias {o}", float(v)] for o, v in zip(OUTPUT_NAMES, fit.bias)])


@dataclass(frozen=True)
class OutputSpectra:
    """One fit in the frequency domain: ``omega`` (m,); ``measured`` Z, ``model`` Y and
    ``residual`` v = Z - Y, each (m, 5) complex; ``noise_level`` (m, 5) the square root of
    the fit's residual spectral density S_ii(omega)."""

    omega: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    residual: np.ndarray
    noise_level: np.ndarray
    label: str = ""


def output_spectra(likelihood: Likelihood, theta: np.ndarray, S: np.ndarray | None = None,
                   label: str = "") -> OutputSpectra:
    """Z, Y(theta), v and the noise level of ``likelihood`` at ``theta``.

    ``S`` is the residual spectral covariance, (5, 5) or (m, 5, 5); None: the covariance
    of the residuals at ``theta`` (what the MLE would estimate).
    """
    data = likelihood.data
    v = likelihood.residuals(np.asarray(theta, float))
    S = likelihood.noise_covariance(v) if S is None else np.asarray(S)
    S = np.broadcast_to(S, (data.m, 5, 5))
    level = np.sqrt(np.clip(np.real(np.diagonal(S, axis1=1, axis2=2)), 0, None))
    return OutputSpectra(omega=np.asarray(data.omega, float), measured=data.Z,
                         model=data.Z - v, residual=v, noise_level=level, label=label)


def loop_spectra(source) -> list[OutputSpectra]:
    """The spectra of LOOP.json's before and after fits (a
    :class:`~bayeslat.report.source.ReportSource` of one maneuver), each with the noise
    level of its own noise model (coloured when the loop carried turbulence)."""
    doc = source.doc
    if not source.segments:
        return [spectra_of_noise_model(L, theta_of(L, doc[key]["parameters"]),
                                       doc.get("noise_model"), key,
                                       label=f"{key}: {doc[key]['model']}")
                for key, L in loop_likelihoods(source).items()]
    labels = [label for label, _, _ in source.segments]
    noise_model = doc.get("noise_model") or {}
    out = []
    for label, _, likelihood in source.segments:
        for key, L in loop_likelihoods(source, likelihood, label).items():
            own = (noise_model.get(key) or {}).get("segments", {}).get(label)
            state = None if own is None else {"decision": noise_model.get("decision"), **own}
            theta = theta_of(L, segment_parameters(doc[key]["parameters"], label, labels))
            out.append(spectra_of_noise_model(L, theta, state,
                                              label=f"{label} {key}: {doc[key]['model']}"))
    return out


def spectra_of_noise_model(likelihood: Likelihood, theta: np.ndarray, noise_model, key=None,
                           label: str = "") -> OutputSpectra:
    """:func:`output_spectra` with the noise level of a file's noise model (FIT.json's,
    POSTERIOR.nc's, or with ``key`` LOOP.json's before/after; see
    :func:`~bayeslat.report.source.noise_state_of`): R + T sum_c Phi_c |g_c|^2 with
    turbulence, else the covariance of the residuals at ``theta``."""
    state = noise_state_of(noise_model, key)
    S = None if state is None else noise_spectra(likelihood, theta, state)
    return output_spectra(likelihood, theta, S, label=label)


def legible_subset(names, draws: np.ndarray, k: int = LEGIBLE_PARAMETERS) -> list[str]:
    """At most ``k`` of ``names`` by :data:`SUBSET_RULE` (in their given order); ``draws``
    (N, len(names))."""
    names = list(names)
    if len(names) <= k:
        return names
    draws = np.asarray(draws, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        relative = np.std(draws, axis=0) / np.abs(np.mean(draws, axis=0))
    relative = np.where(np.isfinite(relative), relative, np.inf)
    chosen = sorted(np.argsort(-relative, kind="stable")[:k])
    return [names[i] for i in chosen]
