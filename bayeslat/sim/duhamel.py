"""The Duhamel march of the simulator: unsteady fin and tail increments as product integrals.

The rigid-body equations x' = A x + B v + b_fin dCY_fin + b_eps eps are stepped exactly
under a first-order hold on a fine grid of spacing h, and the unsteady increments are
held piecewise linear between its nodes. The sidewash from sideslip and the fin
build-up are convolutions of a kernel with the derivative of a piecewise-linear signal:

    sigma(t_n) = sum_j dbeta_j Kbar_{n-1-j},  dbeta_j = beta_a(t_{j+1}) - beta_a(t_j)

with Kbar_k the average of the kernel over [k h, (k+1) h] (16-point Gauss-Legendre; only
the indicial functions are called). The current interval's weight makes each step
implicit in beta_n alone: one scalar linear equation, solved exactly. History sums are
numpy dot products; memory is cut after the last interval where the kernel's transient
exceeds 1e-9 of its scale (the Lorentzian sidewash of the fitted forms decays like 1/t^2
and keeps full memory). The aileron's convolutions (sigma2, eps) depend on the input
alone and are FFT convolutions.

The sideslip that the aerodynamics see is beta_a = beta + beta_g, beta_g the lateral gust
(zero without one): the sidewash convolution and the fin angle alpha_f take beta_a, the
kinematics the inertial beta (which is the state).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve

from bayeslat.aero.forms import UnsteadyForms, steady_value
from bayeslat.errors import NumericalError

_MEMORY_TOL = 1e-9
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(16)
_GAUSS_X, _GAUSS_W = 0.5 * (_GAUSS_X + 1), 0.5 * _GAUSS_W


def _kernel_averages(kernel, h: float, n: int) -> np.ndarray:
    """Averages of ``kernel`` over [k h, (k+1) h], k = 0..n-1 (Gauss-Legendre)."""
    s = (np.arange(n)[:, None] + _GAUSS_X) * h
    values = np.asarray(kernel(s.ravel()), dtype=float).reshape(s.shape)
    return values @ _GAUSS_W


def _memory(kbar: np.ndarray, scale: float) -> int:
    """Number of kernel intervals kept: up to the last one above 1e-9 of ``scale``."""
    big = np.flatnonzero(np.abs(kbar) > _MEMORY_TOL * max(scale, np.abs(kbar).max()))
    return int(big[-1]) + 1 if big.size else 1


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise NumericalError(
            f"indicial function {name} is not finite on the simulation grid (a vortex passing a "
            "control point with zero passing height? regularise it)")
    return values


def _convolve_input(indicial, name: str, tf: np.ndarray, x: np.ndarray) -> np.ndarray:
    """int indicial(t - tau) x'(tau) dtau at the nodes, x linear between them, x(0-) = 0."""
    h, n = tf[1] - tf[0], tf.size - 1
    kbar = _finite(name, _kernel_averages(indicial, h, n))
    out = np.empty(n + 1)
    out[0] = 0.0
    out[1:] = fftconvolve(np.diff(x), kbar)[:n]
    return out + _finite(name, np.asarray(indicial(tf - tf[0]), dtype=float)) * x[0]


class _Kernel:
    """A transient kernel K(t) = indicial(t) - steady, as interval averages and node values."""

    def __init__(self, indicial, steady: float, name: str, tf: np.ndarray):
        h, n = tf[1] - tf[0], tf.size - 1

        def transient(s):
            return np.asarray(indicial(s), dtype=float) - steady

        self.bar = _finite(name, _kernel_averages(transient, h, n))
        self.node = _finite(name, transient(tf - tf[0]))
        self.length = _memory(self.bar, abs(steady))
        self.reversed = self.bar[::-1].copy()

    def history(self, n: int, increments: np.ndarray) -> float:
        """sum_{j < n-1} bar[n-1-j] increments[j], within the memory length."""
        lo = max(0, n - self.length)
        if lo >= n - 1:
            return 0.0
        size = self.reversed.size
        return float(self.reversed[size - n + lo:size - 1] @ increments[lo:n - 1])


class _Zero:
    """A kernel that is identically zero (case II/III sidewash, no fin build-up)."""

    bar = np.zeros(1)

    def __init__(self, n: int):
        self.node = np.zeros(n + 1)

    def history(self, n: int, increments: np.ndarray) -> float:
        return 0.0


def duhamel_run(phi: np.ndarray, g0: np.ndarray, g1: np.ndarray, tf: np.ndarray,
                uf: np.ndarray, df: np.ndarray, gust: np.ndarray, x0: np.ndarray, *,
                case: str, forms: UnsteadyForms, fin_buildup: bool, fin_area: float,
                a_v: float):
    """March the unsteady equations on the fine grid ``tf``; returns x, dCY_fin, eps at nodes.

    ``phi, g0, g1`` is the first-order-hold step (:func:`bayeslat.sim.simulate.foh_discretise`)
    of the rigid-body equations for the columns [dr, da, dCY_fin, eps, disturbances...];
    ``uf`` ``(n, 2)`` the inputs and ``df`` ``(n, k)`` the disturbance columns on ``tf``;
    ``gust`` ``(n,)`` the lateral gust beta_g on ``tf`` (zeros without one); ``fin_area``
    = S_v/S, ``a_v`` the fin lift slope.
    """
    n_steps = tf.size - 1
    da = uf[:, 1]
    ss_beta = steady_value(forms.sidewash_beta)
    if case == "I":
        sidewash = _Kernel(forms.sidewash_beta, ss_beta, "sidewash_beta", tf)
        sigma2 = _convolve_input(forms.sidewash_aileron, "sidewash_aileron", tf, da)
        eps = _convolve_input(forms.downwash_aileron, "downwash_aileron", tf, da)
    else:
        sidewash = _Zero(n_steps)
        sigma2 = (steady_value(forms.sidewash_aileron) * da if case == "II" else np.zeros_like(da))
        eps = (steady_value(forms.downwash_aileron) * da if case == "II" else np.zeros_like(da))
    buildup = (_Kernel(forms.fin_buildup, -a_v, "fin_buildup", tf) if fin_buildup else _Zero(n_steps))

    g_fin = g1[:, 2]
    known = uf[:-1] @ g0[:, :2].T + uf[1:] @ g1[:, :2].T + np.outer(eps[:-1], g0[:, 3]) + np.outer(eps[1:], g1[:, 3])
    if df.shape[1]:
        known += df[:-1] @ g0[:, 4:].T + df[1:] @ g1[:, 4:].T

    x = np.empty((n_steps + 1, 4))
    f_fin = np.empty(n_steps + 1)
    d_beta = np.empty(n_steps)     # increments of the aerodynamic sideslip beta + beta_g
    d_alpha = np.empty(n_steps)
    x[0] = x0
    beta0 = x0[0] + gust[0]
    s1 = sidewash.node[0] * beta0
    alpha_jump = (1 + ss_beta) * beta0 + s1 + sigma2[0]
    alpha_prev = alpha_jump
    f_fin[0] = fin_area * (-a_v * (s1 + sigma2[0]) + buildup.node[0] * alpha_jump)
    w0, b0 = sidewash.bar[0], buildup.bar[0]
    gain_alpha = 1 + ss_beta + w0
    coef = fin_area * (-a_v * w0 + b0 * gain_alpha)
    solve = 1.0 / (1.0 - g_fin[0] * coef)
    for n in range(1, n_steps + 1):
        beta_prev = x[n - 1, 0] + gust[n - 1]
        hist1 = w0 * (gust[n] - beta_prev) + sidewash.history(n, d_beta) + sidewash.node[n] * beta0
        rest_alpha = hist1 + sigma2[n]
        gust_alpha = (1 + ss_beta) * gust[n]
        hist_b = buildup.history(n, d_alpha) + buildup.node[n] * alpha_jump
        rest = fin_area * (-a_v * rest_alpha + b0 * (rest_alpha + gust_alpha - alpha_prev) + hist_b)
        rhs = phi @ x[n - 1] + g0[:, 2] * f_fin[n - 1] + known[n - 1] + g_fin * rest
        beta = rhs[0] * solve
        f_fin[n] = coef * beta + rest
        x[n] = rhs + g_fin * (coef * beta)
        alpha = gain_alpha * beta + rest_alpha + gust_alpha
        d_beta[n - 1] = beta + gust[n] - beta_prev
        d_alpha[n - 1] = alpha - alpha_prev
        alpha_prev = alpha
    return x, f_fin, eps
