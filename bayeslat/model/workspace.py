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

:func:`output_spectra` turns a workspace into the output spectra of a finite record,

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
    """The ay row of the rigid-body output equation before any system piece.

    ``c`` (4 entries, arrays ``(nb, nw)`` or numbers), ``cd`` (4 numbers), ``d`` (2 arrays
    or None); tangents ``dc``, ``dd`` (arrays ``(nb, npar, nw)``, or None).
    """

    c: tuple
    cd: tuple
    d: tuple | None
    dc: tuple | None = None
    dd: tuple | None = None


class Workspace:
    """Arrays one model evaluation builds, with their tangents (see the module docstring)."""

    def __init__(self, omega: np.ndarray, nb: int, npar: int, jacobian: bool):
        self.omega, self.s, self.nb, self.npar = omega, 1j * omega, nb, npar
        nw = omega.size
        self.Cx = component_major((3, 4), (nb, nw))
        self.Cu = component_major((3, 2), (nb, nw))
        self.dCx = component_major((3, 4), (nb, npar, nw)) if jacobian else None
        self.dCu = component_major((3, 2), (nb, npar, nw)) if jacobian else None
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
        r = self.rows
        for name, cols, row, tangent in (("C", 4, r.c, False), ("Cd", 4, r.cd, False),
                                         ("D", 2, r.d, False), ("dC", 4, r.dc, True),
                                         ("dCd", 4, None, True), ("dD", 2, r.dd, True)):
            if tangent and not self.jacobian:
                continue
            buf = np.zeros((5, cols) + (tlead if tangent else lead), complex)
            if name == "C":
                for i in range(4):
                    buf[i, i] = 1.0
            for j, entry in enumerate(row or ()):
                buf[4, j] = entry
            setattr(self, name, entries_last(buf))
        return self

    def output_entries(self):
        """C, Cd, D as nested lists of entries ``[row][col]``, and their tangents.

        Entries are numbers (0 and 1 where the form is known) or arrays ``(nb, nw)``;
        tangent entries arrays ``(npar, nb, nw)`` (None without a Jacobian).
        """
        if self.C is None:
            r = self.rows
            C = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)] + [list(r.c)]
            Cd = [[0.0] * 4 for _ in range(4)] + [list(r.cd)]
            D = [[0.0] * 2 for _ in range(4)] + [list(r.d) if r.d is not None else [0.0, 0.0]]
            tangents = None
            if self.jacobian:
                dc = [e.swapaxes(0, 1) for e in r.dc] if r.dc is not None else [0.0] * 4
                dd = [e.swapaxes(0, 1) for e in r.dd] if r.dd is not None else [0.0] * 2
                tangents = ([[0.0] * 4 for _ in range(4)] + [dc],
                            [[0.0] * 4 for _ in range(5)],
                            [[0.0] * 2 for _ in range(4)] + [dd])
            return (C, Cd, D), tangents

        def table(arr, cols, tangent=False):
            return [[arr[..., i, j].swapaxes(0, 1) if tangent else arr[..., i, j]
                     for j in range(cols)] for i in range(5)]

        values = (table(self.C, 4), table(self.Cd, 4), table(self.D, 2))
        tangents = ((table(self.dC, 4, True), table(self.dCd, 4, True),
                     table(self.dD, 2, True)) if self.jacobian else None)
        return values, tangents


def _is_zero(entry) -> bool:
    return isinstance(entry, float) and entry == 0


def output_spectra(ws: Workspace, M: np.ndarray, U: np.ndarray, dx: np.ndarray | None,
                   jacobian: bool = False):
    """Y (and its sensitivities) of the workspace's model for input spectra ``U``.

    ``U`` is ``(nw, n_inputs)``; ``dx`` the boundary term ``(nb, nw, 4)`` or None.
    Returns ``Y`` ``(nb, nw, 5)``; with ``jacobian`` also ``dY`` ``(nb, nw, 5, npar)`` and
    the boundary transfer ``dY/dDx`` ``(nb, nw, 5, 4)``. Entry by entry over (batch,
    frequency) blocks: one LU factorisation serves every right-hand side.
    """
    U = np.asarray(U)
    nu = U.shape[-1]
    u = [U[..., j] for j in range(nu)]
    rhs = [combine([ws.B[..., i, j] for j in range(nu)], u) for i in range(4)]
    dxl = None
    if dx is not None:
        dxl = [dx[..., j] for j in range(4)]
        rhs = [rhs[i] - combine([float(m) for m in M[i]], dxl) for i in range(4)]
    lu = BatchLU(ws.A)
    X = lu.solve_rows(rhs)
    (C, Cd, D), tangents = ws.output_entries()
    has_cd = any(not _is_zero(e) for row in Cd for e in row)
    s = ws.s
    xd = None
    if has_cd:
        xd = [s * X[j] if dxl is None else s * X[j] + dxl[j] for j in range(4)]
    shape = (ws.nb, ws.omega.size)
    Y = np.empty(shape + (5,), complex)
    for i in range(5):
        Y[..., i] = _output_row(C[i], Cd[i] if has_cd else None, D[i], X, xd, u)
    if not jacobian:
        return Y
    dC, dCd, dD = tangents
    sens = [combine([ws.dB[..., i, j].swapaxes(0, 1) for j in range(nu)], u)
            - combine([ws.dA[..., i, j].swapaxes(0, 1) for j in range(4)], X)
            for i in range(4)]                                        # 4 x (npar, nb, nw)
    dX = lu.solve_rows(sens)
    dxd = [s * dX[j] for j in range(4)] if has_cd else None
    xd_all = xd if xd is not None else [s * X[j] if dxl is None else s * X[j] + dxl[j]
                                        for j in range(4)]
    dY = np.empty((ws.npar,) + shape + (5,), complex)
    for i in range(5):
        row = _output_row(C[i], Cd[i] if has_cd else None, None, dX, dxd, None)
        row = row + combine(dC[i], X) + combine(dD[i], u)
        if any(not _is_zero(e) for e in dCd[i]):
            row = row + combine(dCd[i], xd_all)
        dY[..., i] = row
    # boundary transfer: unit Dx_k, k on the leading axis
    unit = [np.eye(4)[:, j].astype(complex)[:, None, None] for j in range(4)]
    dXx = lu.solve_rows([-combine([float(m) for m in M[i]], unit) for i in range(4)])
    dxxd = [s * dXx[j] + unit[j] for j in range(4)] if has_cd else None
    dYx = np.empty((4,) + shape + (5,), complex)
    for i in range(5):
        dYx[..., i] = _output_row(C[i], Cd[i] if has_cd else None, None, dXx, dxxd, None)
    return Y, np.moveaxis(dY, 0, -1), np.moveaxis(dYx, 0, -1)


def _output_row(c, cd, d, X, xd, u):
    """One output: c . X + cd . xd + d . u (any of cd, d may be None)."""
    total = combine(c, X)
    if cd is not None:
        total = total + combine(cd, xd)
    if d is not None:
        total = total + combine(d, u)
    return total
