"""Batched linear algebra of the model: small complex LU over walkers and frequencies.

Matrices are stored component-major, an ``(n, n, *batch)`` array in which every entry is a
contiguous block over the batch axes (walkers x frequencies), and viewed entries-last
where a caller wants ``(*batch, n, n)``. The elimination works on blocks of rows at once:
a few numpy calls per elimination step, no Python loop over matrices.

:class:`ReducedLU` eliminates a last unknown whose equation has known constant
coefficients (the lateral model's roll angle: phi' = p + tan(theta0) r) before factorising
the rest, so a 4 x 4 system costs a 3 x 3 factorisation.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from bayeslat.errors import ModelError


def component_major(cols: tuple[int, int], lead: tuple[int, ...]) -> np.ndarray:
    """Zeros ``lead + cols`` stored entry by entry (each entry a contiguous block)."""
    return entries_last(np.zeros(cols + lead, complex))


def entries_last(buf: np.ndarray) -> np.ndarray:
    """View of a component-major ``(rows, cols, *lead)`` array as ``(*lead, rows, cols)``."""
    return buf.transpose(tuple(range(2, buf.ndim)) + (0, 1))


def entries_first(arr: np.ndarray) -> np.ndarray:
    """View of a ``(*lead, rows, cols)`` array as ``(rows, cols, *lead)``."""
    n = arr.ndim
    return arr.transpose((n - 2, n - 1) + tuple(range(n - 2)))


def is_zero(entry) -> bool:
    """Whether an entry is the number 0 (a known zero of a structure, not a zero array)."""
    return isinstance(entry, float) and entry == 0


def combine(coefficients, values, out: np.ndarray | None = None):
    """sum_j c_j v_j over component lists; a term whose coefficient or value is the number
    0 is skipped and the number 1 is not multiplied (the known structure of the output
    equation, unit and absent inputs). With ``out`` the sum is formed in it (and returned);
    without, a sum of no terms is the number 0."""
    total = None
    for c, v in zip(coefficients, values):
        if is_zero(c) or is_zero(v):
            continue
        one_c, one_v = isinstance(c, float) and c == 1, isinstance(v, float) and v == 1
        if total is None and out is not None:
            if one_c or one_v:
                out[...] = v if one_c else c
            else:
                np.multiply(c, v, out=out)
            total = out
            continue
        term = v if one_c else (c if one_v else c * v)
        if total is None:
            total = term
        elif total is out:
            out += term
        else:
            total = total + term
    if total is None:
        if out is None:
            return 0.0
        out[...] = 0
        return out
    return total


class BatchLU:
    """LU factorisation with partial pivoting of a batch of n x n complex matrices.

    ``A`` is ``(..., n, n)``; the elimination runs row block by row block, vectorised over
    the batch (walkers x frequencies), and one factorisation serves the solve of the state
    and every sensitivity right-hand side. The pivot of each column is the entry of
    largest ``|Re| + |Im|`` on or below the diagonal (LAPACK's ``izamax`` choice, the
    first of equals), picked per matrix. An exactly singular matrix gives non-finite
    solutions (no exception), so one bad walker does not abort a batch.

    With ``cramer_tail`` the last 2 x 2 block (the Schur complement left by the pivoted
    steps) is solved by Cramer's rule instead: no pivot search and one reciprocal (of its
    determinant) there. Cramer's rule is forward stable for 2 x 2 systems (its error is
    bounded like that of a backward-stable solver, cond x eps; Higham, Accuracy and
    Stability of Numerical Algorithms, 2002, sec. 1.10.1), though not backward stable.
    """

    def __init__(self, A: np.ndarray, *, cramer_tail: bool = False):
        A = np.asarray(A)
        if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
            raise ModelError(f"BatchLU factorises square matrices, not {A.shape[-2:]}")
        self._factor(np.array(entries_first(A), dtype=complex), cramer_tail)

    @classmethod
    def in_place(cls, a: np.ndarray, *, cramer_tail: bool = False) -> "BatchLU":
        """Factorise a component-major complex ``(n, n, *batch)`` array, overwriting it."""
        lu = object.__new__(cls)
        lu._factor(a, cramer_tail)
        return lu

    def _factor(self, a: np.ndarray, cramer_tail: bool) -> None:
        n = a.shape[0]
        # the columns eliminated with pivoting (all, or all but a Cramer 2 x 2 tail)
        self.n, self.shape, self._m = n, a.shape[2:], n - 2 if cramer_tail and n >= 2 else n
        # per column: (row, mask) swapped with the pivot row where mask (None: everywhere)
        self._swaps: list[list[tuple[int, np.ndarray | None]]] = []
        self._recip = np.empty((self._m,) + self.shape, complex)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for k in range(self._m):
                self._swaps.append(self._pivot(a, k) if k < n - 1 else [])
                np.divide(1.0, a[k, k], out=self._recip[k:k + 1])
                if k < n - 1:
                    lower = a[k + 1:, k]
                    lower *= self._recip[k]         # the multipliers, kept below the diagonal
                    a[k + 1:, k + 1:] -= lower[:, None] * a[k, None, k + 1:]
            if self._m < n:
                t = a[self._m:, self._m:]
                self._det_inverse = 1.0 / (t[0, 0] * t[1, 1] - t[0, 1] * t[1, 0])
        self._a = a

    @staticmethod
    def _pivot(a: np.ndarray, k: int) -> list[tuple[int, np.ndarray | None]]:
        """Swap rows k and r (r > k) where row r holds the column's largest entry."""
        column = a[k:, k]
        size = np.abs(column.real)
        size += np.abs(column.imag)
        best, choice = size[0], None
        for r in range(1, size.shape[0]):
            larger = size[r] > best
            if larger.any():
                best = np.where(larger, size[r], best)
                choice = np.where(larger, r, 0 if choice is None else choice)
        swaps: list[tuple[int, np.ndarray | None]] = []
        if choice is None:
            return swaps
        for r in range(1, a.shape[0] - k):
            mask = choice == r
            if mask.all():          # one row is the pivot everywhere: swap the rows whole
                swaps.append((k + r, None))
            elif mask.any():
                swaps.append((k + r, mask))
            else:
                continue
            _swap(a[k, k:], a[k + r, k:], swaps[-1][1])
        return swaps

    def solve_stack(self, y: np.ndarray) -> np.ndarray:
        """Solve in place for right-hand sides stacked as a complex ``(n, *extra, *batch)``
        array (extra leading axes, e.g. one per parameter, are fine); returns ``y``."""
        a, n = self._a, self.n
        extra = (1,) * (y.ndim - 1 - len(self.shape))

        def lift(entries):
            return entries.reshape(entries.shape[:1] + extra + self.shape)

        m = self._m
        with np.errstate(invalid="ignore", over="ignore"):
            for k in range(m):
                for r, mask in self._swaps[k]:
                    _swap(y[k:k + 1], y[r:r + 1], mask)
                if k < n - 1:
                    y[k + 1:] -= lift(a[k + 1:, k]) * y[k]
            if m < n:                       # the 2 x 2 tail by Cramer's rule
                t, first = a[m:, m:], y[m].copy()
                y[m] *= t[1, 1]
                y[m] -= t[0, 1] * y[m + 1]
                y[m] *= self._det_inverse
                y[m + 1] *= t[0, 0]
                y[m + 1] -= t[1, 0] * first
                y[m + 1] *= self._det_inverse
            for k in range(m - 1, -1, -1):
                for j in range(k + 1, n):
                    y[k] -= a[k, j] * y[j]
                y[k] *= self._recip[k]
        return y

    def solve_rows(self, rows: Sequence) -> np.ndarray:
        """Solve for right-hand sides given as n components (arrays or numbers).

        Each component broadcasts against the batch shape from the right (extra leading
        axes, e.g. one per parameter, are fine); returns x stacked ``(n, ...)``.
        """
        return self.solve_stack(stacked(rows, self.shape))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve A x = b for ``b`` of shape ``(..., n, k)`` (as ``np.linalg.solve``)."""
        b = np.asarray(b)
        if b.shape[-2] != self.n:
            raise ModelError(f"right-hand side has {b.shape[-2]} rows; expected {self.n}")
        # the batch axes of the factors line up with b's axes before the last two
        x = self._expanded().solve_rows([b[..., i, :] for i in range(self.n)])
        return np.moveaxis(x, 0, -2)

    def _expanded(self) -> "BatchLU":
        """The factors with a trailing axis, to broadcast against k right-hand sides."""
        new = object.__new__(BatchLU)
        new.n, new.shape, new._m = self.n, self.shape + (1,), self._m
        new._swaps = [[(r, None if m is None else m[..., None]) for r, m in step]
                      for step in self._swaps]
        new._a, new._recip = self._a[..., None], self._recip[..., None]
        if self._m < self.n:
            new._det_inverse = self._det_inverse[..., None]
        return new


class ReducedLU:
    """Solve n x n systems whose last equation has known constant coefficients.

    The last row is ``(c_0, ..., c_{n-2}, d)`` with numbers c_j and ``d`` an array without
    zeros (given as ``1/d``), so x_last = (b_last - sum_j c_j x_j)/d. Substituted into the
    other rows this leaves the Schur complement ``lead_ij - A_i,last c_j/d``, factorised by
    :class:`BatchLU` with partial pivoting. This is the exact elimination of x_last with
    d as its pivot (sound where |d| is not small against the rest: the roll-angle row of
    the lateral model has d = j omega).

    ``lead`` is the component-major ``(n-1, n-1, *batch)`` leading block (overwritten),
    ``last_column`` the n-1 entries A_i,last (numbers where they are known constants,
    0.0 for known zeros, or arrays).
    """

    def __init__(self, lead: np.ndarray, last_column: Sequence, last_row: Sequence[float],
                 d_inverse: np.ndarray):
        self.last_row = tuple(float(c) for c in last_row)
        self.d_inverse = d_inverse
        # w_i = A_i,last / d: the multiple of the last row taken from row i
        self._w = [(i, a * d_inverse) for i, a in enumerate(last_column) if not is_zero(a)]
        for i, w in self._w:
            for j, c in enumerate(self.last_row):
                if c == -1:
                    lead[i, j] += w
                elif c != 0:
                    lead[i, j] -= c * w
        self.lu = BatchLU.in_place(lead, cramer_tail=True)
        self.n, self.shape = self.lu.n + 1, self.lu.shape

    def solve_stack(self, y: np.ndarray) -> np.ndarray:
        """Solve in place for right-hand sides stacked ``(n, *extra, *batch)``; returns y."""
        last = y[-1:]
        with np.errstate(invalid="ignore", over="ignore"):
            for i, w in self._w:
                y[i:i + 1] -= w * last
            self.lu.solve_stack(y[:-1])
            for j, c in enumerate(self.last_row):
                if c == -1:
                    last += y[j:j + 1]
                elif c != 0:
                    last -= c * y[j:j + 1]
            last *= self.d_inverse
        return y

    def solve_rows(self, rows: Sequence) -> np.ndarray:
        """As :meth:`BatchLU.solve_rows`."""
        return self.solve_stack(stacked(rows, self.shape))


def _swap(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None) -> None:
    """Exchange the entries of a and b in place where ``mask`` (everywhere if None)."""
    kept = a.copy()
    np.copyto(a, b, where=True if mask is None else mask)
    np.copyto(b, kept, where=True if mask is None else mask)


def stacked(rows: Sequence, shape: tuple[int, ...]) -> np.ndarray:
    """Components (arrays or numbers broadcasting against ``shape`` from the right) as one
    complex ``(n, ...)`` array, a fresh copy a solve may overwrite."""
    full = np.broadcast_shapes(shape, *(np.shape(r) for r in rows))
    out = np.empty((len(rows),) + full, complex)
    for i, r in enumerate(rows):
        out[i] = r
    return out


def batch_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve`` for batches of small complex systems, vectorised (see BatchLU)."""
    return BatchLU(A).solve(b)
