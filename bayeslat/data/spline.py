"""Not-a-knot cubic-spline interpolation in numpy (the Fourier transform and the data check).

The interpolant of samples y_i at increasing t_i (n >= 4) that is a cubic on every
interval, twice continuously differentiable, and whose third derivative is continuous at
t_1 and t_{n-2} (not-a-knot) -- the same spline as ``scipy.interpolate.CubicSpline`` with
its default ``bc_type``. It lives here because importing ``scipy.interpolate`` costs
several times the whole Twin Otter estimate.

The slopes s_i solve the tridiagonal system of C2 continuity; its first and last rows (the
not-a-knot conditions) are not diagonally dominant, so each is eliminated into its
neighbour first, and the remaining strictly dominant system is solved by cyclic reduction
(no pivoting needed, O(n) work in log2(n) vectorised steps).
"""

from __future__ import annotations

import numpy as np


def spline_coefficients(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Coefficients ``c`` (4, n-1, *y.shape[1:]) of the not-a-knot cubic spline through
    (t_i, y_i) (samples along axis 0): on [t_i, t_{i+1}],
    ``y = sum_k c[k, i] (t - t_i)^(3-k)`` (``CubicSpline.c``'s layout)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = t.size
    if n < 4 or y.shape[0] != n:
        raise ValueError(f"a not-a-knot spline needs n >= 4 samples matching t; got {n} times "
                         f"and {y.shape[0]} samples")
    dx = np.diff(t).reshape((n - 1,) + (1,) * (y.ndim - 1))
    slope = np.diff(y, axis=0) / dx
    h = dx
    # rows i = 1..n-2: h_i s_{i-1} + 2 (h_{i-1} + h_i) s_i + h_{i-1} s_{i+1} = r_i
    lower, diag, upper = h[1:], 2 * (h[:-1] + h[1:]), h[:-1]
    rhs = 3 * (h[1:] * slope[:-1] + h[:-1] * slope[1:])
    d0, d1 = t[2] - t[0], t[-1] - t[-3]
    # not-a-knot rows: h_1 s_0 + d0 s_1 = r_0 and d1 s_{n-2} + h_{n-3} s_{n-1} = r_{n-1}
    r0 = ((h[0] + 2 * d0) * h[1] * slope[0] + h[0] ** 2 * slope[1]) / d0
    rn = (h[-1] ** 2 * slope[-2] + (2 * d1 + h[-1]) * h[-2] * slope[-1]) / d1
    a0, b0 = h[1], d0            # row 0: a0 s_0 + b0 s_1 = r0
    an, bn = d1, h[-2]           # row n-1: an s_{n-2} + bn s_{n-1} = rn
    # eliminate s_0 from row 1 and s_{n-1} from row n-2
    diag = diag.copy()
    rhs = rhs.copy()
    diag[0] = diag[0] - lower[0] * b0 / a0
    rhs[0] = rhs[0] - lower[0] * r0 / a0
    diag[-1] = diag[-1] - upper[-1] * an / bn
    rhs[-1] = rhs[-1] - upper[-1] * rn / bn
    inner = _tridiagonal(lower, diag, upper, rhs)       # s_1 .. s_{n-2}
    s = np.empty_like(y)
    s[1:-1] = inner
    s[0] = (r0 - b0 * inner[0]) / a0
    s[-1] = (rn - an * inner[-1]) / bn
    tt = (s[:-1] + s[1:] - 2 * slope) / dx
    c = np.empty((4, n - 1) + y.shape[1:])
    c[0] = tt / dx
    c[1] = (slope - s[:-1]) / dx - tt
    c[2] = s[:-1]
    c[3] = y[:-1]
    return c


def spline_values(t: np.ndarray, y: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The not-a-knot spline through (t_i, y_i) at ``points`` inside [t_0, t_{n-1}]."""
    t = np.asarray(t, dtype=float)
    c = spline_coefficients(t, y)
    points = np.asarray(points, dtype=float)
    i = np.clip(np.searchsorted(t, points, side="right") - 1, 0, t.size - 2)
    u = (points - t[i]).reshape(points.shape + (1,) * (c.ndim - 2))
    return ((c[0, i] * u + c[1, i]) * u + c[2, i]) * u + c[3, i]


def _tridiagonal(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray,
                 rhs: np.ndarray) -> np.ndarray:
    """Solve a strictly diagonally dominant tridiagonal system by cyclic reduction.

    Row i: lower_i x_{i-1} + diag_i x_i + upper_i x_{i+1} = rhs_i (lower_0 and upper_{-1}
    are ignored). Each step eliminates the odd-numbered unknowns from the even rows, halving
    the system; the odd unknowns then follow from their even neighbours.
    """
    n = diag.shape[0]
    lower = lower.copy()
    upper = upper.copy()
    lower[0] = 0.0
    upper[-1] = 0.0
    if n == 1:
        return rhs / diag
    if n == 2:
        det = diag[0] * diag[1] - upper[0] * lower[1]
        return np.stack([(rhs[0] * diag[1] - upper[0] * rhs[1]) / det,
                         (diag[0] * rhs[1] - lower[1] * rhs[0]) / det])
    # even rows keep; odd rows are eliminated. Pad with a neutral row so every even row
    # has an odd neighbour on both sides.
    if n % 2 == 0:
        lower_p, upper_p, rhs_p = (_one_more_row(a, 0.0) for a in (lower, upper, rhs))
        diag_p = _one_more_row(diag, 1.0)
    else:
        lower_p, upper_p, diag_p, rhs_p = lower, upper, diag, rhs
    e = slice(0, None, 2)
    alpha = np.zeros_like(diag_p[e])
    gamma = np.zeros_like(diag_p[e])
    alpha[1:] = -lower_p[e][1:] / diag_p[1::2]      # row 2j uses row 2j-1
    gamma[:-1] = -upper_p[e][:-1] / diag_p[1::2]    # row 2j uses row 2j+1
    new_diag = diag_p[e].copy()
    new_rhs = rhs_p[e].copy()
    new_lower = np.zeros_like(new_diag)
    new_upper = np.zeros_like(new_diag)
    new_diag[1:] += alpha[1:] * upper_p[1::2]
    new_diag[:-1] += gamma[:-1] * lower_p[1::2]
    new_rhs[1:] += alpha[1:] * rhs_p[1::2]
    new_rhs[:-1] += gamma[:-1] * rhs_p[1::2]
    new_lower[1:] = alpha[1:] * lower_p[1::2]
    new_upper[:-1] = gamma[:-1] * upper_p[1::2]
    x_even = _tridiagonal(new_lower, new_diag, new_upper, new_rhs)
    x = np.empty_like(rhs_p)
    x[e] = x_even
    x[1::2] = (rhs_p[1::2] - lower_p[1::2] * x_even[:-1] - upper_p[1::2] * x_even[1:]) / diag_p[1::2]
    return x[:n]


def _one_more_row(a: np.ndarray, value: float) -> np.ndarray:
    """``a`` with a last row of ``value`` appended along axis 0 (as ``np.pad`` would, at a
    twentieth of its cost: the cyclic reduction pads at every level of every spline)."""
    out = np.empty((a.shape[0] + 1,) + a.shape[1:], dtype=a.dtype)
    out[:-1] = a
    out[-1] = value
    return out
