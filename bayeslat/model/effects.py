"""The catalogue of candidate effects the diagnosis loop can add to a lateral model.

Every effect is a composable :class:`~bayeslat.model.lateral.Piece` of the same frequency-domain
model, with its own parameters (named with their unit) and a null value at which the
piece changes nothing, so that a score test at the null needs no refit. Each piece
updates the model's arrays and their exact tangents (tests/test_effects.py checks them
against finite differences). Why each is identifiable given the base model's free
parameters, and why Ixz inertia coupling is not in the catalogue, is in docs/effects.md.

Effect names are ``kind`` or ``kind:target`` (interfaces.md): ``sensor_delay:p``,
``input_delay:da``, ``vane_position:beta``, ``accelerometer_position:ay``,
``derivative:Cyr``, ``sidewash_lag``, ``aileron_vortex``, ``fin_buildup``,
``bias:ay``, ``drift:r``. A piece's parameters are called ``<effect>.<name_unit>``
(e.g. ``sensor_delay:p.tau_s``) so that several effects compose without clashes;
:func:`short_name` strips the prefix.

Stages: ``aero`` pieces change the coefficient matrices, ``system`` pieces change
A, B, C, Cd, D (delays multiply a row or column by e^{-j omega tau}, so they are applied
after the other system pieces: :func:`compose` orders them), and ``output`` pieces add a
signal that does not depend on the inputs (bias, drift): the model's ``workspace``
ignores them and :class:`EffectLikelihood` adds them to the predicted spectra.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from bayeslat.errors import ModelError
from bayeslat.inference.likelihood import FrequencyData, Likelihood
from bayeslat.model.lateral import (_DERIVATIVE_SLOTS, DERIVATIVE_BOUND, INPUT_NAMES, OUTPUT_NAMES,
                    LateralModel, Parameter, Piece)

#: kind -> one-line physical explanation (``bayeslat list effects`` prints it)
EFFECT_KINDS: dict[str, str] = {
    "sensor_delay": "<output>: the channel lags the motion by tau_s (sensor dynamics, "
                    "filtering, time-tag skew): its row of C, Cd, D times e^{-j w tau}",
    "input_delay": "<dr|da>: the surface moves tau_s after the recorded deflection "
                   "(actuator lag, linkage, time-tag skew): its column of B, D times e^{-j w tau}",
    "vane_position": "beta: the vane sits x_m ahead of and z_m above the c.g., so it "
                     "reads beta + (x r + z p)/U",
    "accelerometer_position": "ay: the accelerometer sits x_m ahead of and z_m above the "
                              "c.g., so it reads ay + (x r' + z p')/g",
    "derivative": "<name>: a derivative the base model holds fixed is in fact different "
                  "(parameter d_<name>, the change from its held value)",
    "sidewash_lag": "scale_sidewash on the case-I sidewash lag P1 (the fin sees the "
                    "sideslip-induced sidewash with the delay of the trailing vortices)",
    "aileron_vortex": "scale_aileron on the case-I aileron vortex terms P2, P3 (sidewash "
                      "at the fin and antisymmetric downwash at the tail from the aileron's "
                      "trailing vortices)",
    "fin_buildup": "scale_fin on the fin side-force build-up of seed Eq. 4 (Wagner-type "
                   "lag of the fin lift after a change of its angle of attack)",
    "bias": "<output>: a constant offset b in the channel; seen only on a grid that is not "
            "2 pi k/T and without end-point detrending",
    "drift": "<output>: a linear drift d (t - T/2) in the channel; seen on any grid "
             "unless the data were end-point detrended",
}

#: not in the catalogue, and why (docs/effects.md)
NOT_IN_CATALOGUE = {
    "Ixz": "inertia coupling only rescales the Cl and Cn derivatives (M^{-1} mixes the "
           "roll and yaw rows): the free derivatives absorb it exactly, so no residual can "
           "reveal it; it is a structure choice made from mass data",
}

_DELAY_BOUND = 0.5          # s
_POSITION_BOUND = 30.0      # m
_SCALE_BOUND = 10.0         # -


def short_name(parameter: str) -> str:
    """``"sensor_delay:p.tau_s"`` -> ``"tau_s"`` (the parameter's name within its effect)."""
    return parameter.rsplit(".", 1)[-1]


def parse_effect(name: str) -> tuple[str, str | None]:
    """Split an effect name into (kind, target); raise ModelError for unknown kinds."""
    kind, _, target = name.partition(":")
    if kind not in EFFECT_KINDS:
        raise ModelError(f"unknown effect kind '{kind}' in '{name}'; kinds are "
                         f"{', '.join(EFFECT_KINDS)}")
    return kind, (target or None)


class Effect(Piece):
    """A catalogue piece: an effect name, parameters with a null value, an apply order."""

    order = 0           # system pieces apply in increasing order (delays last)
    kind = "effect"

    def __init__(self, name: str, parameters: Sequence[Parameter], description: str):
        self.name = name
        self._parameters = tuple(parameters)
        self.description = description

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return self._parameters

    @property
    def null(self) -> np.ndarray:
        """Parameter values at which the effect is absent."""
        return np.zeros(len(self._parameters))

    def _param(self, short: str, unit: str, bound: float, description: str) -> Parameter:
        return Parameter(f"{self.name}.{short}", 0.0, True, -bound, bound, unit, description)


# --------------------------------------------------------------------------- delays
class SensorDelay(Effect):
    """Output channel delayed by tau: Y_i -> e^{-j w tau} Y_i (row i of C, Cd and D)."""

    stage, order, kind = "system", 10, "sensor_delay"

    def __init__(self, output: str):
        if output not in OUTPUT_NAMES:
            raise ModelError(f"sensor_delay:{output}: unknown output; outputs are "
                             f"{', '.join(OUTPUT_NAMES)}")
        self.index = OUTPUT_NAMES.index(output)
        super().__init__(f"sensor_delay:{output}", (), EFFECT_KINDS["sensor_delay"])
        self._parameters = (self._param("tau_s", "s", _DELAY_BOUND,
                                        f"delay of the {output} channel"),)

    def apply(self, ws, values, columns, model):
        i = self.index
        phase = np.exp(-1j * ws.omega[None, :] * values[:, :1])        # (nb, nw)
        for name in ("C", "Cd", "D"):
            mat, dmat = getattr(ws, name), getattr(ws, "d" + name)
            mat[:, :, i, :] *= phase[:, :, None]
            if ws.jacobian:
                dmat[:, :, :, i, :] *= phase[:, None, :, None]
                if columns[0] >= 0:
                    dmat[:, columns[0], :, i, :] += -1j * ws.omega[None, :, None] * mat[:, :, i, :]


class InputDelay(Effect):
    """Input delayed by tau: U_j -> e^{-j w tau} U_j (column j of B and D)."""

    stage, order, kind = "system", 10, "input_delay"

    def __init__(self, input_name: str):
        if input_name not in INPUT_NAMES:
            raise ModelError(f"input_delay:{input_name}: unknown input; inputs are "
                             f"{', '.join(INPUT_NAMES)}")
        self.index = INPUT_NAMES.index(input_name)
        super().__init__(f"input_delay:{input_name}", (), EFFECT_KINDS["input_delay"])
        self._parameters = (self._param("tau_s", "s", _DELAY_BOUND,
                                        f"delay of the {input_name} input"),)

    def apply(self, ws, values, columns, model):
        j = self.index
        phase = np.exp(-1j * ws.omega[None, :] * values[:, :1])
        for name in ("B", "D"):
            mat, dmat = getattr(ws, name), getattr(ws, "d" + name)
            mat[:, :, :, j] *= phase[:, :, None]
            if ws.jacobian:
                dmat[:, :, :, :, j] *= phase[:, None, :, None]
                if columns[0] >= 0:
                    dmat[:, columns[0], :, :, j] += -1j * ws.omega[None, :, None] * mat[:, :, :, j]


# --------------------------------------------------------------------------- positions
class VanePosition(Effect):
    """Sideslip vane x ahead of and z above the c.g.: beta_vane = beta + (x r + z p)/U.

    Sign check: the vane's lateral velocity is v + (omega x r_v)_y with r_v = (x, 0, -z)
    in body axes (z down), (omega x r_v)_y = r x - p (-z) = x r + z p. A yaw rate to the
    right swings a vane ahead of the c.g. to the right, into a wind from the right: beta
    reads high (Klein & Morelli's beta_v = beta - z_v p/V + x_v r/V with z_v = -z).
    """

    stage, order, kind = "system", 0, "vane_position"

    def __init__(self, output: str = "beta"):
        if output != "beta":
            raise ModelError(f"vane_position:{output}: only the beta vane is modelled")
        super().__init__("vane_position:beta", (), EFFECT_KINDS["vane_position"])
        self._parameters = (
            self._param("x_m", "m", _POSITION_BOUND, "vane ahead of the c.g."),
            self._param("z_m", "m", _POSITION_BOUND, "vane above the c.g."))

    def apply(self, ws, values, columns, model):
        U = model.constants.U
        ws.C[:, :, 0, 2] += (values[:, 0] / U)[:, None]
        ws.C[:, :, 0, 1] += (values[:, 1] / U)[:, None]
        if ws.jacobian:
            if columns[0] >= 0:
                ws.dC[:, columns[0], :, 0, 2] += 1 / U
            if columns[1] >= 0:
                ws.dC[:, columns[1], :, 0, 1] += 1 / U


class AccelerometerPosition(Effect):
    """Accelerometer x ahead of and z above the c.g.: ay += (x r' + z p')/g (via Cd).

    Sign check as for the vane: the lateral acceleration of the point r_a = (x, 0, -z)
    adds (omega' x r_a)_y = x r' + z p' (Klein & Morelli: a_y - z_a p'/g + x_a r'/g with
    z_a = -z). The rates' derivatives enter through Cd, so the finite-record boundary
    term Cd Dx of the likelihood stays consistent.
    """

    stage, order, kind = "system", 0, "accelerometer_position"

    def __init__(self, output: str = "ay"):
        if output != "ay":
            raise ModelError(f"accelerometer_position:{output}: only ay is modelled")
        super().__init__("accelerometer_position:ay", (), EFFECT_KINDS["accelerometer_position"])
        self._parameters = (
            self._param("x_m", "m", _POSITION_BOUND, "accelerometer ahead of the c.g."),
            self._param("z_m", "m", _POSITION_BOUND, "accelerometer above the c.g."))

    def apply(self, ws, values, columns, model):
        g = model.constants.g
        ws.Cd[:, :, 4, 2] += (values[:, 0] / g)[:, None]
        ws.Cd[:, :, 4, 1] += (values[:, 1] / g)[:, None]
        if ws.jacobian:
            if columns[0] >= 0:
                ws.dCd[:, columns[0], :, 4, 2] += 1 / g
            if columns[1] >= 0:
                ws.dCd[:, columns[1], :, 4, 1] += 1 / g


# --------------------------------------------------------------------------- aerodynamics
class DerivativeChange(Effect):
    """A derivative held fixed in the base model changes by d (null 0)."""

    stage, order, kind = "aero", 0, "derivative"

    def __init__(self, derivative: str):
        if derivative not in _DERIVATIVE_SLOTS:
            raise ModelError(f"derivative:{derivative}: unknown derivative; expected one of "
                             f"{', '.join(_DERIVATIVE_SLOTS)}")
        self.derivative = derivative
        super().__init__(f"derivative:{derivative}", (), EFFECT_KINDS["derivative"])
        self._parameters = (self._param(f"d_{derivative}", "1/rad", DERIVATIVE_BOUND,
                                        f"change of {derivative} from its held value"),)

    def apply(self, ws, values, columns, model):
        matrix, row, col, is_rate = _DERIVATIVE_SLOTS[self.derivative]
        scale = model.constants.b / (2 * model.constants.U) if is_rate else 1.0
        target = ws.Cx if matrix == "x" else ws.Cu
        target[:, :, row, col] += (scale * values[:, 0])[:, None]
        if ws.jacobian and columns[0] >= 0:
            dtarget = ws.dCx if matrix == "x" else ws.dCu
            dtarget[:, columns[0], :, row, col] += scale


def _forms(aircraft, forms=None):
    if forms is not None:
        return forms
    from bayeslat.aero.indicial import unsteady_forms   # lazy: being developed alongside

    return unsteady_forms(aircraft, kind="fitted")


class _FrequencyCache:
    """Per-grid cache of frequency-dependent terms (the model is evaluated on few grids)."""

    def __init__(self, compute):
        self._compute, self._cache = compute, {}

    def __call__(self, omega: np.ndarray):
        key = np.ascontiguousarray(omega, dtype=float).tobytes()
        if key not in self._cache:
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = self._compute(np.asarray(omega, dtype=float))
        return self._cache[key]


class UnsteadyScale(Effect):
    """scale x (case-I unsteady term - the base case's own): P1 (``sidewash_lag``) or P2, P3
    (``aileron_vortex``), entering as in spec section 4.

    On a case III base the aileron terms are added whole (their steady part the free
    Cyda, Clda, Cnda absorb; the lag makes the scale identifiable), on a case II base only
    their lag; P1 has no steady part. Null 0 = the base model; 1 = the seed's case I term.
    """

    stage, order = "aero", 0

    def __init__(self, kind: str, aircraft, base_case: str = "III", forms=None):
        if kind not in ("sidewash_lag", "aileron_vortex"):
            raise ModelError(f"UnsteadyScale: kind '{kind}' is not sidewash_lag or aileron_vortex")
        if base_case == "I":
            raise ModelError(f"{kind}: the case I model already has every unsteady term")
        aircraft.require("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")
        self.kind, self.aircraft, self.base_case = kind, aircraft, base_case
        self.forms = _forms(aircraft, forms)
        short = "scale_sidewash" if kind == "sidewash_lag" else "scale_aileron"
        super().__init__(kind, (), EFFECT_KINDS[kind])
        self._parameters = (self._param(short, "-", _SCALE_BOUND,
                                        f"{kind} relative to the seed's case I term"),)
        self.terms = _FrequencyCache(self._terms)

    def _terms(self, omega):
        from bayeslat.aero.transforms import unsteady_terms

        ac = self.aircraft
        full = unsteady_terms(self.forms, ac.a_v, ac.a_t, omega, case="I")
        own = unsteady_terms(self.forms, ac.a_v, ac.a_t, omega, case=self.base_case)
        return tuple(np.asarray(f - o, dtype=complex) for f, o in zip(full, own))

    def _increments(self, model, omega):
        """(dCx column beta, dCu column da) per unit scale: (nw, 3) each."""
        k = model.constants
        P1, P2, P3 = self.terms(omega)
        if self.kind == "sidewash_lag":
            return np.stack([k.k8 * P1, k.k10 * P1, -k.k11 * P1], axis=-1), None
        return None, np.stack([-k.k8 * P2, -k.k10 * P2 - k.k9 * P3, k.k11 * P2], axis=-1)

    def apply(self, ws, values, columns, model):
        dx, du = self._increments(model, ws.omega)
        scale = values[:, 0][:, None, None]
        if dx is not None:
            ws.Cx[:, :, :, 0] += scale * dx[None]
            if ws.jacobian and columns[0] >= 0:
                ws.dCx[:, columns[0], :, :, 0] += dx[None]
        if du is not None:
            ws.Cu[:, :, :, 1] += scale * du[None]
            if ws.jacobian and columns[0] >= 0:
                ws.dCu[:, columns[0], :, :, 1] += du[None]


class FinBuildup(Effect):
    """The fin side-force build-up of seed Eq. 4, times ``scale_fin`` (null 0).

    The build-up adds (S_v/S) a_v y s/(s + 2 z u/c_v) alpha_f to the fin's side-force
    coefficient (the increment over the quasi-steady fin force, as in
    :mod:`bayeslat.sim.simulate`), with the fin angle alpha_f = (1 + ss_beta - P1/a_v) beta
    + (P2/a_v) da of the base case (case III: (1 + ss_beta) beta); the fin force rolls
    by z_v/b and yaws by -l_v/b.
    """

    stage, order, kind = "aero", 0, "fin_buildup"

    def __init__(self, aircraft, base_case: str = "III", forms=None):
        aircraft.require("S_v", "a_v", "z_v", "l_v")
        self.aircraft, self.base_case = aircraft, base_case
        self.forms = _forms(aircraft, forms)
        if self.forms.fin_buildup is None:
            raise ModelError("fin_buildup: the unsteady forms have no Eq. 4 build-up form")
        super().__init__("fin_buildup", (), EFFECT_KINDS["fin_buildup"])
        self._parameters = (self._param("scale_fin", "-", _SCALE_BOUND,
                                        "fin build-up relative to seed Eq. 4"),)
        self.terms = _FrequencyCache(self._terms)

    def _terms(self, omega):
        from bayeslat.aero.forms import steady_value
        from bayeslat.aero.transforms import fin_buildup_factor, unsteady_terms

        ac = self.aircraft
        lag = ac.a_v * (1 - fin_buildup_factor(self.forms.fin_buildup, omega))
        P1, P2, _ = unsteady_terms(self.forms, ac.a_v, ac.a_t, omega, case=self.base_case)
        ss_beta = steady_value(self.forms.sidewash_beta)
        per_beta = lag * (1 + ss_beta - P1 / ac.a_v)
        per_da = lag * P2 / ac.a_v
        return np.asarray(per_beta, complex), np.asarray(per_da, complex)

    def apply(self, ws, values, columns, model):
        k = model.constants
        arm = np.array([k.k8, k.k10, -k.k11])
        per_beta, per_da = self.terms(ws.omega)
        dx = per_beta[:, None] * arm
        du = per_da[:, None] * arm
        scale = values[:, 0][:, None, None]
        ws.Cx[:, :, :, 0] += scale * dx[None]
        ws.Cu[:, :, :, 1] += scale * du[None]
        if ws.jacobian and columns[0] >= 0:
            ws.dCx[:, columns[0], :, :, 0] += dx[None]
            ws.dCu[:, columns[0], :, :, 1] += du[None]


# --------------------------------------------------------------------------- output terms
class OutputSignal(Effect):
    """An additive signal in one output channel, independent of the inputs (stage "output").

    ``shape(omega, duration)`` is the finite Fourier transform over the record of the
    signal per unit parameter; the model's workspace ignores the piece and
    :class:`EffectLikelihood` adds ``value * shape`` to the output's predicted spectrum.
    """

    stage, order = "output", 0

    def __init__(self, kind: str, output: str):
        if output not in OUTPUT_NAMES:
            raise ModelError(f"{kind}:{output}: unknown output; outputs are {', '.join(OUTPUT_NAMES)}")
        self.kind, self.index = kind, OUTPUT_NAMES.index(output)
        unit = _OUTPUT_UNITS[output]
        super().__init__(f"{kind}:{output}", (), EFFECT_KINDS[kind])
        if kind == "bias":
            short, text = f"b_{unit}", f"constant offset of {output}"
        else:
            short, text = f"d_{unit}_per_s", f"drift rate of {output} (about mid-record)"
        self._parameters = (Parameter(f"{self.name}.{short}", 0.0, True, -math.inf,
                                      math.inf, f"{unit}" + ("" if kind == "bias" else "/s"), text),)

    def shape(self, omega: np.ndarray, duration: float) -> np.ndarray:
        """int_0^T f(t) e^{-j w t} dt for f = 1 (bias) or t - T/2 (drift), (nw,)."""
        s = 1j * np.asarray(omega, dtype=float)
        edge = np.exp(-s * duration)
        const = (1 - edge) / s
        if self.kind == "bias":
            return const
        return -duration * edge / s + (1 - edge) / s**2 - 0.5 * duration * const

    def apply(self, ws, values, columns, model):
        return None


class Bias(OutputSignal):
    """A constant offset in one output channel (parameter ``b_<unit>``)."""

    kind = "bias"

    def __init__(self, output: str):
        super().__init__("bias", output)


class Drift(OutputSignal):
    """A linear drift d (t - T/2) in one output channel (parameter ``d_<unit>_per_s``)."""

    kind = "drift"

    def __init__(self, output: str):
        super().__init__("drift", output)


_OUTPUT_UNITS = {"beta": "rad", "p": "rad_s", "r": "rad_s", "phi": "rad", "ay": "g"}


# --------------------------------------------------------------------------- factory
def make_effect(name: str, aircraft, *, base_case: str = "III", forms=None) -> Effect:
    """The catalogue piece for an effect name (``kind`` or ``kind:target``).

    ``base_case`` is the case of the model the piece is added to (the unsteady and fin
    build-up pieces depend on it); ``forms`` the indicial functions for those (default:
    ``bayeslat.aero.indicial.unsteady_forms(aircraft)``).
    """
    from bayeslat.aircraft import load_aircraft

    kind, target = parse_effect(name)
    needs_target = kind in ("sensor_delay", "input_delay", "derivative", "bias", "drift")
    if needs_target and target is None:
        raise ModelError(f"effect '{name}' needs a target ('{kind}:<target>')")
    if kind == "sensor_delay":
        return SensorDelay(target)
    if kind == "input_delay":
        return InputDelay(target)
    if kind == "vane_position":
        return VanePosition(target or "beta")
    if kind == "accelerometer_position":
        return AccelerometerPosition(target or "ay")
    if kind == "derivative":
        return DerivativeChange(target)
    if kind == "bias":
        return Bias(target)
    if kind == "drift":
        return Drift(target)
    if target is not None:
        raise ModelError(f"effect '{kind}' takes no target (got '{name}')")
    aircraft = load_aircraft(aircraft)
    if kind in ("sidewash_lag", "aileron_vortex"):
        return UnsteadyScale(kind, aircraft, base_case, forms)
    return FinBuildup(aircraft, base_case, forms)


def visibility(data: FrequencyData) -> dict[str, str]:
    """Whether bias and drift are seen by this transform, and why (``{kind: reason}``).

    A constant's finite transform (1 - e^{-jwT})/(jw) vanishes on the natural grid
    w = 2 pi k/T; a linear drift's, -T e^{-jwT}/(jw) + ..., does not. End-point
    detrending removes both exactly.
    """
    if data.detrended:
        reason = "removed exactly by end-point detrending"
        return {"bias": reason, "drift": reason}
    out = {"drift": ""}
    out["bias"] = ("its finite transform vanishes on the natural grid 2 pi k/T"
                   if data.natural else "")
    return out


def candidate_effects(model: LateralModel, data: FrequencyData, *,
                      kinds: Iterable[str] | None = None) -> tuple[list[str], dict[str, str]]:
    """The catalogue effects that can be added to ``model`` on ``data``.

    Returns (names, skipped) where ``skipped`` maps an effect name or kind to the reason
    it is not offered (not visible on this transform, missing tail geometry, already in
    the model, no derivative held fixed...).
    """
    kinds = list(EFFECT_KINDS) if kinds is None else list(kinds)
    present = {getattr(p, "name", "") for p in model.pieces}
    names: list[str] = []
    skipped: dict[str, str] = {}
    seen = visibility(data)
    free = set(model.parameter_set.free_names)
    for kind in kinds:
        if kind not in EFFECT_KINDS:
            raise ModelError(f"unknown effect kind '{kind}'; kinds are {', '.join(EFFECT_KINDS)}")
        if kind == "sensor_delay":
            names += [f"sensor_delay:{o}" for o in OUTPUT_NAMES]
        elif kind == "input_delay":
            names += [f"input_delay:{i}" for i in INPUT_NAMES]
        elif kind == "vane_position":
            names.append("vane_position:beta")
        elif kind == "accelerometer_position":
            names.append("accelerometer_position:ay")
        elif kind == "derivative":
            held = [n for n in _DERIVATIVE_SLOTS if n not in free]
            names += [f"derivative:{n}" for n in held]
            if not held:
                skipped["derivative"] = "the base model holds no derivative fixed"
        elif kind in ("bias", "drift"):
            if seen[kind]:
                skipped[kind] = seen[kind]
            else:
                names += [f"{kind}:{o}" for o in OUTPUT_NAMES]
        elif kind in ("sidewash_lag", "aileron_vortex", "fin_buildup"):
            if kind != "fin_buildup" and model.case == "I":
                skipped[kind] = "the case I model already has every unsteady term"
                continue
            missing = [k for k in ("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")
                       if not model.aircraft.has(k)]
            if missing:
                skipped[kind] = f"the aircraft has no tail geometry ({', '.join(missing)})"
            else:
                names.append(kind)
    kept = [n for n in names if n not in present]
    for n in names:
        if n in present:
            skipped[n] = "already in the model"
    return kept, skipped


def compose(model: LateralModel, effects: Sequence[Effect]) -> LateralModel:
    """``model`` with ``effects`` added, system pieces ordered so that delays act last."""
    pieces = list(model.pieces_extra) + list(effects)
    rank = {"aero": 0, "system": 1, "output": 2}
    pieces.sort(key=lambda p: (rank.get(p.stage, 1), getattr(p, "order", 0)))
    return model._rebuild(pieces=tuple(pieces))


# --------------------------------------------------------------------------- likelihood
class EffectLikelihood(Likelihood):
    """The package likelihood with the model's ``output`` pieces (bias, drift) added.

    ``Y = (C + s Cd) X + Cd Dx + D U + sum_e value_e shape_e``; the output pieces'
    parameters are model parameters (their sensitivity is the shape itself). With no
    output pieces it is exactly :class:`~bayeslat.inference.likelihood.Likelihood`.
    """

    def __init__(self, model: LateralModel, data: FrequencyData, *,
                 mask: np.ndarray | None = None, **kw):
        super().__init__(model, data, **kw)
        #: (m, 5) weights 0/1: residual entries left out (a band of one output); with a
        #: mask, use a fixed noise covariance (S estimated from masked residuals is low)
        self.mask = None if mask is None else np.asarray(mask, dtype=float)
        free_index = np.cumsum(model.parameter_set.free_mask) - 1
        names = model.parameter_set.names
        self._signals = []
        for piece in model.pieces:
            if piece.stage != "output":
                continue
            for p in piece.parameters:
                i = names.index(p.name)
                col = int(free_index[i]) if model.parameter_set.free_mask[i] else -1
                shape = piece.shape(data.omega, data.duration)
                self._signals.append((piece.index, i, col, shape))

    def _offset(self, theta: np.ndarray) -> np.ndarray | None:
        if not self._signals:
            return None
        theta = np.asarray(theta, dtype=float)
        th = theta.reshape(-1, self.n)[:, :self.n_model]
        full = self.model.parameter_set.full(th)
        out = np.zeros((full.shape[0], self.data.m, len(OUTPUT_NAMES)), complex)
        for row, i, _, shape in self._signals:
            out[:, :, row] += full[:, i][:, None] * shape[None]
        return out

    def residuals(self, theta):
        v = super().residuals(theta)
        off = self._offset(theta)
        if off is not None:
            v = v - (off[0] if np.asarray(theta).ndim == 1 else off)
        return v if self.mask is None else v * self.mask

    def residuals_and_jacobian(self, theta):
        v, J = super().residuals_and_jacobian(theta)
        off = self._offset(theta)
        if off is not None:
            J = J.copy()
            for row, _, col, shape in self._signals:
                if col >= 0:
                    J[:, row, col] += shape
            v = v - off[0]
        if self.mask is not None:
            v, J = v * self.mask, J * self.mask[..., None]
        return v, J


def make_likelihood(model: LateralModel, data: FrequencyData, **kw) -> Likelihood:
    """The likelihood of a model with any catalogue effects (see :class:`EffectLikelihood`)."""
    return EffectLikelihood(model, data, **kw)
