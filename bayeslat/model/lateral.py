"""The lateral equations of motion in the frequency domain (spec section 4).

One model object serves the MLE, the posterior and the diagnosis loop: named parameters
and ``predict(theta, omega)``, which broadcasts over a leading batch of parameter vectors
(walkers) and over frequencies with no Python loop over either.

Structure. The model is assembled from composable *pieces* in two stages:

1. aerodynamic stage: pieces add to the coefficient matrices ``Cx`` (3 x 4: CY, Cl, Cn
   per state beta, p, r, phi) and ``Cu`` (3 x 2: per input dr, da), possibly frequency
   dependent (the unsteady terms P1..P3);
2. the rigid-body equations turn coefficients into ``A(omega) x = B u`` with
   ``A = s M - F_kin - Q Cx``, ``B = Q Cu``, ``Q = diag(qS/(mU), qSb/Ix, qSb/Iz)``,
   ``M`` the Ixz inertia coupling, ``F_kin`` the kinematics (alpha0, theta0), and the
   output equation ``z = C x + Cd x' + D u``;
3. system stage: pieces change A, B, C, Cd, D (sensor and input delays, sensor positions).

Each piece also propagates exact first derivatives with respect to the free parameters
(forward mode, product rule where a piece multiplies), so the likelihood gets exact
sensitivities from the same pass.

Equations (SI, rad; ay in g):
  CY = Cyb beta + Cyp p b/(2U) + Cyr r b/(2U) + Cydr dr + Cyda da   (Cl, Cn alike)
  beta' = (qS/(mU)) CY + sin(a0) p - cos(a0) r + (g cos(th0)/U) phi
  Ix p' - Ixz r' = qSb Cl,   Iz r' - Ixz p' = qSb Cn,   phi' = p + tan(th0) r
  ay = qS CY/(m g)  ("side_force"), or (U/g)(beta' - sin(a0) p + cos(a0) r) - cos(th0) phi
  ("kinematic"; the seed's C row [jw/k7, 0, 1/k7, -1] for a0 = th0 = 0).
With a0 = th0 = Ixz = 0 this is the seed's Eq. 15-16 with k1..k7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, Sequence

import numpy as np

from bayeslat.aircraft import DERIVATIVE_NAMES, Aircraft, LateralConstants, load_aircraft
from bayeslat.errors import ModelError

STATE_NAMES = ("beta", "p", "r", "phi")
INPUT_NAMES = ("dr", "da")
OUTPUT_NAMES = ("beta", "p", "r", "phi", "ay")
CASES = ("I", "II", "III")

#: where each derivative sits: (matrix, coefficient row, column, rate-scaled?)
_DERIVATIVE_SLOTS = {}
for _row, _c in enumerate(("Cy", "Cl", "Cn")):
    for _col, (_suffix, _rate) in enumerate((("b", False), ("p", True), ("r", True))):
        _DERIVATIVE_SLOTS[_c + _suffix] = ("x", _row, _col, _rate)
    for _col, _suffix in enumerate(("dr", "da")):
        _DERIVATIVE_SLOTS[_c + _suffix] = ("u", _row, _col, False)

DERIVATIVE_BOUND = 5.0


class _BoundedCache(dict):
    """A small memo: values computed once per key (a frequency grid, a parameter layout);
    emptied when it would hold more than ``size`` entries, so long runs over many grids
    cannot grow it without bound."""

    def __init__(self, size: int = 16):
        super().__init__()
        self.size = size

    def get_or_compute(self, key, compute):
        if key not in self:
            if len(self) >= self.size:
                self.clear()
            self[key] = compute()
        return self[key]


def _grid_key(omega: np.ndarray) -> bytes:
    """Cache key of a frequency grid."""
    return np.ascontiguousarray(omega, dtype=float).tobytes()


@dataclass(frozen=True)
class Parameter:
    """A named model parameter: value (start or truth), free or fixed, bounds, unit."""

    name: str
    value: float
    free: bool = True
    lower: float = -math.inf
    upper: float = math.inf
    unit: str = "-"
    description: str = ""


class Workspace:
    """Arrays one model evaluation builds, with their tangents (d/d free parameter).

    Shapes: batch ``nb``, frequencies ``nw``, free parameters ``npar``. Values are
    ``(nb, nw, rows, cols)``; tangents ``(nb, npar, nw, rows, cols)`` (None when no
    Jacobian is wanted).

    Layout: the model stores each array component-major (every matrix entry a contiguous
    ``(nb, nw)`` block) and exposes it in the shapes above as a transposed view, so pieces
    index and update them as usual while the batched solve reads contiguous blocks.
    The output matrices ``C``, ``Cd``, ``D`` and their tangents are built on first access
    (a system piece that changes them, or a caller that reads them); until then the
    likelihood uses their known form (``output_rows``) and never fills the zeros.
    """

    _LAZY = ("C", "Cd", "D", "dC", "dCd", "dD")

    def __init__(self, omega, s, nb, npar, Cx, Cu, dCx=None, dCu=None, A=None, B=None,
                 C=None, Cd=None, D=None, dA=None, dB=None, dC=None, dCd=None, dD=None):
        self.omega, self.s, self.nb, self.npar = omega, s, nb, npar
        self.Cx, self.Cu, self.dCx, self.dCu = Cx, Cu, dCx, dCu
        self.A, self.B, self.dA, self.dB = A, B, dA, dB
        self.output_rows: OutputRows | None = None
        for name, value in (("C", C), ("Cd", Cd), ("D", D), ("dC", dC), ("dCd", dCd),
                            ("dD", dD)):
            if value is not None:
                setattr(self, name, value)

    def __getattr__(self, name):
        # only reached for attributes not set yet: the lazy output matrices
        if name in Workspace._LAZY:
            rows = self.__dict__.get("output_rows")
            if rows is None:
                return None
            value = rows.materialise(name)
            setattr(self, name, value)
            return value
        raise AttributeError(f"'Workspace' object has no attribute '{name}'")

    @property
    def jacobian(self) -> bool:
        return self.dCx is not None

    @property
    def output_materialised(self) -> bool:
        """Whether C, Cd or D exist as arrays (a piece or a caller asked for them)."""
        return any(n in self.__dict__ for n in ("C", "Cd", "D"))


@dataclass
class OutputRows:
    """The rigid-body output equation before any system piece: states, then ay.

    ``z = C x + Cd x' + D u`` with rows 0-3 of C the identity (beta, p, r, phi), rows 0-3
    of Cd and D zero, and row 4 (ay) given here: ``c`` (4 entries, arrays ``(nb, nw)`` or
    numbers), ``cd`` (4 numbers), ``d`` (2 arrays or None); tangents ``dc``, ``dd``
    (arrays ``(nb, npar, nw)``, or None).
    """

    nb: int
    nw: int
    npar: int
    jacobian: bool
    c: tuple
    cd: tuple
    d: tuple | None
    dc: tuple | None = None
    dd: tuple | None = None

    def materialise(self, name: str) -> np.ndarray | None:
        """The full array ``name`` (C, Cd, D or a tangent) as the model defines it."""
        tangent = name.startswith("d") and name != "D"
        if tangent and not self.jacobian:
            return None
        cols = 2 if name in ("D", "dD") else 4
        lead = (self.nb, self.npar, self.nw) if tangent else (self.nb, self.nw)
        buf = np.zeros((5, cols) + lead, complex)
        if name == "C":
            for i in range(4):
                buf[i, i] = 1.0
        row = {"C": self.c, "Cd": self.cd, "D": self.d, "dC": self.dc, "dCd": None,
               "dD": self.dd}[name]
        if row is not None:
            for j, entry in enumerate(row):
                buf[4, j] = entry
        return _entries_last(buf)


class Piece:
    """A composable term of the model (subclass and override ``apply``).

    ``stage`` is "aero" (changes Cx, Cu) or "system" (changes A, B, C, Cd, D).
    ``parameters`` are the piece's own; ``apply`` receives their values as an array
    ``(nb, n_own)`` and, for each, the column of the free-parameter tangent axis (or -1
    when the parameter is fixed).
    """

    name: str = "piece"
    stage: str = "aero"
    description: str = ""

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return ()

    def apply(self, ws: Workspace, values: np.ndarray, columns: Sequence[int],
              model: "LateralModel") -> None:
        raise NotImplementedError


class Derivatives(Piece):
    """The quasi-steady stability and control derivatives (linear in the parameters)."""

    name = "derivatives"
    stage = "aero"
    description = "quasi-steady stability and control derivatives"

    def __init__(self, values: dict[str, float], fixed: Iterable[str] = (),
                 bound: float = DERIVATIVE_BOUND):
        fixed = set(fixed)
        self._parameters = tuple(
            Parameter(n, float(values[n]), n not in fixed, -bound, bound, "1/rad",
                      "stability/control derivative")
            for n in DERIVATIVE_NAMES)
        self._tangent_cache = _BoundedCache()

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return self._parameters

    def apply(self, ws, values, columns, model):
        rate = model.constants.b / (2 * model.constants.U)
        for i, p in enumerate(self._parameters):
            matrix, row, col, is_rate = _DERIVATIVE_SLOTS[p.name]
            scale = rate if is_rate else 1.0
            target = ws.Cx if matrix == "x" else ws.Cu
            target[:, :, row, col] += (scale * values[:, i])[:, None]
        if ws.jacobian:
            # the tangents of linear terms are constants: one cached block per matrix
            for dtarget, matrix in ((ws.dCx, "x"), (ws.dCu, "u")):
                dtarget += self._tangent(matrix, rate, tuple(columns), ws.npar,
                                         dtarget.shape[3:])[None, :, None]

    def _tangent(self, matrix, rate, columns, npar, shape) -> np.ndarray:
        def compute():
            out = np.zeros((npar,) + shape)
            for i, p in enumerate(self._parameters):
                where, row, col, is_rate = _DERIVATIVE_SLOTS[p.name]
                if where == matrix and columns[i] >= 0:
                    out[columns[i], row, col] += rate if is_rate else 1.0
            return out

        return self._tangent_cache.get_or_compute((matrix, rate, columns, npar), compute)


class UnsteadyAero(Piece):
    """The seed's unsteady terms P1, P2, P3 (sidewash lag from beta; aileron vortex system).

    Case I uses the full transforms, case II their steady values (time lags omitted);
    a model for case III simply has no such piece. The terms enter (spec section 4):
    CY_beta += k8 P1, Cl_beta += k10 P1, Cn_beta -= k11 P1,
    CY_da -= k8 P2, Cl_da -= k10 P2 + k9 P3, Cn_da += k11 P2.
    """

    name = "unsteady"
    stage = "aero"

    def __init__(self, forms, a_v: float, a_t: float, case: str = "I"):
        if case not in ("I", "II"):
            raise ModelError(f"unsteady terms exist for cases I and II, not '{case}'")
        self.forms, self.a_v, self.a_t, self.case = forms, a_v, a_t, case
        self.description = f"unsteady vortex aerodynamics, case {case}"
        self._cache = _BoundedCache()

    def terms(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P1, P2, P3 on a frequency grid (evaluated once per grid, then cached)."""
        from bayeslat.aero.transforms import unsteady_terms

        def compute():
            P = unsteady_terms(self.forms, self.a_v, self.a_t, np.asarray(omega, float),
                               case=self.case)
            return tuple(np.asarray(p, dtype=complex) for p in P)

        return self._cache.get_or_compute(_grid_key(omega), compute)

    def apply(self, ws, values, columns, model):
        k = model.constants
        P1, P2, P3 = self.terms(ws.omega)
        ws.Cx[:, :, 0, 0] += k.k8 * P1
        ws.Cx[:, :, 1, 0] += k.k10 * P1
        ws.Cx[:, :, 2, 0] -= k.k11 * P1
        ws.Cu[:, :, 0, 1] -= k.k8 * P2
        ws.Cu[:, :, 1, 1] -= k.k10 * P2 + k.k9 * P3
        ws.Cu[:, :, 2, 1] += k.k11 * P2


class FinBuildup(Piece):
    """Fin side-force build-up (seed Eq. 4, 8): the fin force lags its angle.

    The fin's force is the Duhamel integral of dC_y = -a_v [1 - y e^{-rate t}] over its
    angle alpha_f = beta + sigma1 + sigma2, i.e. Phi(s) = 1 - y s/(s + rate) times the
    quasi-steady force -a_v alpha_f. The increment over the quasi-steady force (which
    the derivatives already hold) is dCY = -k8 a_v (Phi - 1) alpha_f, rolling with
    z_v/b and yawing with -l_v/b:
    alpha_f = (1 + ss_beta) beta - (P1/a_v) beta + (P2/a_v) da, with P1, P2 of the
    model's case (case III: alpha_f = (1 + ss_beta) beta).
    """

    name = "fin_buildup"
    stage = "aero"
    description = "fin side-force build-up (seed Eq. 4)"

    def __init__(self, forms, a_v: float, a_t: float, case: str):
        if forms is None or forms.fin_buildup is None:
            raise ModelError("fin build-up needs UnsteadyForms with a fin_buildup form (Eq. 4)")
        self.forms, self.a_v, self.a_t, self.case = forms, a_v, a_t, case
        self._cache = _BoundedCache()

    def _gains(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from bayeslat.aero.forms import steady_value
        from bayeslat.aero.transforms import fin_buildup_factor, unsteady_terms

        def compute():
            phi1 = fin_buildup_factor(self.forms.fin_buildup, omega) - 1
            ss_beta = steady_value(self.forms.sidewash_beta)
            P1, P2, _ = unsteady_terms(self.forms, self.a_v, self.a_t, omega, case=self.case)
            return -self.a_v * phi1 * (1 + ss_beta) + phi1 * P1, -phi1 * P2

        return self._cache.get_or_compute(_grid_key(omega), compute)

    def apply(self, ws, values, columns, model):
        k = model.constants
        beta_gain, da_gain = self._gains(ws.omega)
        for row, arm in ((0, k.k8), (1, k.k10), (2, -k.k11)):
            ws.Cx[:, :, row, 0] += arm * beta_gain
            ws.Cu[:, :, row, 1] += arm * da_gain


@dataclass(frozen=True)
class ParameterSet:
    """All parameters of a model in order, with the free subset as a vector."""

    parameters: tuple[Parameter, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if p.free)

    @property
    def free_mask(self) -> np.ndarray:
        return np.array([p.free for p in self.parameters])

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.parameters])

    @property
    def theta0(self) -> np.ndarray:
        """The free parameters' current values as a vector."""
        return self.values[self.free_mask]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        free = [p for p in self.parameters if p.free]
        return (np.array([p.lower for p in free]), np.array([p.upper for p in free]))

    def __getitem__(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ModelError(f"no parameter '{name}'; parameters are {', '.join(self.names)}")

    def full(self, theta: np.ndarray) -> np.ndarray:
        """Free vector(s) ``(..., n_free)`` -> all parameters ``(nb, n_all)``."""
        theta = np.asarray(theta, dtype=float)
        mask = self.free_mask
        if theta.shape[-1] != mask.sum():
            raise ModelError(
                f"theta has {theta.shape[-1]} entries; the model has {mask.sum()} free "
                f"parameters ({', '.join(self.free_names)})")
        batch = theta.reshape(-1, theta.shape[-1])
        out = np.broadcast_to(self.values, (batch.shape[0], mask.size)).copy()
        out[:, mask] = batch
        return out

    def as_dict(self, theta: np.ndarray) -> dict[str, float]:
        """One free vector -> {name: value} for all parameters."""
        return dict(zip(self.names, self.full(theta)[0].tolist()))


class LateralModel:
    """Linear lateral-directional model: named parameters and batched ``predict``.

    Parameters
    ----------
    aircraft : Aircraft or str
        The airplane (flight condition, mass data, geometry, a-priori derivatives).
    case : {"I", "II", "III"}
        I = all unsteady terms, II = time lags omitted, III = quasi-steady (spec 4).
    forms : UnsteadyForms, optional
        The indicial functions for cases I and II; by default the fitted Eq. 1-4 forms
        of ``bayeslat.aero.indicial.unsteady_forms(aircraft)``.
    ay : {"side_force", "kinematic"}
        Form of the lateral-acceleration output (identical predictions for this model;
        they differ once sensor-position effects or boundary terms are involved).
    fin_buildup : bool
        Add the fin side-force build-up of seed Eq. 4 (for Fig. 6).
    pieces : sequence of Piece
        Further terms (e.g. the diagnosis loop's effects), applied after the built-in ones.
    fixed : iterable of str, optional
        Derivatives held fixed (default: the aircraft file's ``[estimation] fixed``).
    """

    def __init__(self, aircraft: Aircraft | str, case: str = "III", *, forms=None,
                 ay: str = "side_force", pieces: Sequence[Piece] = (),
                 fixed: Iterable[str] | None = None, derivatives: dict | None = None,
                 fin_buildup: bool = False):
        self.aircraft = load_aircraft(aircraft)
        if case not in CASES:
            raise ModelError(f"unknown case '{case}'; expected one of {', '.join(CASES)}")
        if ay not in ("side_force", "kinematic"):
            raise ModelError(f"unknown ay form '{ay}'; expected 'side_force' or 'kinematic'")
        self.case, self.ay = case, ay
        self.constants: LateralConstants = self.aircraft.constants()
        fixed = self.aircraft.fixed if fixed is None else tuple(fixed)
        base = [Derivatives(derivatives or dict(self.aircraft.derivatives), fixed)]
        if case in ("I", "II") or fin_buildup:
            self.aircraft.require("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")
            if forms is None:
                from bayeslat.aero.indicial import unsteady_forms

                forms = unsteady_forms(self.aircraft, kind="fitted")
        if case in ("I", "II"):
            base.append(UnsteadyAero(forms, self.aircraft.a_v, self.aircraft.a_t, case))
        if fin_buildup:
            base.append(FinBuildup(forms, self.aircraft.a_v, self.aircraft.a_t, case))
        self.forms, self.fin_buildup = forms, fin_buildup
        self._n_base = len(base)
        self.pieces: tuple[Piece, ...] = tuple(base) + tuple(pieces)
        params = [p for piece in self.pieces for p in piece.parameters]
        names = [p.name for p in params]
        dupes = {n for n in names if names.count(n) > 1}
        if dupes:
            raise ModelError(f"parameter name(s) {sorted(dupes)} defined by two pieces")
        self.parameter_set = ParameterSet(tuple(params))
        self._slices = []
        start = 0
        for piece in self.pieces:
            n = len(piece.parameters)
            self._slices.append(slice(start, start + n))
            start += n
        k = self.constants
        self._M = np.array([[1, 0, 0, 0], [0, 1, -k.Ixz / k.Ix, 0],
                            [0, -k.Ixz / k.Iz, 1, 0], [0, 0, 0, 1]], dtype=float)
        self._F_kin = np.array([
            [0, math.sin(k.alpha0), -math.cos(k.alpha0), k.g * math.cos(k.theta0) / k.U],
            [0, 0, 0, 0], [0, 0, 0, 0], [0, 1, math.tan(k.theta0), 0]], dtype=float)
        self._Q = np.array([k.qbar * k.S / (k.mass * k.U), k.qbar * k.S * k.b / k.Ix,
                            k.qbar * k.S * k.b / k.Iz])
        self._grid_cache = _BoundedCache()

    # ----- construction helpers (new objects; a model is never changed in place)
    def with_pieces(self, *pieces: Piece) -> "LateralModel":
        """A new model with further pieces appended."""
        return self._rebuild(pieces=self.pieces_extra + tuple(pieces))

    def with_parameters(self, **changes) -> "LateralModel":
        """A new model whose parameters have new values and/or free flags.

        ``changes`` maps a name to a value, or to a dict with ``value``/``free``/bounds.
        """
        new = object.__new__(LateralModel)
        new.__dict__.update(self.__dict__)
        params = []
        for p in self.parameter_set.parameters:
            c = changes.get(p.name)
            if c is None:
                params.append(p)
            elif isinstance(c, dict):
                params.append(replace(p, **c))
            else:
                params.append(replace(p, value=float(c)))
        unknown = set(changes) - set(self.parameter_set.names)
        if unknown:
            raise ModelError(f"unknown parameter(s) {sorted(unknown)}; parameters are "
                             f"{', '.join(self.parameter_set.names)}")
        new.parameter_set = ParameterSet(tuple(params))
        return new

    @property
    def pieces_extra(self) -> tuple[Piece, ...]:
        return self.pieces[self._n_base:]

    def _rebuild(self, pieces) -> "LateralModel":
        values = {p.name: p for p in self.parameter_set.parameters}
        derivs = {n: values[n].value for n in DERIVATIVE_NAMES}
        fixed = [n for n in DERIVATIVE_NAMES if not values[n].free]
        model = LateralModel(self.aircraft, self.case, forms=self.forms, ay=self.ay,
                             pieces=pieces, fixed=fixed, derivatives=derivs,
                             fin_buildup=self.fin_buildup)
        keep = {n: {"value": p.value, "free": p.free} for n, p in values.items()
                if n in model.parameter_set.names}
        return model.with_parameters(**keep)

    # ----- parameters
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the free parameters, the order of ``theta``."""
        return self.parameter_set.free_names

    @property
    def theta0(self) -> np.ndarray:
        """The free parameters' values (truth for simulation, start for estimation)."""
        return self.parameter_set.theta0

    # ----- evaluation
    def workspace(self, theta: np.ndarray, omega: np.ndarray, jacobian: bool = False) -> Workspace:
        """Evaluate all pieces: A, B, C, Cd, D (and tangents) for a batch and a grid."""
        omega = np.asarray(omega, dtype=float)
        if omega.ndim != 1:
            raise ModelError("omega must be a one-dimensional array of frequencies in rad/s")
        full = self.parameter_set.full(theta)
        nb, nw = full.shape[0], omega.size
        free_mask = self.parameter_set.free_mask
        npar = int(free_mask.sum())
        ws = Workspace(
            omega=omega, s=1j * omega, nb=nb, npar=npar,
            Cx=_component_major((3, 4), (nb, nw)), Cu=_component_major((3, 2), (nb, nw)),
            dCx=_component_major((3, 4), (nb, npar, nw)) if jacobian else None,
            dCu=_component_major((3, 2), (nb, npar, nw)) if jacobian else None)
        columns_all = np.where(free_mask, np.cumsum(free_mask) - 1, -1)
        staged = list(zip(self.pieces, self._slices))
        for piece, sl in staged:
            if piece.stage == "aero":
                piece.apply(ws, full[:, sl], columns_all[sl], self)
        self._rigid_body(ws)
        for piece, sl in staged:
            if piece.stage == "system":
                piece.apply(ws, full[:, sl], columns_all[sl], self)
        return ws

    def _grid_matrix(self, omega: np.ndarray) -> np.ndarray:
        """``s M - F_kin`` on a grid, component-major ``(4, 4, nw)`` (cached per grid)."""
        def compute():
            s = 1j * omega
            return np.ascontiguousarray(
                np.moveaxis(s[:, None, None] * self._M - self._F_kin, 0, -1))

        return self._grid_cache.get_or_compute(_grid_key(omega), compute)

    def _rigid_body(self, ws: Workspace) -> None:
        k, Q = self.constants, self._Q
        nb, nw = ws.Cx.shape[:2]
        Qc = Q[:, None, None, None]
        A0 = self._grid_matrix(ws.omega)[:, :, None, :]                # (4, 4, 1, nw)
        A = np.empty((4, 4, nb, nw), complex)
        np.multiply(-Qc, _entries_first(ws.Cx), out=A[:3])
        A[:3] += A0[:3]
        A[3] = A0[3]
        B = np.empty((4, 2, nb, nw), complex)
        np.multiply(Qc, _entries_first(ws.Cu), out=B[:3])
        B[3] = 0
        ws.A, ws.B = _entries_last(A), _entries_last(B)
        ay_gain = k.qbar * k.S / (k.mass * k.g)
        jac = ws.jacobian
        if self.ay == "side_force":
            # ay = qS CY/(m g): the CY row of the coefficients, entry by entry
            rows = OutputRows(
                nb, nw, ws.npar, jac, c=tuple(ay_gain * _entries_first(ws.Cx)[0]),
                cd=(0.0, 0.0, 0.0, 0.0), d=tuple(ay_gain * _entries_first(ws.Cu)[0]),
                dc=tuple(ay_gain * _entries_first(ws.dCx)[0]) if jac else None,
                dd=tuple(ay_gain * _entries_first(ws.dCu)[0]) if jac else None)
        else:
            rows = OutputRows(
                nb, nw, ws.npar, jac,
                c=(0.0, -k.U / k.g * math.sin(k.alpha0), k.U / k.g * math.cos(k.alpha0),
                   -math.cos(k.theta0)),
                cd=(k.U / k.g, 0.0, 0.0, 0.0), d=None)
        ws.output_rows = rows
        if jac:
            npar = ws.npar
            Qt = Qc[..., None]
            dA = np.empty((4, 4, nb, npar, nw), complex)
            np.multiply(-Qt, _entries_first(ws.dCx), out=dA[:3])
            dA[3] = 0
            dB = np.empty((4, 2, nb, npar, nw), complex)
            np.multiply(Qt, _entries_first(ws.dCu), out=dB[:3])
            dB[3] = 0
            ws.dA, ws.dB = _entries_last(dA), _entries_last(dB)

    @property
    def M(self) -> np.ndarray:
        """Inertia-coupling matrix multiplying x' in the state equations."""
        return self._M

    def predict(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Frequency response H(j omega) from inputs [dr, da] to outputs z.

        ``theta``: ``(n_free,)`` or ``(nb, n_free)``; returns ``(nw, 5, 2)`` or
        ``(nb, nw, 5, 2)`` complex.
        """
        theta = np.asarray(theta, dtype=float)
        ws = self.workspace(theta, omega)
        H = _output_map(ws) @ BatchLU(ws.A).solve(ws.B) + ws.D
        return H[0] if theta.ndim == 1 else H

    def response(self, theta: np.ndarray, omega: np.ndarray, U: np.ndarray,
                 delta_x: np.ndarray | None = None) -> np.ndarray:
        """Output spectra of a finite record: ``Y = (C + s Cd) X + Cd Dx + D U``.

        ``X = A^{-1} (B U - M Dx)`` with the boundary term ``Dx = x(T) e^{-jwT} - x(0)``
        of a record that does not start and end at trim (spec section 6); ``U`` is
        ``(nw, 2)``, ``delta_x`` ``(nw, 4)`` or None. Returns ``(nw, 5)`` or ``(nb, nw, 5)``.
        """
        theta = np.asarray(theta, dtype=float)
        ws = self.workspace(theta, omega)
        Y = _output_spectra(ws, self._M, U, delta_x)
        return Y[0] if theta.ndim == 1 else Y

    def eigenvalues(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Eigenvalues of the quasi-steady state matrix (unsteady terms at omega = 0)."""
        theta = self.theta0 if theta is None else theta
        ws = self.workspace(theta, np.zeros(1))
        F = -ws.A[0, 0]  # A(0) = -F for s = 0
        return np.linalg.eigvals(np.linalg.solve(self._M, F))


def _component_major(cols: tuple[int, int], lead: tuple[int, ...]) -> np.ndarray:
    """Zeros ``lead + cols`` stored entry by entry (each entry a contiguous block)."""
    return _entries_last(np.zeros(cols + lead, complex))


def _entries_last(buf: np.ndarray) -> np.ndarray:
    """View of a component-major ``(rows, cols, *lead)`` array as ``(*lead, rows, cols)``."""
    return buf.transpose(tuple(range(2, buf.ndim)) + (0, 1))


def _entries_first(arr: np.ndarray) -> np.ndarray:
    """View of a ``(*lead, rows, cols)`` array as ``(rows, cols, *lead)``."""
    n = arr.ndim
    return arr.transpose((n - 2, n - 1) + tuple(range(n - 2)))


def _output_map(ws: Workspace) -> np.ndarray:
    """C + s Cd: the output matrix acting on the state transform X."""
    return ws.C + ws.s[None, :, None, None] * ws.Cd


def _output_spectra(ws: Workspace, M: np.ndarray, U: np.ndarray,
                    delta_x: np.ndarray | None) -> np.ndarray:
    """Y = (C + s Cd) A^{-1} (B U - M Dx) + Cd Dx + D U, batched: (nb, nw, 5).

    Entry by entry over (batch, frequency) blocks: one LU factorisation per matrix, and
    the output rows from their known form unless a piece has built C, Cd or D.
    """
    U = np.asarray(U)
    u = [U[..., j] for j in range(U.shape[-1])]
    rhs = [_dot([ws.B[..., i, j] for j in range(len(u))], u) for i in range(4)]
    dx = None
    if delta_x is not None:
        dx = [delta_x[..., j] for j in range(4)]
        for i in range(4):
            for j in range(4):
                if M[i, j] != 0:
                    rhs[i] = rhs[i] - (dx[j] if M[i, j] == 1 else M[i, j] * dx[j])
    X = BatchLU(ws.A).solve_rows(rhs)
    if ws.output_materialised or ws.output_rows is None:
        Xm = np.stack(X, axis=-1)[..., None]
        Y = _output_map(ws) @ Xm + ws.D @ U[..., None]
        if delta_x is not None:
            Y = Y + ws.Cd @ delta_x[..., None]
        return Y[..., 0]
    rows = ws.output_rows
    ay = _dot(rows.c, X)
    if any(rows.cd):
        s = ws.s
        xd = [s * X[j] if dx is None else s * X[j] + dx[j] for j in range(4)]
        ay = ay + _dot(rows.cd, xd)
    if rows.d is not None:
        ay = ay + _dot(rows.d, u)
    out = np.empty(np.broadcast_shapes(*(x.shape for x in X), np.shape(ay)) + (5,), complex)
    for i in range(4):
        out[..., i] = X[i]
    out[..., 4] = ay
    return out


def _dot(coefficients, values):
    """sum_j c_j v_j over component lists, skipping coefficients that are the number 0."""
    total = None
    for c, v in zip(coefficients, values):
        if isinstance(c, float) and c == 0:
            continue
        total = c * v if total is None else total + c * v
    return 0.0 if total is None else total


class BatchLU:
    """LU factorisation with partial pivoting of a batch of 4 x 4 complex matrices.

    ``A`` is ``(..., 4, 4)``; the elimination runs entry by entry, vectorised over the
    batch (walkers x frequencies): no Python loop over matrices, and one factorisation
    serves the solve of the state and every sensitivity right-hand side. The pivot of each
    column is the entry of largest ``|Re| + |Im|`` on or below the diagonal (LAPACK's
    ``izamax`` choice), picked per matrix. An exactly singular matrix gives non-finite
    solutions (no exception), so one bad walker does not abort a batch.
    """

    def __init__(self, A: np.ndarray):
        A = np.asarray(A)
        if A.shape[-2:] != (4, 4):
            raise ModelError(f"BatchLU factorises 4 x 4 matrices, not {A.shape[-2:]}")
        self.shape = A.shape[:-2]
        a = [[A[..., i, j] for j in range(4)] for i in range(4)]
        self._swaps: list[list[tuple[int, np.ndarray]]] = []
        self._lower: list[list[np.ndarray]] = []
        self._recip: list[np.ndarray] = []
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for k in range(4):
                self._swaps.append(self._pivot(a, k) if k < 3 else [])
                d = 1.0 / a[k][k]
                self._recip.append(d)
                lower = []
                for i in range(k + 1, 4):
                    factor = a[i][k] * d
                    lower.append(factor)
                    a[i][k] = None          # eliminated: only the multiplier is kept
                    for j in range(k + 1, 4):
                        a[i][j] = a[i][j] - factor * a[k][j]
                self._lower.append(lower)
        self._upper = a

    @staticmethod
    def _pivot(a, k) -> list[tuple[int, np.ndarray]]:
        """Swap rows k and r (r > k) where row r holds the column's largest entry."""
        best = np.abs(a[k][k].real) + np.abs(a[k][k].imag)
        choice = None
        for r in range(k + 1, 4):
            size = np.abs(a[r][k].real) + np.abs(a[r][k].imag)
            larger = size > best
            if larger.any():
                best = np.where(larger, size, best)
                choice = np.where(larger, r, k if choice is None else choice)
        swaps = []
        if choice is None:
            return swaps
        for r in range(k + 1, 4):
            mask = choice == r
            if mask.any():
                swaps.append((r, mask))
                for j in range(k, 4):
                    top, other = a[k][j], a[r][j]
                    a[k][j], a[r][j] = np.where(mask, other, top), np.where(mask, top, other)
        return swaps

    def solve_rows(self, rows: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Solve for right-hand sides given as 4 component arrays.

        Each component broadcasts against the batch shape from the right (extra leading
        axes, e.g. one per parameter, are fine); returns the 4 components of x.
        """
        y = list(rows)
        with np.errstate(invalid="ignore", over="ignore"):
            for k in range(4):
                for r, mask in self._swaps[k]:
                    y[k], y[r] = np.where(mask, y[r], y[k]), np.where(mask, y[k], y[r])
                for i, factor in zip(range(k + 1, 4), self._lower[k]):
                    y[i] = y[i] - factor * y[k]
            x: list = [None] * 4
            for k in range(3, -1, -1):
                acc = y[k]
                for j in range(k + 1, 4):
                    acc = acc - self._upper[k][j] * x[j]
                x[k] = acc * self._recip[k]
        return x

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b for ``b`` of shape ``(..., 4, k)`` (as ``np.linalg.solve``)."""
        b = np.asarray(b)
        if b.shape[-2] != 4:
            raise ModelError(f"right-hand side has {b.shape[-2]} rows; expected 4")
        # the batch axes of the factors line up with b's axes before the last two
        rows = [b[..., i, :] for i in range(4)]
        lu = self._expanded()
        x = lu.solve_rows(rows)
        return np.stack(x, axis=-2)

    def _expanded(self) -> "BatchLU":
        """The factors with a trailing axis, to broadcast against k right-hand sides."""
        new = object.__new__(BatchLU)
        new.shape = self.shape + (1,)
        new._swaps = [[(r, m[..., None]) for r, m in step] for step in self._swaps]
        new._lower = [[f[..., None] for f in step] for step in self._lower]
        new._recip = [d[..., None] for d in self._recip]
        new._upper = [[None if u is None else u[..., None] for u in row] for row in self._upper]
        return new


def batch_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve`` for batches of 4 x 4 complex systems, vectorised (see BatchLU)."""
    return BatchLU(A).solve(b)
