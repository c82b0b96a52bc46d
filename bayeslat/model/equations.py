"""The state equations of one evaluation in the form the solver factorises.

``A(omega) x = B u - M Dx``: in the rows beta, p, r ``A = s M - F_kin - Q Cx`` and
``B = Q Cu``; the roll-angle row is the kinematics phi' = p + tan(theta0) r, i.e.
``s phi - p - tan(theta0) r = -Dx_phi`` (no aerodynamic term, no input). The equations are
held in one of two forms:

- the coefficient form, used when no system piece has asked for the dense matrices: the
  rows beta, p, r divided by -Q_i, ``(Cx - (s M - F_kin)/Q) x = (M Dx)/Q - Cu u``, built
  straight from the coefficients (no A or B is formed); its roll-angle row is the
  kinematic row by construction;
- the dense form: A and B (and their tangents) as the system pieces left them; the
  roll-angle row is compared with the kinematic row, entry by entry, before it is used.

Where the roll-angle row is the kinematic row and no frequency is zero, phi is eliminated
through it (:class:`~bayeslat.model.linalg.ReducedLU`: phi = (rhs_phi + p + tan(theta0) r)
/ (j omega), then a 3 x 3 factorisation in beta, p, r); otherwise the 4 x 4 factorisation.
Right-hand sides (inputs, boundary terms, sensitivities) are formed in the row scaling of
the factorised matrix, so every solution is that of the unscaled equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeslat.model.linalg import BatchLU, ReducedLU, combine, entries_first, is_zero


@dataclass(frozen=True)
class RigidBody:
    """The parts of the rigid-body equations fixed by the airplane and the grid.

    ``Q`` (3,) the dynamic-pressure factors, ``M`` (4, 4) the inertia coupling (also as
    ``M_rows``, nested floats), ``F_kin`` the kinematics, ``A0 = s M - F_kin``
    component-major (4, 4, nw); for the coefficient form ``G = A0[:3] / Q`` (3, 4, nw);
    ``s_inverse = 1/(j omega)``; ``reducible``: whether phi can be eliminated through the
    roll-angle row (M's roll-angle row is the unit row, so that row of A0 is ``-F_kin``
    but for s in its own column, and no frequency is 0).
    """

    Q: np.ndarray
    M: np.ndarray
    F_kin: np.ndarray
    A0: np.ndarray
    G: np.ndarray
    s_inverse: np.ndarray | None
    M_rows: tuple
    reducible: bool

    @classmethod
    def on_grid(cls, Q: np.ndarray, M: np.ndarray, F_kin: np.ndarray,
                omega: np.ndarray) -> "RigidBody":
        s = 1j * omega
        A0 = np.ascontiguousarray(np.moveaxis(s[:, None, None] * M - F_kin, 0, -1))
        G = np.ascontiguousarray(A0[:3] / Q[:, None, None])
        s_inverse = 1.0 / s if np.all(omega != 0) else None
        unit = np.array([0.0, 0.0, 0.0, 1.0])
        return cls(Q, M, F_kin, A0, G, s_inverse,
                   M_rows=tuple(tuple(float(m) for m in row) for row in M),
                   reducible=s_inverse is not None and np.array_equal(M[3], unit))

    @property
    def kinematic_row(self) -> tuple[float, float, float]:
        """The roll-angle row's coefficients of beta, p, r: ``-F_kin[3, :3]``."""
        return tuple(float(-f) for f in self.F_kin[3, :3])


def state_equations(ws) -> "CoefficientEquations | DenseEquations":
    """The workspace's state equations: the dense form if A was built, else the
    coefficient form (see the module docstring)."""
    return CoefficientEquations(ws) if ws.A is None else DenseEquations(ws)


def _boundary_rows(M, dxl) -> list:
    """(M Dx)_i for the four rows (numbers 0 without a boundary term)."""
    return [0.0] * 4 if dxl is None else [combine(M[i], dxl) for i in range(4)]


class CoefficientEquations:
    """The coefficient form: rows beta, p, r divided by -Q_i (see the module docstring)."""

    def __init__(self, ws):
        self.ws, rb = ws, ws.rigid
        self.M = rb.M_rows
        cx = ws.cx_parts
        lead = cx.block(slice(0, 3), less=rb.G[:, :3])
        if not cx.column_is_zero(3):
            phi_column = [cx.entry(i, 3) - rb.G[i, 3] for i in range(3)]
        else:
            # G[i, 3] = (s M[i, 3] - F_kin[i, 3]) / Q_i: a number where M[i, 3] = 0
            phi_column = [float(rb.F_kin[i, 3] / rb.Q[i]) if rb.M[i, 3] == 0 else -rb.G[i, 3]
                          for i in range(3)]
        if rb.reducible:
            self.lu = ReducedLU(lead, phi_column, rb.kinematic_row, rb.s_inverse)
        else:
            full = np.empty((4, 4) + lead.shape[2:], complex)
            full[:3, :3] = lead
            for i in range(3):
                full[i, 3] = phi_column[i]
            full[3] = rb.A0[3, :, None, :]
            self.lu = BatchLU.in_place(full)

    def input_terms(self, u: list) -> np.ndarray | None:
        """``Cu u`` in the rows beta, p, r, ``(3, nb, nw)``; None without inputs."""
        if all(is_zero(uj) for uj in u):
            return None
        ws = self.ws
        return ws.cu_parts.times_inputs(u, np.empty((3, ws.nb, ws.omega.size), complex))

    def rhs(self, out: np.ndarray, inputs: np.ndarray | None, dxl) -> np.ndarray:
        """``(M Dx)_i / Q_i - inputs_i`` in rows beta, p, r and ``-Dx_phi``, into ``out``
        (4, ...); returns ``out``."""
        Q = self.ws.rigid.Q
        mdx = _boundary_rows(self.M, dxl)
        for i in range(3):
            if is_zero(mdx[i]):
                if inputs is None:
                    out[i] = 0
                else:
                    np.negative(inputs[i], out=out[i])
            elif inputs is None:
                out[i] = mdx[i] * (1.0 / Q[i])
            else:
                np.subtract(mdx[i] * (1.0 / Q[i]), inputs[i], out=out[i])
        out[3] = -mdx[3]
        return out

    def state_column(self, out: np.ndarray, j: int) -> np.ndarray:
        """A0's column j in this form's rows, ``-G[:, j]`` and ``A0[3, j]``, into ``out``
        (4, ...); returns ``out``."""
        rb = self.ws.rigid
        for i in range(3):
            out[i] = -rb.G[i, j]
        out[3] = rb.A0[3, j]
        return out

    def sensitivity(self, u: list, X) -> np.ndarray:
        """``-(dCu u + dCx X)`` in rows beta, p, r and 0 for phi: (4, npar, nb, nw)."""
        ws = self.ws
        return _tangent_rhs(ws, entries_first(ws.dCu), entries_first(ws.dCx), u, X, 3, -1.0)


class DenseEquations:
    """The dense form: A x = B u - M Dx as built and changed by the system pieces."""

    def __init__(self, ws):
        self.ws, rb = ws, ws.rigid
        self.M = rb.M_rows
        A = entries_first(ws.A)
        kinematic = rb.reducible and np.array_equal(
            A[3], np.broadcast_to(rb.A0[3, :, None, :], A[3].shape))
        if kinematic:
            phi_column = [A[i, 3] if A[i, 3].any() else 0.0 for i in range(3)]
            self.lu = ReducedLU(A[:3, :3].copy(), phi_column, rb.kinematic_row, rb.s_inverse)
        else:
            self.lu = BatchLU(ws.A)

    def input_terms(self, u: list) -> np.ndarray | None:
        """``B u``, ``(4, nb, nw)``; None without inputs."""
        if all(is_zero(uj) for uj in u):
            return None
        ws, B = self.ws, entries_first(self.ws.B)
        out = np.empty((4, ws.nb, ws.omega.size), complex)
        for i in range(4):
            combine([B[i, j] for j in range(len(u))], u, out=out[i])
        return out

    def rhs(self, out: np.ndarray, inputs: np.ndarray | None, dxl) -> np.ndarray:
        """``inputs - M Dx`` into ``out`` (4, ...); returns ``out``."""
        out[...] = 0 if inputs is None else inputs
        for i, m in enumerate(_boundary_rows(self.M, dxl)):
            if not is_zero(m):
                out[i] -= m
        return out

    def sensitivity(self, u: list, X) -> np.ndarray:
        """``dB u - dA X``: (4, npar, nb, nw)."""
        ws = self.ws
        return _tangent_rhs(ws, entries_first(ws.dB), entries_first(ws.dA), u, X, 4, 1.0)


def _tangent_rhs(ws, d_inputs, d_states, u: list, X, rows: int, input_sign: float):
    """``input_sign * d_inputs u - d_states X`` in the first ``rows`` rows and 0 in the
    rest, (4, npar, nb, nw): the right-hand side of the sensitivity equations from the
    parameter tangents (entries first) of an input and a state matrix."""
    out = np.zeros((4, ws.npar, ws.nb, ws.omega.size), complex)
    for i in range(rows):
        by_inputs = combine([d_inputs[i, j].swapaxes(0, 1) for j in range(len(u))], u)
        by_states = combine([d_states[i, j].swapaxes(0, 1) for j in range(4)], X)
        out[i] = input_sign * by_inputs - by_states
    return out
