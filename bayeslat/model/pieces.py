"""Pieces of the lateral model: one class per physical term, for the base model and the loop.

A piece adds its term to the model's arrays and propagates exact first derivatives with
respect to the free parameters (forward mode). Stages:

- ``aero``: adds to the coefficient matrices ``Cx`` (3 x 4: CY, Cl, Cn per state beta,
  p, r, phi) and ``Cu`` (3 x 2: per input dr, da), possibly frequency dependent, through
  their parts (``ws.cx_parts``, ``ws.cu_parts``: the same at every frequency, the same
  for every walker, or over both; :class:`~bayeslat.model.workspace.CoefficientParts`);
- ``system``: changes A, B, C, Cd, D after the rigid-body equations (delays, sensor
  positions; see :mod:`bayeslat.model.effects`);
- ``output``: adds a signal independent of the inputs to the predicted output spectra
  (bias, drift).

The same class serves the base model and the diagnosis loop: in the base model a term's
scale is the constant 1 (no parameter); as a loop candidate it is a free parameter whose
null value 0 leaves the model unchanged, so that a score test at the null needs no refit.

Every piece also knows its time-domain form (:meth:`Piece.prepare_simulation`,
:meth:`Piece.after_simulation`), so that a model with any pieces can be replayed by the
independent time-domain simulator.

The unsteady terms (vortex aerodynamics of Singh & Raisinghani) enter the coefficients as
CY_beta += k8 P1, Cl_beta += k10 P1, Cn_beta -= k11 P1 (sidewash lag from sideslip) and
CY_da -= k8 P2, Cl_da -= k10 P2 + k9 P3, Cn_da += k11 P2 (aileron vortex system: sidewash
at the fin, antisymmetric downwash at the tail), with k8 = S_v/S, k9 = (S_t/S)(ybar_t/b),
k10 = (S_v/S)(z_v/b), k11 = (S_v/S)(l_v/b). P1 vanishes at omega = 0 (the steady sidewash
from beta is inside Cyb, Clb, Cnb); P2 and P3 keep a steady part.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from bayeslat.aero.forms import UnsteadyForms, steady_value
from bayeslat.aero.transforms import fin_buildup_factor, unsteady_terms
from bayeslat.errors import ModelError
from bayeslat.model.linalg import entries_first
from bayeslat.model.memo import BoundedCache, grid_key
from bayeslat.model.parameters import DERIVATIVE_BOUND, DERIVATIVE_SLOTS, Parameter
from bayeslat.names import CASES, DERIVATIVE_NAMES

#: bound on a loop candidate's scale of an unsteady or build-up term
SCALE_BOUND = 10.0
#: tail geometry the unsteady terms need from the airplane file
TAIL_KEYS = ("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")


@dataclass
class SimulationSetup:
    """What a time-domain replay of a model needs, as the pieces set it up.

    ``derivatives`` start at zero and every derivative piece adds its values; ``case`` and
    ``forms`` are those of the simulator's unsteady terms; ``inputs`` the input time
    histories (delays shift them); ``scales`` the loop's scales of the case-I unsteady
    terms (kind -> (scale, steady part kept)); ``fin_scale`` the build-up's scale.
    """

    t: np.ndarray
    inputs: np.ndarray
    case: str
    forms: UnsteadyForms | None
    derivatives: dict = field(default_factory=lambda: dict.fromkeys(DERIVATIVE_NAMES, 0.0))
    scales: dict = field(default_factory=dict)
    fin_scale: float = 0.0


class Piece:
    """A composable term of the model (subclass and override ``apply``).

    ``parameters`` are the piece's own; ``apply`` receives their values as an array
    ``(nb, n_own)`` and, for each, the column of the free-parameter tangent axis (or -1
    when the parameter is fixed). ``kind`` is the effect catalogue's kind of a loop
    candidate (None for a base-model term); ``order`` orders system pieces (delays last).
    """

    name: str = "piece"
    stage: str = "aero"
    kind: str | None = None
    order: int = 0
    description: str = ""
    _parameters: tuple[Parameter, ...] = ()

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return self._parameters

    @property
    def null(self) -> np.ndarray:
        """Parameter values at which the piece changes nothing."""
        return np.zeros(len(self._parameters))

    def _param(self, short: str, unit: str, bound: float, description: str) -> Parameter:
        """A loop parameter named ``<piece>.<short>`` with null value 0."""
        return Parameter(f"{self.name}.{short}", 0.0, True, -bound, bound, unit, description)

    def apply(self, ws, values: np.ndarray, columns: Sequence[int], model) -> None:
        raise NotImplementedError

    # ----- time domain
    def prepare_simulation(self, setup: SimulationSetup, values: Sequence[float]) -> None:
        """Change the simulator's set-up for this term (derivatives, forms, inputs).

        Sensor and output pieces act after the simulation only; an aerodynamic piece
        must say how it enters the simulator.
        """
        if self.stage == "aero":
            raise ModelError(f"piece '{self.name}' has no time-domain form")

    def after_simulation(self, y: np.ndarray, t: np.ndarray, values: Sequence[float],
                         constants) -> None:
        """Change the simulated outputs ``(n, 5)`` in place (sensor effects); default none."""


# --------------------------------------------------------------------------- derivatives
class LinearDerivatives(Piece):
    """Stability and control derivatives: terms linear in their parameters.

    The base model holds all fifteen, each parameter named as the derivative; a loop
    candidate ``derivative:<name>`` holds one, the change ``d_<name>`` of a derivative the
    base model keeps fixed (null 0).
    """

    def __init__(self, parameters: Sequence[Parameter], derivatives: Sequence[str], *,
                 name: str, kind: str | None = None, description: str = ""):
        for d in derivatives:
            if d not in DERIVATIVE_SLOTS:
                raise ModelError(f"unknown derivative '{d}'; expected one of "
                                 f"{', '.join(DERIVATIVE_SLOTS)}")
        self.name, self.kind, self.description = name, kind, description
        self._parameters = tuple(parameters)
        self.derivatives = tuple(derivatives)
        self._tangent_cache = BoundedCache()
        # per matrix: which of the parameters, their (row, column) slots, rate or not
        self._slots = {}
        for matrix in ("x", "u"):
            mine = [(i,) + DERIVATIVE_SLOTS[d][1:] for i, d in enumerate(self.derivatives)
                    if DERIVATIVE_SLOTS[d][0] == matrix]
            self._slots[matrix] = tuple(np.array(c, dtype=int if k < 3 else bool)
                                        for k, c in enumerate(zip(*mine))) if mine else None
        self._scales = BoundedCache()

    @classmethod
    def base(cls, values: dict[str, float], fixed: Iterable[str] = (),
             bound: float = DERIVATIVE_BOUND) -> "LinearDerivatives":
        """All fifteen derivatives at ``values``; those in ``fixed`` held."""
        fixed = set(fixed)
        params = [Parameter(n, float(values[n]), n not in fixed, -bound, bound, "1/rad",
                            "stability/control derivative") for n in DERIVATIVE_NAMES]
        return cls(params, DERIVATIVE_NAMES, name="derivatives",
                   description="quasi-steady stability and control derivatives")

    @classmethod
    def change(cls, derivative: str, description: str = "") -> "LinearDerivatives":
        """The loop candidate ``derivative:<name>``: a held derivative changes by d."""
        name = f"derivative:{derivative}"
        param = Parameter(f"{name}.d_{derivative}", 0.0, True, -DERIVATIVE_BOUND,
                          DERIVATIVE_BOUND, "1/rad", f"change of {derivative} from its held value")
        return cls((param,), (derivative,), name=name, kind="derivative",
                   description=description)

    def apply(self, ws, values, columns, model):
        rate = model.constants.b / (2 * model.constants.U)
        # the same at every frequency: the walker part of the coefficients
        for parts, matrix in ((ws.cx_parts, "x"), (ws.cu_parts, "u")):
            if self._slots[matrix] is not None:
                which, rows, cols, is_rate = self._slots[matrix]
                scale = self._scales.get_or_compute((matrix, rate),
                                                    lambda: np.where(is_rate, rate, 1.0))
                parts.walker[rows, cols] += (values[:, which] * scale).T
        if ws.jacobian:
            # the tangents of linear terms are constants: one cached block per matrix
            for dtarget, matrix in ((ws.dCx, "x"), (ws.dCu, "u")):
                dtarget += self._tangent(matrix, rate, tuple(columns), ws.npar,
                                         dtarget.shape[3:])[None, :, None]

    def _tangent(self, matrix, rate, columns, npar, shape) -> np.ndarray:
        def compute():
            out = np.zeros((npar,) + shape)
            for i, d in enumerate(self.derivatives):
                where, row, col, is_rate = DERIVATIVE_SLOTS[d]
                if where == matrix and columns[i] >= 0:
                    out[columns[i], row, col] += rate if is_rate else 1.0
            return out

        return self._tangent_cache.get_or_compute((matrix, rate, columns, npar, shape), compute)

    def prepare_simulation(self, setup, values):
        for d, v in zip(self.derivatives, values):
            setup.derivatives[d] += float(v)


# --------------------------------------------------------------------------- unsteady terms
class ScaledIndicial:
    """keep + scale (f(t) - keep): an indicial function with its lag (or all of it) scaled."""

    def __init__(self, f, keep: float, scale: float):
        self.f, self.keep, self.scale = f, float(keep), float(scale)
        self.ss = self.keep + self.scale * (steady_value(f) - self.keep)

    def __call__(self, t):
        return self.keep + self.scale * (np.asarray(self.f(t), dtype=float) - self.keep)


class UnsteadyTerm(Piece):
    """A vortex term of case ``case`` relative to that of case ``relative_to``, times a scale.

    ``kind`` "sidewash_lag" is P1, "aileron_vortex" P2 and P3. The base model of case I
    holds both kinds (case I relative to III, scale 1), case II the aileron kind (its
    steady P2, P3; P1 is zero there). As the loop candidate on a base model of case
    ``relative_to`` (``free_scale=True``) the term is case I minus the base's own: on a
    case III base the aileron terms whole (their steady part the free Cyda, Clda, Cnda
    absorb; the lag makes the scale identifiable), on a case II base only their lag.
    """

    stage = "aero"

    def __init__(self, kind: str, forms: UnsteadyForms, a_v: float, a_t: float, *,
                 case: str = "I", relative_to: str = "III", free_scale: bool = False,
                 description: str = ""):
        if kind not in ("sidewash_lag", "aileron_vortex"):
            raise ModelError(f"unsteady term kind '{kind}' is not sidewash_lag or aileron_vortex")
        if case not in CASES or relative_to not in CASES:
            raise ModelError(f"unknown case in ({case!r}, {relative_to!r}); cases are {CASES}")
        if free_scale and relative_to == "I":
            raise ModelError(f"{kind}: the case I model already has every unsteady term")
        self.kind_of_term, self.forms, self.a_v, self.a_t = kind, forms, a_v, a_t
        self.case, self.relative_to, self.free_scale = case, relative_to, free_scale
        self.description = description or f"{kind}, case {case} relative to case {relative_to}"
        if free_scale:
            self.name, self.kind = kind, kind
            short = "scale_sidewash" if kind == "sidewash_lag" else "scale_aileron"
            self._parameters = (self._param(short, "-", SCALE_BOUND,
                                            f"{kind} relative to the case I term"),)
        else:
            self.name = f"{kind}[{case}]"
        self._cache = BoundedCache()

    def increments(self, model, omega: np.ndarray):
        """Per unit scale: (Cx beta column, Cu da column) increments, component-major
        ``(3, nw)`` (rows CY, Cl, Cn), or None."""
        def compute():
            full = unsteady_terms(self.forms, self.a_v, self.a_t, omega, case=self.case)
            own = unsteady_terms(self.forms, self.a_v, self.a_t, omega, case=self.relative_to)
            return tuple(np.asarray(f - o, dtype=complex) for f, o in zip(full, own))

        k = model.constants

        def stacked():
            P1, P2, P3 = self._cache.get_or_compute(grid_key(omega), compute)
            if self.kind_of_term == "sidewash_lag":
                return np.stack([k.k8 * P1, k.k10 * P1, -k.k11 * P1]), None
            return None, np.stack([-k.k8 * P2, -k.k10 * P2 - k.k9 * P3, k.k11 * P2])

        # per grid and airplane (a piece serves models at several flight conditions)
        return self._cache.get_or_compute((grid_key(omega), k.k8, k.k9, k.k10, k.k11), stacked)

    def apply(self, ws, values, columns, model):
        dx, du = self.increments(model, ws.omega)
        column = columns[0] if self.free_scale else -1
        for increment, parts, dtarget, col in ((dx, ws.cx_parts, ws.dCx, 0),
                                               (du, ws.cu_parts, ws.dCu, 1)):
            if increment is None:
                continue
            parts.add_kernel(col, increment, values[:, 0] if self.free_scale else None)
            if ws.jacobian and column >= 0:
                entries_first(dtarget)[:, col, :, column] += increment[:, None, :]

    def prepare_simulation(self, setup, values):
        if not self.free_scale:
            return                  # the simulator's own case carries the base term
        setup.scales[self.kind_of_term] = (float(values[0]), self.relative_to == "II")
        setup.forms = self.forms


def scaled_forms(forms: UnsteadyForms, scales: dict) -> UnsteadyForms:
    """The indicial forms with the loop's scales applied: the simulator then runs case I.

    ``scales`` maps "sidewash_lag"/"aileron_vortex" to (scale, keep_steady): the lag (or
    the whole aileron term when its steady part is not kept) is multiplied by the scale.
    """
    ks = scales.get("sidewash_lag", (0.0, False))[0]
    ka = scales.get("aileron_vortex", (0.0, False))[0]
    keep = any(k for _, k in scales.values())      # every scale is relative to one base case
    return dataclasses.replace(
        forms,
        sidewash_beta=ScaledIndicial(forms.sidewash_beta, steady_value(forms.sidewash_beta), ks),
        sidewash_aileron=ScaledIndicial(
            forms.sidewash_aileron, steady_value(forms.sidewash_aileron) if keep else 0.0, ka),
        downwash_aileron=ScaledIndicial(
            forms.downwash_aileron, steady_value(forms.downwash_aileron) if keep else 0.0, ka))


class FinBuildup(Piece):
    """Fin side-force build-up (Eq. 4 of the paper): the fin's force lags its angle.

    The fin's force is the Duhamel integral of dC_y = -a_v [1 - y e^{-rate t}] over its
    angle alpha_f, i.e. Phi(s) = 1 - y s/(s + rate) times the quasi-steady force
    -a_v alpha_f. The increment over the quasi-steady force (which the derivatives hold)
    is a_v (1 - Phi) alpha_f in the fin's side-force coefficient, rolling with z_v/b and
    yawing with -l_v/b, with alpha_f = (1 + ss_beta - P1/a_v) beta + (P2/a_v) da and
    P1, P2 those of ``case`` (case III: alpha_f = (1 + ss_beta) beta). In the base model
    the scale is 1; as a loop candidate ``scale_fin`` is free with null 0.
    """

    stage = "aero"

    def __init__(self, forms: UnsteadyForms, a_v: float, a_t: float, case: str, *,
                 free_scale: bool = False, description: str = "fin side-force build-up"):
        if forms is None or forms.fin_buildup is None:
            raise ModelError("fin_buildup: the unsteady forms have no Eq. 4 build-up form")
        self.forms, self.a_v, self.a_t, self.case = forms, a_v, a_t, case
        self.free_scale, self.description = free_scale, description
        self.name = "fin_buildup"
        if free_scale:
            self.kind = "fin_buildup"
            self._parameters = (self._param("scale_fin", "-", SCALE_BOUND,
                                            "fin build-up relative to Eq. 4"),)
        self._cache = BoundedCache()

    def gains(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fin side-force coefficient increments per unit beta and per unit da, (nw,)."""
        def compute():
            lag = self.a_v * (1 - fin_buildup_factor(self.forms.fin_buildup, omega))
            P1, P2, _ = unsteady_terms(self.forms, self.a_v, self.a_t, omega, case=self.case)
            ss_beta = steady_value(self.forms.sidewash_beta)
            per_beta = lag * (1 + ss_beta - P1 / self.a_v)
            return np.asarray(per_beta, complex), np.asarray(lag * P2 / self.a_v, complex)

        return self._cache.get_or_compute(grid_key(omega), compute)

    def apply(self, ws, values, columns, model):
        k = model.constants
        arm = np.array([k.k8, k.k10, -k.k11])
        per_beta, per_da = self.gains(ws.omega)
        # component-major: rows (CY, Cl, Cn) x frequencies
        dx, du = arm[:, None] * per_beta, arm[:, None] * per_da
        for parts, increment, col in ((ws.cx_parts, dx, 0), (ws.cu_parts, du, 1)):
            parts.add_kernel(col, increment, values[:, 0] if self.free_scale else None)
        if ws.jacobian and self.free_scale and columns[0] >= 0:
            entries_first(ws.dCx)[:, 0, :, columns[0]] += dx[:, None, :]
            entries_first(ws.dCu)[:, 1, :, columns[0]] += du[:, None, :]

    def prepare_simulation(self, setup, values):
        setup.fin_scale = float(values[0]) if self.free_scale else 1.0
        setup.forms = self.forms
