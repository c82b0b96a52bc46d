"""The lateral equations of motion in the frequency domain: the one forward evaluator.

The model's contract is three members, and every consumer (MLE, posterior, loop,
benchmarks, plots) uses only these: ``param_names``, ``theta0`` and

    response(theta, omega, U, dx=None, *, duration=None, jacobian=False)

the output spectra Y of a finite record (and dY/dtheta), batched over a leading axis of
parameter vectors (walkers) and over frequencies with no Python loop over either.
``predict`` is ``response`` with U the identity (the frequency response).

Structure. The model is assembled from composable pieces (:mod:`bayeslat.model.pieces`,
:mod:`bayeslat.model.effects`) in three stages:

1. aerodynamic pieces add to the coefficient matrices ``Cx`` (3 x 4: CY, Cl, Cn per
   state beta, p, r, phi) and ``Cu`` (3 x 2: per input dr, da);
2. the rigid-body equations turn coefficients into ``A(omega) x = B u`` with
   ``A = s M - F_kin - Q Cx``, ``B = Q Cu``, ``Q = diag(qS/(mU), qSb/Ix, qSb/Iz)``,
   ``M`` the Ixz inertia coupling, ``F_kin`` the kinematics (alpha0, theta0), and the
   output equation ``z = C x + Cd x' + D u``;
3. system pieces change A, B, C, Cd, D (sensor and input delays, sensor positions);
   output pieces add signals independent of the inputs (bias, drift).

The solve (:mod:`bayeslat.model.equations`) eliminates phi through its kinematic row
(no aerodynamic term, no input: phi = (p + tan(th0) r + rhs)/(j w)), leaving a 3 x 3
system per walker and frequency; dense A and B are formed only for the system pieces
(whose A is then checked for that row) and for inspection (:meth:`LateralModel.matrices`).

Equations (SI, rad; ay in g):
  CY = Cyb beta + Cyp p b/(2U) + Cyr r b/(2U) + Cydr dr + Cyda da   (Cl, Cn alike)
  beta' = (qS/(mU)) CY + sin(a0) p - cos(a0) r + (g cos(th0)/U) phi
  Ix p' - Ixz r' = qSb Cl,   Iz r' - Ixz p' = qSb Cn,   phi' = p + tan(th0) r
  ay = qS CY/(m g)  ("side_force"), or (U/g)(beta' - sin(a0) p + cos(a0) r) - cos(th0) phi
  ("kinematic"; the paper's C row [jw/k7, 0, 1/k7, -1] for a0 = th0 = 0).
With a0 = th0 = Ixz = 0 this is the paper's Eq. 15-16 with k1 = qS/(mU), k2 = qSb/(2mU^2),
k3 = qSb/Ix, k4 = qSb^2/(2 Ix U), k5 = qSb/Iz, k6 = qSb^2/(2 Iz U), k7 = g/U.

Cases: I = every unsteady term, II = time lags omitted (the steady aileron vortex terms
kept), III = quasi-steady (no vortex system).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, Sequence

import numpy as np

from bayeslat.aero.indicial import unsteady_forms
from bayeslat.aircraft import (FIN_BUILDUP_KEYS, UNSTEADY_KEYS, Aircraft, LateralConstants,
                               load_aircraft)
from bayeslat.errors import ModelError
from bayeslat.model.equations import RigidBody
from bayeslat.model.linalg import entries_first
from bayeslat.model.memo import BoundedCache, grid_key
from bayeslat.model.parameters import ParameterSet
from bayeslat.model.pieces import TAIL_KEYS, FinBuildup, LinearDerivatives, Piece, UnsteadyTerm
from bayeslat.model.workspace import OutputRows, Solver, Workspace
from bayeslat.names import AY_FORMS, CASES, DERIVATIVE_NAMES, DISTURBANCES


@dataclass(frozen=True)
class StateSpace:
    """``A(omega) x = B u - M Dx``, ``z = C x + Cd x' + D u``: arrays ``(nb, nw, rows, cols)``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Cd: np.ndarray
    D: np.ndarray
    M: np.ndarray


@dataclass(frozen=True)
class StateEquation:
    """The state equations in coefficient form at theta, for equation-error regression.

    ``s (M X)_r - (F_kin X)_r = Q_r (Cx_r X + Cu_r U)`` for the rows r = beta, p, r;
    ``Cx`` ``(nw, 3, 4)``, ``Cu`` ``(nw, 3, 2)`` and their tangents ``dCx``, ``dCu``
    ``(npar, nw, 3, cols)`` with respect to the free parameters.
    """

    M: np.ndarray
    F_kin: np.ndarray
    Q: np.ndarray
    Cx: np.ndarray
    Cu: np.ndarray
    dCx: np.ndarray
    dCu: np.ndarray


class LateralModel:
    """Linear lateral-directional model: named parameters and the batched ``response``.

    Parameters
    ----------
    aircraft : Aircraft or str
        The airplane (flight condition, mass data, geometry, a-priori derivatives).
    case : {"I", "II", "III"}
        I = all unsteady terms, II = time lags omitted, III = quasi-steady.
    forms : UnsteadyForms, optional
        The indicial functions for cases I and II; by default the fitted Eq. 1-4 forms
        of ``bayeslat.aero.indicial.unsteady_forms(aircraft)``.
    ay : {"side_force", "kinematic"}
        Form of the lateral-acceleration output (identical predictions for this model;
        they differ once sensor-position effects or boundary terms are involved).
    fin_buildup : bool
        Add the fin side-force build-up of Eq. 4 (for the paper's Fig. 6).
    pieces : sequence of Piece
        Further terms (e.g. the diagnosis loop's effects), applied after the built-in ones.
    fixed : iterable of str, optional
        Derivatives held fixed (default: the aircraft file's ``[estimation] fixed``).
    derivatives : dict, optional
        Derivative values (default: the aircraft file's).
    """

    def __init__(self, aircraft: Aircraft | str, case: str = "III", *, forms=None,
                 ay: str = "side_force", pieces: Sequence[Piece] = (),
                 fixed: Iterable[str] | None = None, derivatives: dict | None = None,
                 fin_buildup: bool = False):
        self.aircraft = load_aircraft(aircraft)
        if case not in CASES:
            raise ModelError(f"unknown case '{case}'; expected one of {', '.join(CASES)}")
        if ay not in AY_FORMS:
            raise ModelError(f"unknown ay form '{ay}'; expected one of {', '.join(AY_FORMS)}")
        self.case, self.ay = case, ay
        self.constants: LateralConstants = self.aircraft.constants()
        fixed = self.aircraft.fixed if fixed is None else tuple(fixed)
        base: list[Piece] = [LinearDerivatives.base(derivatives or dict(self.aircraft.derivatives),
                                                    fixed)]
        if case in ("I", "II") or fin_buildup:
            # every value at once: the forms computed from the geometry need the most
            needed = TAIL_KEYS if forms is not None else (
                UNSTEADY_KEYS + (FIN_BUILDUP_KEYS if fin_buildup else ()))
            self.aircraft.require(*needed, purpose=f"model case {case}"
                                  + (" with the fin build-up" if fin_buildup else ""))
            if forms is None:
                forms = unsteady_forms(self.aircraft, kind="fitted")
        ac = self.aircraft
        if case == "I":
            base.append(UnsteadyTerm("sidewash_lag", forms, ac.a_v, ac.a_t, case="I"))
        if case in ("I", "II"):
            base.append(UnsteadyTerm("aileron_vortex", forms, ac.a_v, ac.a_t, case=case))
        if fin_buildup:
            base.append(FinBuildup(forms, ac.a_v, ac.a_t, case))
        self.forms, self.fin_buildup = forms, fin_buildup
        self._n_base = len(base)
        self.pieces: tuple[Piece, ...] = tuple(base) + tuple(pieces)
        # the airplane file's [priors]: Gaussian priors and bounds of its derivatives
        params = [replace(p, **self.aircraft.priors.get(p.name, {}))
                  for piece in self.pieces for p in piece.parameters]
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
        self.M = np.array([[1, 0, 0, 0], [0, 1, -k.Ixz / k.Ix, 0],
                           [0, -k.Ixz / k.Iz, 1, 0], [0, 0, 0, 1]], dtype=float)
        self.F_kin = np.array([
            [0, math.sin(k.alpha0), -math.cos(k.alpha0), k.g * math.cos(k.theta0) / k.U],
            [0, 0, 0, 0], [0, 0, 0, 0], [0, 1, math.tan(k.theta0), 0]], dtype=float)
        self.Q = np.array([k.qbar * k.S / (k.mass * k.U), k.qbar * k.S * k.b / k.Ix,
                           k.qbar * k.S * k.b / k.Iz])
        self._grid_cache = BoundedCache()
        # fixed by the structure: which pieces act where (read on every evaluation)
        self._staged = {stage: [(piece, sl) for piece, sl in zip(self.pieces, self._slices)
                                if piece.stage == stage] for stage in ("aero", "system", "output")}

    # ----- new models (a model is never changed in place)
    @property
    def parameter_slices(self) -> tuple[slice, ...]:
        """Per piece, the slice of the full parameter vector holding its parameters."""
        return tuple(self._slices)

    @property
    def pieces_extra(self) -> tuple[Piece, ...]:
        """The pieces beyond the base model's (the loop's effects)."""
        return self.pieces[self._n_base:]

    def with_pieces(self, *pieces: Piece, replace: bool = False) -> "LateralModel":
        """A new model with further pieces appended (``replace``: instead of the extra
        pieces it has), keeping every parameter's value and free flag."""
        return self.at_condition(pieces=tuple(pieces) if replace
                                 else self.pieces_extra + tuple(pieces))

    def at_condition(self, aircraft: Aircraft | str | None = None, *,
                     pieces: Sequence[Piece] | None = None) -> "LateralModel":
        """The same model structure, parameter values, bounds and priors for another
        airplane or flight condition (and/or another set of extra pieces)."""
        values = {p.name: p for p in self.parameter_set.parameters}
        derivs = {n: values[n].value for n in DERIVATIVE_NAMES}
        fixed = [n for n in DERIVATIVE_NAMES if not values[n].free]
        model = LateralModel(self.aircraft if aircraft is None else aircraft, self.case,
                             forms=self.forms, ay=self.ay,
                             pieces=self.pieces_extra if pieces is None else pieces,
                             fixed=fixed, derivatives=derivs, fin_buildup=self.fin_buildup)
        keep = {n: {"value": p.value, "free": p.free, "lower": p.lower, "upper": p.upper,
                    "prior": p.prior} for n, p in values.items()
                if n in model.parameter_set.names}
        return model.with_parameters(**keep)

    def with_parameters(self, **changes) -> "LateralModel":
        """A new model whose parameters have new values and/or free flags.

        ``changes`` maps a name to a value, or to a dict with ``value``/``free``/bounds.
        """
        unknown = set(changes) - set(self.parameter_set.names)
        if unknown:
            raise ModelError(f"unknown parameter(s) {sorted(unknown)}; parameters are "
                             f"{', '.join(self.parameter_set.names)}")
        params = []
        for p in self.parameter_set.parameters:
            c = changes.get(p.name)
            if c is None:
                params.append(p)
            elif isinstance(c, dict):
                params.append(replace(p, **c))
            else:
                params.append(replace(p, value=float(c)))
        new = object.__new__(LateralModel)
        new.__dict__.update(self.__dict__)
        new.parameter_set = ParameterSet(tuple(params))
        return new

    # ----- parameters
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the free parameters, the order of ``theta``."""
        return self.parameter_set.free_names

    @property
    def theta0(self) -> np.ndarray:
        """The free parameters' values (truth for simulation, start for estimation)."""
        return self.parameter_set.theta0

    # ----- the forward evaluator
    def response(self, theta: np.ndarray, omega: np.ndarray, U: np.ndarray,
                 dx: np.ndarray | None = None, *, duration: float | None = None,
                 jacobian: bool = False):
        """Output spectra of a finite record: ``Y = (C + s Cd) X + Cd Dx + D U (+ signals)``.

        ``X = A^{-1} (B U - M Dx)`` with the boundary term ``Dx = x(T) e^{-jwT} - x(0)``.

        Parameters
        ----------
        theta : array, ``(n_free,)`` or ``(nb, n_free)``
        omega : array ``(nw,)``, rad/s
        U : array ``(nw, 2)``, input spectra [dr, da]
        dx : array ``(nw, 4)`` or ``(nb, nw, 4)``, optional boundary term
        duration : float, optional
            Record length T, s (needed by output signals such as bias and drift).
        jacobian : bool
            Also return the sensitivities.

        Returns
        -------
        Y : ``(nw, 5)`` or ``(nb, nw, 5)``
        dY : ``(..., nw, 5, n_free)`` (with ``jacobian``), dY/dtheta
        dY_ddx : ``(..., nw, 5, 4)`` (with ``jacobian`` and ``dx``; else None), dY/dDx
            (Y is linear in Dx)
        """
        out = self.response_and_disturbances(theta, omega, U, dx, duration=duration,
                                             jacobian=jacobian)
        return out[:3] if jacobian else out[0]

    def response_and_disturbances(self, theta: np.ndarray, omega: np.ndarray, U: np.ndarray,
                                  dx: np.ndarray | None = None, disturbances: Sequence[str] = (),
                                  *, duration: float | None = None, jacobian: bool = False):
        """``response`` and the transfer G from unmeasured disturbances to the outputs.

        ``disturbances`` name entries of :data:`bayeslat.names.DISTURBANCES`; G is
        ``(..., nw, 5, n_dist)`` (the outputs per unit disturbance spectrum) and, with
        ``jacobian``, dG ``(..., nw, 5, n_dist, n_free)``. One factorisation serves both.
        Returns ``(Y, dY, dY_ddx, G, dG)`` (the derivative entries None without
        ``jacobian``).
        """
        theta = np.asarray(theta, dtype=float)
        omega = np.asarray(omega, dtype=float)
        ws, full = self._workspace(theta, omega, jacobian, tuple(disturbances))
        if dx is not None:
            dx = np.broadcast_to(dx, (ws.nb, omega.size, 4))
        solver = Solver(ws)
        out = solver.outputs(U, dx, jacobian)
        Y, dY, dYx = out if jacobian else (out, None, None)
        columns = self.parameter_set.columns
        for piece, sl in self._staged["output"]:
            piece.add_output(Y, dY, full[:, sl], columns[sl], omega, duration)
        G = dG = None
        if disturbances:
            nd = len(disturbances)
            parts = []
            for k in range(nd):
                # a unit spectrum of disturbance k alone, as numbers the solver skips
                unit = [0.0] * (2 + nd)
                unit[2 + k] = 1.0
                parts.append(solver.outputs(unit, None, jacobian))
            if jacobian:
                G = np.stack([p[0] for p in parts], axis=-1)
                dG = np.stack([p[1] for p in parts], axis=-2)
            else:                   # one channel: a view of the solver's rows, no copy
                G = parts[0][..., None] if nd == 1 else np.stack(parts, axis=-1)
        result = (Y, dY, dYx, G, dG)
        if theta.ndim == 1:
            result = tuple(None if r is None else r[0] for r in result)
        return result

    def predict(self, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Frequency response H(j omega) from inputs [dr, da] to outputs z: ``response``
        with U the identity. Returns ``(nw, 5, 2)`` or ``(nb, nw, 5, 2)`` complex."""
        omega = np.asarray(omega, dtype=float)
        eye = np.eye(2)
        return np.stack([self.response(theta, omega, np.broadcast_to(eye[j], (omega.size, 2)))
                         for j in range(2)], axis=-1)

    def matrices(self, theta: np.ndarray, omega: np.ndarray) -> StateSpace:
        """The dense state-space matrices at theta (inspection and independent checks;
        ``response`` never forms them unless a system piece needs them)."""
        ws, _ = self._workspace(np.asarray(theta, float), np.asarray(omega, float), False)
        ws.dense_state().dense_outputs()
        return StateSpace(ws.A, ws.B, ws.C, ws.Cd, ws.D, self.M)

    def state_equation(self, theta: np.ndarray, omega: np.ndarray) -> StateEquation:
        """The coefficient form of the state equations at one theta (see StateEquation)."""
        ws, _ = self._workspace(np.asarray(theta, float), np.asarray(omega, float), True)
        return StateEquation(self.M, self.F_kin, self.Q, ws.Cx[0], ws.Cu[0],
                             ws.dCx[0], ws.dCu[0])

    def eigenvalues(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Eigenvalues of the quasi-steady state matrix (unsteady terms at omega = 0)."""
        theta = self.theta0 if theta is None else theta
        ws, _ = self._workspace(np.asarray(theta, float), np.zeros(1), False)
        F = -ws.dense_state().A[0, 0]  # A(0) = -F for s = 0
        return np.linalg.eigvals(np.linalg.solve(self.M, F))

    # ----- evaluation
    def _workspace(self, theta: np.ndarray, omega: np.ndarray, jacobian: bool,
                   disturbances: tuple[str, ...] = ()):
        """Evaluate the aero and system pieces: A, B, C, Cd, D (and tangents).

        Disturbances become further input columns after [dr, da]: a gust in beta, p or r
        is that state's aerodynamic column of Cx (it changes the air-relative motion);
        process noise on the p or r equation a unit angular acceleration.
        """
        if omega.ndim != 1:
            raise ModelError("omega must be a one-dimensional array of frequencies in rad/s")
        unknown = [d for d in disturbances if d not in DISTURBANCES] if disturbances else ()
        if unknown:
            raise ModelError(f"unknown disturbance(s) {unknown}; expected some of "
                             f"{', '.join(DISTURBANCES)}")
        full = self.parameter_set.full(theta)
        columns = self.parameter_set.columns
        ws = Workspace(omega, full.shape[0], int(self.parameter_set.free_mask.sum()), jacobian,
                       n_inputs=2 + len(disturbances))
        for piece, sl in self._staged["aero"]:
            piece.apply(ws, full[:, sl], columns[sl], self)
        for k, name in enumerate(disturbances):
            col = 2 + k
            state, kind = name.split("_")
            row_or_col = ("beta", "p", "r").index(state)
            if kind == "gust":
                ws.cu_parts.copy_column(col, ws.cx_parts, row_or_col)
                ws.state_columns[col] = row_or_col
                if jacobian:
                    entries_first(ws.dCu)[:, col] = entries_first(ws.dCx)[:, row_or_col]
            else:
                ws.cu_parts.walker[row_or_col, col] = 1.0 / self.Q[row_or_col]
        self._rigid_body(ws, disturbances)
        if self._staged["system"]:
            # system pieces change A, B, C, Cd, D entry by entry
            ws.dense_state().dense_outputs()
        for piece, sl in self._staged["system"]:
            piece.apply(ws, full[:, sl], columns[sl], self)
        return ws, full

    def _rigid(self, omega: np.ndarray) -> RigidBody:
        """The rigid-body parts fixed by the airplane and the grid (cached per grid)."""
        return self._grid_cache.get_or_compute(
            grid_key(omega), lambda: RigidBody.on_grid(self.Q, self.M, self.F_kin, omega))

    def _rigid_body(self, ws: Workspace, disturbances: tuple[str, ...] = ()) -> None:
        """The rigid-body parts and the output equation's known form (see OutputRows)."""
        k = self.constants
        ws.rigid = self._rigid(ws.omega)
        nu = ws.n_inputs
        jac = ws.jacobian
        d = [[0.0] * nu for _ in range(5)]
        dd = [[0.0] * nu for _ in range(5)] if jac else None
        if "beta_gust" in disturbances:
            d[0][2 + disturbances.index("beta_gust")] = 1.0     # the vane reads beta + beta_g
        if self.ay == "side_force":
            # ay = qS CY/(m g): the gain times the CY row of the coefficients
            if jac:
                dd[4] = list(entries_first(ws.dCu)[0])
            ws.rows = OutputRows(
                c=tuple(ws.cx_parts.entry(0, j) for j in range(4)),
                cd=(0.0, 0.0, 0.0, 0.0), d=d,
                dc=tuple(entries_first(ws.dCx)[0]) if jac else None, dd=dd,
                gain=k.qbar * k.S / (k.mass * k.g), d_inputs_row=0)
        else:
            ws.rows = OutputRows(
                c=(0.0, -k.U / k.g * math.sin(k.alpha0), k.U / k.g * math.cos(k.alpha0),
                   -math.cos(k.theta0)),
                cd=(k.U / k.g, 0.0, 0.0, 0.0), d=d, dd=dd)
