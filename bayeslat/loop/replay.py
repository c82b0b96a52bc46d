"""Time-domain replay of a fitted model: its outputs simulated for a record's inputs.

The simulator (:func:`bayeslat.sim.simulate.simulate`) is independent of the
frequency-domain model; replaying a fit on the record it was fitted to (or on a second
maneuver) gives the residuals and prediction error in the time domain, and the before/after
time histories of the loop.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

from bayeslat.aero.forms import steady_value
from bayeslat.aircraft import DERIVATIVE_NAMES, load_aircraft
from bayeslat.data.flightdata import FlightData
from bayeslat.errors import ModelError
from bayeslat.loop.report import LoopResult
from bayeslat.model.effects import (AccelerometerPosition, DerivativeChange, Drift, Effect,
                                    FinBuildup, InputDelay, OutputSignal, SensorDelay,
                                    UnsteadyScale, VanePosition)
from bayeslat.model.lateral import Derivatives, LateralModel, UnsteadyAero
from bayeslat.sim.simulate import simulate


class ScaledIndicial:
    """keep + scale (f(t) - keep): an indicial function with its lag (or all of it) scaled."""

    def __init__(self, f, keep: float, scale: float):
        self.f, self.keep, self.scale = f, float(keep), float(scale)
        self.ss = self.keep + self.scale * (steady_value(f) - self.keep)

    def __call__(self, t):
        return self.keep + self.scale * (np.asarray(self.f(t), dtype=float) - self.keep)


def reference_values(data: FlightData, seconds: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Trim reference of a record: mean outputs and inputs over its first ``seconds``."""
    n = max(1, int(round(seconds / data.dt)))
    return data.outputs[:n].mean(axis=0), data.inputs[:n].mean(axis=0)


def measured_from_trim(data: FlightData) -> np.ndarray:
    """The measured outputs as perturbations from trim (:func:`reference_values`): (n, 5)."""
    return data.outputs - reference_values(data)[0]


def simulate_model(model: LateralModel, data: FlightData) -> np.ndarray:
    """Time-domain outputs of ``model`` (at its parameter values) for the inputs of ``data``.

    The simulator integrates the derivatives and the unsteady terms from trim; the catalogue
    effects act as in time: input delays shift the inputs, the vane and accelerometer
    positions add (x r + z p)/U and (x r' + z p')/g (rates' derivatives by central
    differences), sensor delays shift the outputs, a drift adds d t. Inputs are taken as
    perturbations from their mean over the first 0.2 s (trim); outputs are perturbations
    from trim too (compare with :func:`measured_from_trim`; a constant bias is removed by
    that reference). Returns ``(n, 5)``.
    """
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
            sidewash_beta=ScaledIndicial(forms.sidewash_beta, steady_value(forms.sidewash_beta), ks),
            sidewash_aileron=ScaledIndicial(
                forms.sidewash_aileron,
                steady_value(forms.sidewash_aileron) if keep_aileron else 0.0, ka),
            downwash_aileron=ScaledIndicial(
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
    if tau == 0:
        return x
    spline = CubicSpline(t, x)
    ts = t - tau
    out = spline(np.clip(ts, t[0], t[-1]))
    out[ts < t[0]] = 0.0
    return out


def time_domain_residuals(model: LateralModel, data: FlightData) -> np.ndarray:
    """Measured minus simulated outputs, both as perturbations from trim: (n, 5)."""
    return measured_from_trim(data) - simulate_model(model, data)


def at_flight_condition(model: LateralModel, aircraft=None) -> LateralModel:
    """The same model structure and parameter values at another flight condition.

    ``aircraft`` (an Aircraft or a name) is the airplane at that condition; None returns
    ``model`` itself.
    """
    if aircraft is None:
        return model
    values = {p.name: {"value": p.value, "free": p.free} for p in model.parameter_set.parameters}
    derivs = {n: values[n]["value"] for n in DERIVATIVE_NAMES}
    fixed = [n for n in DERIVATIVE_NAMES if not values[n]["free"]]
    fresh = LateralModel(load_aircraft(aircraft), model.case, forms=model.forms, ay=model.ay,
                         pieces=model.pieces_extra, fixed=fixed, derivatives=derivs)
    return fresh.with_parameters(**{n: v for n, v in values.items()
                                    if n in fresh.parameter_set.names})


def time_histories(result: LoopResult, data: FlightData, aircraft=None) -> dict:
    """Measured and simulated time histories before and after (for a figure).

    ``data`` may be the analysed maneuver or a second one (then pass its ``aircraft``,
    the flight condition it was flown at). Returns {"t", "measured", "before", "after",
    "before_label", "after_label"}, outputs as perturbations from trim (n, 5).
    """
    out = {"t": data.t - data.t[0], "measured": measured_from_trim(data),
           "before_label": result.before.label, "after_label": result.after.label}
    for key, state in (("before", result.before), ("after", result.after)):
        out[key] = simulate_model(at_flight_condition(state.model, aircraft), data)
    return out
