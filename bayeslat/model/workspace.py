"""The arrays of one model evaluation and the output spectra computed from them.

A :class:`Workspace` holds, for a batch of ``nb`` parameter vectors on ``nw``
frequencies, the coefficient matrices the aerodynamic pieces fill, the state-space
matrices of the rigid-body equations ``A(omega) x = B u`` and the output equation
``z = C x + Cd x' + D u``, with their tangents (d/d free parameter) when a Jacobian is
wanted. Shapes: values ``(nb, nw, rows, cols)``, tangents ``(nb, npar, nw, rows, cols)``,
stored component-major (see :mod:`bayeslat.model.linalg`).

The output matrices have a known form until a system piece changes them: rows 0-3 of C
the identity (beta, p, r, phi measured), and the ay row (:class:`OutputRows`). They are
built as dense arrays only when a piece asks for them (:meth:`Workspace.dense_outputs`).

:class:`Solver` turns a workspace into the output spectra of a finite record,

    Y = (C + s Cd) X + Cd Dx + D U,   X = A^{-1} (B U - M Dx),

with ``Dx = x(T) e^{-j omega T} - x(0)`` the boundary term of a record that does not start
and end at trim (from int_0^T x' e^{-j w t} dt = j w X + x(T) e^{-j w T} - x(0)), and, on
request, the exact sensitivities dX = A^{-1} (dB U - dA X) from the same factorisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeslat.model.linalg import BatchLU, combine, component_major, entries_last


@dataclass
class OutputRows:
    """The output equation's known form before any system piece.

    ``c``, ``cd``: the ay row of C and Cd (4 entries, arrays ``(nb, nw)`` or numbers);
    ``d``: all five rows of D (``n_inputs`` entries each, numbers or arrays); tangents
    ``dc`` (4 arrays ``(nb, npar, nw)``, or None) and ``dd`` (rows like ``d``, or None).
    """

    c: tuple
    cd: tuple
    d: list
    dc: tuple | None = None
    dd: list | None = None


class Workspace:
    """Arrays one model evaluation builds, with their tangents (see the module docstring).

    ``n_inputs`` counts the control inputs and any disturbance inputs after them.
    """

    def __init__(self, omega: np.ndarray, nb: int, npar: int, jacobian: bool,
                 n_inputs: int = 2):
        self.omega, self.s, self.nb, self.npar = omega, 1j * omega, nb, npar
        self.n_inputs = n_inputs
        nw = omega.size
        self.Cx = component_major((3, 4), (nb, nw))
        self.Cu = component_major((3, n_inputs), (nb, nw))
        self.dCx = component_major((3, 4), (nb, npar, nw)) if jacobian else None
        self.dCu = component_major((3, n_inputs), (nb, npar, nw)) if jacobian else None
        self.A = self.B = self.dA = self.dB = None
        self.rows: OutputRows | None = None
        self.C = self.Cd = self.D = None
        self.dC = self.dCd = self.dD = None

    @property
    def jacobian(self) -> bool:
        return self.dCx is not None

    def dense_outputs(self) -> "Workspace":
        """Build C, Cd, D (and tangents) as arrays, for a system piece to change them."""
        if self.C is not None:
            return self
        lead, tlead = (self.nb, self.omega.size), (self.nb, self.npar, self.omega.size)
        r, nu = self.rows, self.n_inputs
        for name, cols, table, tangent in (
                ("C", 4, _c_table(r.c), False), ("Cd", 4, _row4(r.cd), False),
                ("D", nu, r.d, False), ("dC", 4, _row4(r.dc or [0.0] * 4), True),
                ("dCd", 4, _row4([0.0] * 4), True), ("dD", nu, r.dd, True)):
            if tangent and not self.jacobian:
                continue
            buf = np.zeros((5, cols) + (tlead if tangent else lead), complex)
            for i, row in enumerate(table or ()):
                for j, entry in enumerate(row):
                    if not _is_zero(entry):
                        buf[i, j] = entry
            setattr(self, name, entries_last(buf))
        return self

    def output_entries(self):
        """C, Cd, D as nested lists of entries ``[row][col]``, and their tangents.

        Entries are numbers (0 and 1 where the form is known) or arrays ``(nb, nw)``;
        tangent entries arrays ``(npar, nb, nw)`` (None without a Jacobian).
        """
        if self.C is None:
            r = self.rows
            values = (_c_table(r.c), _row4(r.cd), r.d)
            tangents = None
            if self.jacobian:
                swap = _swapped
                tangents = (_row4([swap(e) for e in r.dc] if r.dc is not None else [0.0] * 4),
                            _row4([0.0] * 4),
                            [[swap(e) for e in row] for row in r.dd])
            return values, tangents

        def table(arr, cols, tangent=False):
            return [[arr[..., i, j].swapaxes(0, 1) if tangent else arr[..., i, j]
                     for j in range(cols)] for i in range(5)]

        nu = self.n_inputs
        values = (table(self.C, 4), table(self.Cd, 4), table(self.D, nu))
        tangents = ((table(self.dC, 4, True), table(self.dCd, 4, True),
                     table(self.dD, nu, True)) if self.jacobian else None)
        return values, tangents


def _swapped(entry):
    return entry if isinstance(entry, float) else entry.swapaxes(0, 1)


def _c_table(row4) -> list:
    """C: the identity on the states, then the ay row."""
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)] + [list(row4)]


def _row4(row4) -> list:
    """A 5 x 4 table that is zero but for its ay row."""
    return [[0.0] * 4 for _ in range(4)] + [list(row4)]


def _is_zero(entry) -> bool:
    return isinstance(entry, float) and entry == 0


class Solver:
    """One LU factorisation of a workspace's A serving every right-hand side.

    :meth:`outputs` gives, for input spectra ``U`` ``(nw, n)`` (zero-padded to the
    workspace's inputs) and a boundary term ``dx`` ``(nb, nw, 4)`` or None,
    ``Y = (C + s Cd) X + Cd Dx + D U`` ``(nb, nw, 5)``; with ``jacobian`` also ``dY``
    ``(nb, nw, 5, npar)`` and the boundary transfer ``dY/dDx`` ``(nb, nw, 5, 4)`` (None
    without a boundary term).
    Entry by entry over (batch, frequency) blocks.
    """

    def __init__(self, ws: Workspace, M: np.ndarray):
        self.ws, self.M = ws, [[float(m) for m in row] for row in M]
        self.lu = BatchLU(ws.A)
        self.entries, self.tangents = ws.output_entries()
        self.has_cd = any(not _is_zero(e) for row in self.entries[1] for e in row)
        # rows that are a state itself (the known form: identity row of C, nothing in Cd
        # or D): their output is X_i, with no combination to form
        C, Cd, D = self.entries
        self.plain = tuple(
            ws.C is None and all(_is_zero(e) for e in Cd[i]) and all(_is_zero(e) for e in D[i])
            for i in range(5))

    def outputs(self, U: np.ndarray, dx: np.ndarray | None = None, jacobian: bool = False):
        ws, lu, M = self.ws, self.lu, self.M
        (C, Cd, D), has_cd = self.entries, self.has_cd
        U = np.asarray(U)
        nu = U.shape[-1]
        u = [U[..., j] for j in range(nu)]
        rhs = [combine([ws.B[..., i, j] for j in range(nu)], u) for i in range(4)]
        dxl = None
        if dx is not None:
            dxl = [dx[..., j] for j in range(4)]
            rhs = [rhs[i] - combine(M[i], dxl) for i in range(4)]
        X = lu.solve_rows(rhs)
        s = ws.s
        xd = None
        if has_cd:
            xd = [s * X[j] if dxl is None else s * X[j] + dxl[j] for j in range(4)]
        shape = (ws.nb, ws.omega.size)
        Y = np.empty(shape + (5,), complex)
        for i in range(5):
            Y[..., i] = X[i] if self.plain[i] else _output_row(
                C[i], Cd[i] if has_cd else None, D[i][:nu], X, xd, u)
        if not jacobian:
            return Y
        dC, dCd, dD = self.tangents
        sens = [combine([ws.dB[..., i, j].swapaxes(0, 1) for j in range(nu)], u)
                - combine([ws.dA[..., i, j].swapaxes(0, 1) for j in range(4)], X)
                for i in range(4)]                                    # 4 x (npar, nb, nw)
        dX = lu.solve_rows(sens)
        dxd = [s * dX[j] for j in range(4)] if has_cd else None
        xd_all = xd if xd is not None else [s * X[j] if dxl is None else s * X[j] + dxl[j]
                                            for j in range(4)]
        dY = np.empty(shape + (5, ws.npar), complex)
        for i in range(5):
            row = _output_row(C[i], Cd[i] if has_cd else None, None, dX, dxd, None)
            row = _plus(_plus(row, combine(dC[i], X)), combine(dD[i][:nu], u))
            if any(not _is_zero(e) for e in dCd[i]):
                row = _plus(row, combine(dCd[i], xd_all))
            dY[..., i, :] = np.broadcast_to(row, (ws.npar,) + shape).transpose(1, 2, 0)
        if dx is None:
            return Y, dY, None
        # boundary transfer: unit Dx_k, k on the leading axis
        unit = [np.eye(4)[:, j].astype(complex)[:, None, None] for j in range(4)]
        dXx = lu.solve_rows([-combine(M[i], unit) for i in range(4)])
        dxxd = [s * dXx[j] + unit[j] for j in range(4)] if has_cd else None
        dYx = np.empty(shape + (5, 4), complex)
        for i in range(5):
            row = _output_row(C[i], Cd[i] if has_cd else None, None, dXx, dxxd, None)
            dYx[..., i, :] = np.broadcast_to(row, (4,) + shape).transpose(1, 2, 0)
        return Y, dY, dYx


def _output_row(c, cd, d, X, xd, u):
    """One output: c . X + cd . xd + d . u (any of cd, d may be None)."""
    total = combine(c, X)
    if cd is not None:
        total = _plus(total, combine(cd, xd))
    if d is not None:
        total = _plus(total, combine(d, u))
    return total


def _plus(a, b):
    """a + b where either may be the number 0 (an all-zero row of the known form)."""
    if _is_zero(b):
        return a
    if _is_zero(a):
        return b
    return a + b
