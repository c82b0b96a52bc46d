"""The arrays of one model evaluation and the output spectra computed from them.

A :class:`Workspace` holds, for a batch of ``nb`` parameter vectors on ``nw``
frequencies, the coefficient matrices the aerodynamic pieces fill (as
:class:`CoefficientParts`: per walker, per frequency, and over both only where a term
needs it), the rigid-body parts
that turn them into the state equations ``A(omega) x = B u - M Dx``
(:mod:`bayeslat.model.equations`) and the output equation ``z = C x + Cd x' + D u``, with
their tangents (d/d free parameter) when a Jacobian is wanted. Shapes: values
``(nb, nw, rows, cols)``, tangents ``(nb, npar, nw, rows, cols)``, stored component-major
(see :mod:`bayeslat.model.linalg`).

The dense A and B are built only when something asks for them (:meth:`Workspace.
dense_state`: a system piece, an inspection); the solver otherwise works from the
coefficients. The output matrices have a known form until a system piece changes them:
rows 0-3 of C the identity (beta, p, r, phi measured), and the ay row
(:class:`OutputRows`); they are built as dense arrays only when a piece asks for them
(:meth:`Workspace.dense_outputs`).

:class:`Solver` turns a workspace into the output spectra of a finite record,

    Y = (C + s Cd) X + Cd Dx + D U,   X = A^{-1} (B U - M Dx),

with ``Dx = x(T) e^{-j omega T} - x(0)`` the boundary term of a record that does not start
and end at trim (from int_0^T x' e^{-j w t} dt = j w X + x(T) e^{-j w T} - x(0)), and, on
request, the exact sensitivities dX = A^{-1} (dB U - dA X) from the same factorisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeslat.model.equations import RigidBody, state_equations
from bayeslat.model.linalg import combine, component_major, entries_first, entries_last, is_zero


@dataclass
class OutputRows:
    """The output equation's known form before any system piece.

    ``c``, ``cd``: the ay row of C and Cd (4 entries, arrays ``(nb, nw)`` or numbers);
    ``d``: all five rows of D (``n_inputs`` entries each, numbers or arrays; the ay row
    is row ``d_inputs_row`` of Cu instead where that is set); tangents
    ``dc`` (4 arrays ``(nb, npar, nw)``, or None) and ``dd`` (rows like ``d``, or None).
    ``gain`` multiplies the whole ay row (C, Cd, D and their tangents): the entries are
    kept without it so that coefficient arrays serve as they are. ``d_inputs_row``: where
    the ay row of D is that row of Cu (the side-force form), the solver takes its D u from
    the input terms the state equations form anyway (and dense D from the parts).
    """

    c: tuple
    cd: tuple
    d: list
    dc: tuple | None = None
    dd: list | None = None
    gain: float = 1.0
    d_inputs_row: int | None = None


class CoefficientParts:
    """A coefficient table (rows CY, Cl, Cn x ``cols``) over ``nb`` walkers and ``nw``
    frequencies, held as the sum of the parts the pieces add to.

    ``walker`` ``(3, cols, nb)`` is the same at every frequency (the derivatives),
    ``grid`` ``(3, cols, nw)`` the same for every walker (the base model's unsteady
    kernels), and ``full`` ``(3, cols, nb, nw)`` exists only once a piece asks for it
    (:meth:`full_part`: a free scale times a kernel). Most entries are then never formed
    over walkers x frequencies: :meth:`entry` gives one in its cheapest broadcastable
    form, :meth:`block` a block of the sum, :meth:`array` the whole sum. The pieces add
    first; what is read (entries, the sum) is formed once, after them.
    """

    def __init__(self, cols: int, nb: int, nw: int):
        self.walker = np.zeros((3, cols, nb), complex)
        self.grid = np.zeros((3, cols, nw), complex)
        self.full: np.ndarray | None = None
        self._sum: np.ndarray | None = None
        self._nonzero: tuple[np.ndarray, np.ndarray] | None = None
        self._entries: dict[tuple[int, int], object] = {}

    def full_part(self) -> np.ndarray:
        """The part over walkers x frequencies (zeros when first asked for)."""
        if self.full is None:
            self.full = np.zeros(self.walker.shape + self.grid.shape[-1:], complex)
        return self.full

    def add_kernel(self, col: int, kernel: np.ndarray, scale: np.ndarray | None = None):
        """Add ``kernel`` ``(3, nw)`` (per frequency) to column ``col``: to the grid part,
        or, times a ``scale`` per walker ``(nb,)``, to the full part."""
        if scale is None:
            self.grid[:, col] += kernel
        else:
            self.full_part()[:, col] += scale[None, :, None] * kernel[:, None, :]

    def _holds(self) -> tuple[np.ndarray, np.ndarray]:
        """Which entries the walker and grid parts hold, (3, cols) each (read once)."""
        if self._nonzero is None:
            self._nonzero = (self.walker.any(axis=-1), self.grid.any(axis=-1))
        return self._nonzero

    def entry(self, i: int, j: int):
        """Entry (i, j): the number 0 where no part holds it, else an array broadcasting
        to ``(nb, nw)``: ``(nb, 1)`` if it depends on the walker only, ``(nw,)`` if on the
        frequency only (formed once, read-only)."""
        if (i, j) not in self._entries:
            self._entries[i, j] = self._entry(i, j)
        return self._entries[i, j]

    def _entry(self, i: int, j: int):
        walker, grid = self._holds()
        total = 0.0
        if walker[i, j]:
            total = self.walker[i, j][:, None]
        if grid[i, j]:
            total = self.grid[i, j] if is_zero(total) else total + self.grid[i, j]
        if self.full is not None:
            total = self.full[i, j] if is_zero(total) else total + self.full[i, j]
        if not is_zero(total):
            total = total.view()
            total.setflags(write=False)
        return total

    def column_is_zero(self, j: int) -> bool:
        """Whether column j is zero in every part (no full part checked entry by entry)."""
        walker, grid = self._holds()
        return self.full is None and not walker[:, j].any() and not grid[:, j].any()

    def block(self, cols: slice, less: np.ndarray | None = None) -> np.ndarray:
        """Columns ``cols`` of the sum as a new ``(3, c, nb, nw)`` array, less ``less``
        ``(3, c, nw)`` (a part the same for every walker) if given."""
        grid = self.grid[:, cols] if less is None else self.grid[:, cols] - less
        walker = self.walker[:, cols]
        # a broadcast copy, then a sum broadcast along the walkers: cheaper than one
        # ufunc call broadcasting both parts
        out = np.empty(walker.shape + grid.shape[-1:], complex)
        out[...] = walker[..., None]
        out += grid[:, :, None, :]
        if self.full is not None:
            out += self.full[:, cols]
        return out

    def array(self) -> np.ndarray:
        """The whole sum, component-major ``(3, cols, nb, nw)`` (formed once, read-only)."""
        if self._sum is None:
            self._sum = self.block(slice(None))
            self._sum.setflags(write=False)
        return self._sum

    def copy_column(self, col: int, other: "CoefficientParts", other_col: int) -> None:
        """Column ``col`` becomes ``other``'s column ``other_col``, part by part."""
        self.walker[:, col] = other.walker[:, other_col]
        self.grid[:, col] = other.grid[:, other_col]
        if other.full is not None:
            self.full_part()[:, col] = other.full[:, other_col]

    def times_inputs(self, u: list, out: np.ndarray) -> np.ndarray:
        """``out[i] = sum_j C_ij u_j`` ``(3, ...)`` for input columns ``u`` (arrays
        ``(nw,)``, or the numbers 0 (skipped) and 1 (not multiplied)); returns ``out``.

        Element by element (no BLAS product, whose rounding would depend on the batch
        size): walker part times inputs, plus the grid part's sum over the inputs.
        """
        used = [j for j, uj in enumerate(u) if not is_zero(uj)]
        if not used:
            out[...] = 0
            return out
        for n, j in enumerate(used):
            walker = self.walker[:, j, :, None]
            if n == 0:
                np.multiply(walker, u[j], out=out)
            else:
                out += walker * u[j]
        grid = combine([self.grid[:, j] for j in used], [u[j] for j in used])
        if not is_zero(grid):
            out += grid[:, None, :]
        if self.full is not None:
            for j in used:
                out += self.full[:, j] * u[j]
        return out


class Workspace:
    """Arrays one model evaluation builds, with their tangents (see the module docstring).

    ``n_inputs`` counts the control inputs and any disturbance inputs after them;
    ``rigid`` (:class:`~bayeslat.model.equations.RigidBody`) is set by the model. The
    aerodynamic pieces add to ``cx_parts`` and ``cu_parts`` (:class:`CoefficientParts`
    of Cx, 3 x 4, and Cu, 3 x n_inputs) and to the tangents ``dCx``, ``dCu``; ``Cx`` and
    ``Cu`` are the sums, formed when first read.
    """

    def __init__(self, omega: np.ndarray, nb: int, npar: int, jacobian: bool,
                 n_inputs: int = 2):
        self.omega, self.s, self.nb, self.npar = omega, 1j * omega, nb, npar
        self.n_inputs = n_inputs
        nw = omega.size
        self.cx_parts = CoefficientParts(4, nb, nw)
        self.cu_parts = CoefficientParts(n_inputs, nb, nw)
        self.dCx = component_major((3, 4), (nb, npar, nw)) if jacobian else None
        self.dCu = component_major((3, n_inputs), (nb, npar, nw)) if jacobian else None
        self.rigid: RigidBody | None = None
        #: input columns that are a column j of Cx (a gust in state j): {column: j}
        self.state_columns: dict[int, int] = {}
        self.A = self.B = self.dA = self.dB = None
        self.rows: OutputRows | None = None
        self.C = self.Cd = self.D = None
        self.dC = self.dCd = self.dD = None

    @property
    def jacobian(self) -> bool:
        return self.dCx is not None

    @property
    def Cx(self) -> np.ndarray:
        """The coefficients of the states, ``(nb, nw, 3, 4)`` (read-only)."""
        return entries_last(self.cx_parts.array())

    @property
    def Cu(self) -> np.ndarray:
        """The coefficients of the inputs, ``(nb, nw, 3, n_inputs)`` (read-only)."""
        return entries_last(self.cu_parts.array())

    def dense_state(self) -> "Workspace":
        """Build A, B (and tangents) as arrays: ``A = s M - F_kin - Q Cx``, ``B = Q Cu`` in
        the rows beta, p, r, the kinematic roll-angle row and no input in it."""
        if self.A is not None:
            return self
        rb, nb, nw, nu = self.rigid, self.nb, self.omega.size, self.n_inputs
        # complex, so the products below run without a per-element cast of Q
        Qc = rb.Q.astype(complex)[:, None, None, None]
        A = np.empty((4, 4, nb, nw), complex)
        np.multiply(-Qc, entries_first(self.Cx), out=A[:3])
        A += rb.A0[:, :, None, :]
        A[3] = rb.A0[3, :, None, :]
        B = np.empty((4, nu, nb, nw), complex)
        np.multiply(Qc, entries_first(self.Cu), out=B[:3])
        B[3] = 0
        self.A, self.B = entries_last(A), entries_last(B)
        if self.jacobian:
            Qt = Qc[..., None]
            dA = np.empty((4, 4, nb, self.npar, nw), complex)
            np.multiply(-Qt, entries_first(self.dCx), out=dA[:3])
            dA[3] = 0
            dB = np.empty((4, nu, nb, self.npar, nw), complex)
            np.multiply(Qt, entries_first(self.dCu), out=dB[:3])
            dB[3] = 0
            self.dA, self.dB = entries_last(dA), entries_last(dB)
        return self

    def dense_outputs(self) -> "Workspace":
        """Build C, Cd, D (and tangents) as arrays, for a system piece to change them."""
        if self.C is not None:
            return self
        lead, tlead = (self.nb, self.omega.size), (self.nb, self.npar, self.omega.size)
        r, nu = self.rows, self.n_inputs
        d = r.d
        if r.d_inputs_row is not None:
            d = d[:4] + [[self.cu_parts.entry(r.d_inputs_row, j) for j in range(nu)]]
        for name, cols, table, tangent in (
                ("C", 4, _c_table(r.c), False), ("Cd", 4, _row4(r.cd), False),
                ("D", nu, d, False), ("dC", 4, _row4(r.dc or [0.0] * 4), True),
                ("dCd", 4, _row4([0.0] * 4), True), ("dD", nu, r.dd, True)):
            if tangent and not self.jacobian:
                continue
            buf = np.zeros((5, cols) + (tlead if tangent else lead), complex)
            for i, row in enumerate(table or ()):
                for j, entry in enumerate(row):
                    if not is_zero(entry):
                        buf[i, j] = entry
            buf[4] *= r.gain
            setattr(self, name, entries_last(buf))
        return self

    def output_entries(self):
        """C, Cd, D as nested lists of entries ``[row][col]``, their tangents, and the
        gain of each row.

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
            return values, tangents, (1.0,) * 4 + (r.gain,)

        def table(arr, cols, tangent=False):
            return [[arr[..., i, j].swapaxes(0, 1) if tangent else arr[..., i, j]
                     for j in range(cols)] for i in range(5)]

        nu = self.n_inputs
        values = (table(self.C, 4), table(self.Cd, 4), table(self.D, nu))
        tangents = ((table(self.dC, 4, True), table(self.dCd, 4, True),
                     table(self.dD, nu, True)) if self.jacobian else None)
        return values, tangents, (1.0,) * 5


def _swapped(entry):
    return entry if isinstance(entry, float) else entry.swapaxes(0, 1)


def _c_table(row4) -> list:
    """C: the identity on the states, then the ay row."""
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)] + [list(row4)]


def _row4(row4) -> list:
    """A 5 x 4 table that is zero but for its ay row."""
    return [[0.0] * 4 for _ in range(4)] + [list(row4)]


def input_columns(U) -> list:
    """Input spectra ``(nw, n)`` as a list of contiguous columns; a list is taken as the
    columns themselves, where the numbers 0 and 1 stand for a spectrum that is 0 (skipped)
    or 1 (not multiplied) at every frequency."""
    return list(U) if isinstance(U, list) else list(np.ascontiguousarray(np.asarray(U).T))


class Solver:
    """One factorisation of a workspace's state equations serving every right-hand side.

    :meth:`outputs` gives, for input spectra ``U`` ``(nw, n)`` (zero-padded to the
    workspace's inputs; or its columns as a list, see :func:`input_columns`) and a
    boundary term ``dx`` ``(nb, nw, 4)`` or None,
    ``Y = (C + s Cd) X + Cd Dx + D U`` ``(nb, nw, 5)``; with ``jacobian`` also ``dY``
    ``(nb, nw, 5, npar)`` and the boundary transfer ``dY/dDx`` ``(nb, nw, 5, 4)`` (None
    without a boundary term).
    Entry by entry over (batch, frequency) blocks.
    """

    def __init__(self, ws: Workspace):
        if ws.A is not None:
            ws.dense_outputs()      # the dense form's outputs are dense too
        self.ws = ws
        self.equations = state_equations(ws)
        self.entries, self.tangents, self.gains = ws.output_entries()
        self.known_form = ws.C is None
        self.ay_inputs_row = None
        if self.known_form:
            self.has_cd = any(not is_zero(e) for e in ws.rows.cd)
            self.ay_inputs_row = ws.rows.d_inputs_row     # the coefficient form's: Cu u
        else:
            self.has_cd = True

    def _gust(self, u: list) -> int | None:
        """The state j when ``u`` is a unit spectrum of a gust in state j and the equations
        are in coefficient form (B as the coefficients give it), else None."""
        if not self.ws.state_columns or self.ws.A is not None:
            return None
        return self.ws.state_columns.get(_unit_column(u))

    def outputs(self, U: np.ndarray, dx: np.ndarray | None = None, jacobian: bool = False):
        ws, eq = self.ws, self.equations
        (C, Cd, D), has_cd, gains = self.entries, self.has_cd, self.gains
        u = input_columns(U)
        nu = len(u)
        if dx is not None and dx.shape[-2] > 1 and dx.strides[-2] == 0:
            dx = dx[..., :1, :]     # the same at every frequency: one value per walker
        dxl = None if dx is None else [dx[..., j] for j in range(4)]
        shape = (ws.nb, ws.omega.size)
        Y = np.empty((5,) + shape, complex)
        # rows that are a state itself plus a constant (the known form: identity row of C,
        # nothing in Cd, numbers in D for numbers in u) are X_i + offset_i: the states are
        # solved straight into them
        offsets = [_number_row(D[i], u) if self.known_form else None for i in range(4)]
        plain = tuple(o is not None for o in offsets) + (False,)
        # (not where an offset would change the states the sensitivities need)
        shared = all(plain[:4]) and not (jacobian and any(offsets))
        X = Y[:4] if shared else np.empty((4,) + shape, complex)
        gust = self._gust(u) if dxl is None else None
        if gust is None:
            inputs = eq.input_terms(u)
            eq.lu.solve_stack(eq.rhs(X, inputs, dxl))
            ay_inputs = None if inputs is None or self.ay_inputs_row is None \
                else inputs[self.ay_inputs_row]
        else:
            # B's column of a gust in state j is A0's column j less A's (Q Cx e_j = (A0 -
            # A) e_j), so X = A^{-1} A0 e_j - e_j: no input terms to form
            eq.lu.solve_stack(eq.state_column(X, gust))
            X[gust] -= 1.0
            ay_inputs = None if self.ay_inputs_row is None \
                else ws.cx_parts.entry(self.ay_inputs_row, gust)    # Cu's column is Cx's
        s = ws.s
        xd = None
        if has_cd:
            xd = [s * X[j] if dxl is None else s * X[j] + dxl[j] for j in range(4)]
        # the rows formed from X first, then the offsets (which may change X in place)
        for i in sorted(range(5), key=lambda i: plain[i]):
            if plain[i]:
                if not shared:
                    Y[i] = X[i]
                if offsets[i] != 0:
                    Y[i] += offsets[i]
                continue
            if i == 4 and self.ay_inputs_row is not None:
                _output_row(C[i], Cd[i] if has_cd else None, None, X, xd, None, out=Y[i])
                if ay_inputs is not None:
                    Y[i] += ay_inputs
            else:
                _output_row(C[i], Cd[i] if has_cd else None, D[i][:nu], X, xd, u, out=Y[i])
            if gains[i] != 1:
                Y[i] *= gains[i]
        Yl = Y.transpose(1, 2, 0)
        if not jacobian:
            return Yl
        dC, dCd, dD = self.tangents
        dX = eq.lu.solve_stack(eq.sensitivity(u, X))                    # (4, npar, nb, nw)
        dxd = [s * dX[j] for j in range(4)] if has_cd else None
        xd_all = xd if xd is not None else [s * X[j] if dxl is None else s * X[j] + dxl[j]
                                            for j in range(4)]
        dY = np.empty(shape + (5, ws.npar), complex)
        for i in range(5):
            row = _output_row(C[i], Cd[i] if has_cd else None, None, dX, dxd, None)
            row = _plus(_plus(row, combine(dC[i], X)), combine(dD[i][:nu], u))
            if any(not is_zero(e) for e in dCd[i]):
                row = _plus(row, combine(dCd[i], xd_all))
            dY[..., i, :] = gains[i] * np.broadcast_to(row, (ws.npar,) + shape).transpose(1, 2, 0)
        if dx is None:
            return Yl, dY, None
        # boundary transfer: unit Dx_k, k on the leading axis
        unit = [np.eye(4)[:, j].astype(complex)[:, None, None] for j in range(4)]
        dXx = eq.lu.solve_stack(eq.rhs(np.empty((4, 4) + shape, complex), None, unit))
        dxxd = [s * dXx[j] + unit[j] for j in range(4)] if has_cd else None
        dYx = np.empty(shape + (5, 4), complex)
        for i in range(5):
            row = _output_row(C[i], Cd[i] if has_cd else None, None, dXx, dxxd, None)
            dYx[..., i, :] = gains[i] * np.broadcast_to(row, (4,) + shape).transpose(1, 2, 0)
        return Yl, dY, dYx


def _number_row(d: list, u: list) -> float | None:
    """sum_j d_j u_j where every term is a number (0 for none), else None."""
    total = 0.0
    for dj, uj in zip(d, u):
        if is_zero(dj) or is_zero(uj):
            continue
        if not (isinstance(dj, float) and isinstance(uj, float)):
            return None
        total += dj * uj
    return total


def _unit_column(u: list) -> int | None:
    """The column of a unit spectrum given as numbers (one 1, the rest 0), else None."""
    ones = [j for j, uj in enumerate(u) if not is_zero(uj)]
    if len(ones) == 1 and isinstance(u[ones[0]], float) and u[ones[0]] == 1:
        return ones[0]
    return None


def _output_row(c, cd, d, X, xd, u, out=None):
    """One output: c . X + cd . xd + d . u (any of cd, d may be None), in ``out`` if given."""
    coefficients, values = list(c), list(X)
    if cd is not None:
        coefficients += list(cd)
        values += list(xd)
    if d is not None:
        coefficients += list(d)
        values += list(u)
    return combine(coefficients, values, out=out)


def _plus(a, b):
    """a + b where either may be the number 0 (an all-zero row of the known form)."""
    if is_zero(b):
        return a
    if is_zero(a):
        return b
    return a + b
