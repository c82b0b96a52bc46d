"""Time-domain simulation of the lateral equations with unsteady (Duhamel) aerodynamics.

This is the package's second, independent implementation of the lateral model: it
builds its state equations from the aircraft data and integrates them in time, with the
unsteady terms as Duhamel convolutions of the indicial functions (the paper's Eqs. 5-9). It
does not use the frequency-domain model (``bayeslat.model.lateral``), which is tested against it.

Equations (SI; x = [beta, p, r, phi], u = [dr, da], w = [dCY, dCl, dCn] increments)::

    beta' = (qS/(mU)) CY + sin(alpha0) p - cos(alpha0) r + (g cos(theta0)/U) phi
    Ix p' - Ixz r' = q S b Cl,   Iz r' - Ixz p' = q S b Cn,   phi' = p + tan(theta0) r
    CY = Cyb beta + (Cyp p + Cyr r) b/(2U) + Cydr dr + Cyda da + dCY   (Cl, Cn alike)

Unsteady increments (the paper's Eqs. 5-9 and 15-16; docs/model.md sections 3-4), with
fin force dCY_fin and sidewash/downwash convolutions sigma1 = int d_sigma1(t-tau)
beta'(tau) dtau, sigma2 and eps (input da)::

    dCY_fin = -(S_v/S) a_v [(sigma1 - ss_beta beta) + sigma2] (+ fin build-up term)
    dCY = dCY_fin,  dCl = (z_v/b) dCY_fin - (S_t/S)(ybar_t/b) a_t eps,  dCn = -(l_v/b) dCY_fin

Case I uses the full indicial functions, case II their steady values (sigma1 = ss_beta
beta, sigma2 = ss_sigma_da da, eps = ss_eps da), case III no increments.

The optional fin build-up (the paper's Eq. 4) adds (S_v/S) int [dC_y(t-tau) + a_v] alpha_f'(tau)
dtau to dCY_fin, the increment of the build-up fin force over the quasi-steady one, with
alpha_f = beta + sigma1 + sigma2 as defined in the chosen case (case III: sigma1 = ss_beta
beta, sigma2 = 0) and a_v the aircraft's fin lift slope.

History: the airplane is at trim (zero perturbation, zero input) for t < 0, so an
initial state ``x0`` or a nonzero first input is a jump at t = 0 that the convolutions
see (sigma1(0+) = d_sigma1(0) beta(0)). This matches the Laplace-domain model, where
sigma1(s) = s L{d_sigma1}(s) beta(s).

Numerics
--------
- Quasi-steady models (case III, case II; no fin build-up): exact discretisation of the
  linear equations under a first-order hold of the inputs (inputs linear between
  samples): one matrix exponential of the augmented matrix, then a recursion. Exact to
  round-off on the given grid.
- Case I (and fin build-up): the rigid-body part keeps the exact first-order-hold step,
  and the increments w(t) are held piecewise linear between the nodes of a grid
  ``substeps`` times finer than ``t``. The convolutions are product integrals, exact for
  piecewise-linear beta, alpha_f and da: sigma(t_n) = sum_j dbeta_j Kbar_{n-1-j}, with
  Kbar_k the average of the kernel over [k h, (k+1) h] (16-point Gauss-Legendre; the
  simulator only calls the indicial functions). The current interval's weight makes the
  step implicit in beta_n alone: one scalar linear equation, solved exactly. History sums
  are numpy dot products; memory is cut after the last interval where the kernel's
  transient exceeds 1e-9 of its scale (the Lorentzian of Eq. 1 decays like 1/t^2 and
  keeps full memory). The inputs' convolutions (sigma2, eps) are FFT convolutions.
  The scheme is second order in h (error ratio 4.0 per halving); by default it is run at
  ``substeps`` and ``2 substeps`` and Richardson-extrapolated, which is fourth order.
  Measured (tests/test_simulate.py) against the exact augmented state space that
  exponential indicial functions make, on a 30 s record at dt = 0.02 s with the defaults
  (h = 5 and 2.5 ms): max error 2e-8 of each channel's RMS in time, <= 1e-7 relative in
  the DFT over 0.1-10 rad/s; without extrapolation 2.5e-4 (substeps=4). For the Eq. 1-4
  forms (Lorentzian, regularised vortex passage) the same ratio 4 and ~2e-7 extrapolated.
  Cost: ~0.3 s for 30 s of case I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.signal import fftconvolve

from bayeslat.errors import DataError, ModelError, NumericalError
from bayeslat.data.record import FlightData
from bayeslat.aero.forms import UnsteadyForms, steady_value
from bayeslat.sim.inputs import make_input

CASES = ("I", "II", "III")
AY_FORMS = ("side_force", "kinematic")
_TAIL_KEYS = ("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")
_MEMORY_TOL = 1e-9
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(16)
_GAUSS_X, _GAUSS_W = 0.5 * (_GAUSS_X + 1), 0.5 * _GAUSS_W


@dataclass(frozen=True)
class StateSpace:
    """The quasi-steady lateral equations x' = A x + B u + E w, and the side force.

    ``E`` maps the coefficient increments w = [dCY, dCl, dCn] into x'. ``cy_x``, ``cy_u``
    give the quasi-steady CY = cy_x x + cy_u u; ``ay_per_cy`` = qS/(m g) converts CY to
    a_y in g. ``U``, ``g``, ``alpha0``, ``theta0`` are for the kinematic a_y.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    cy_x: np.ndarray
    cy_u: np.ndarray
    ay_per_cy: float
    U: float
    g: float
    alpha0: float
    theta0: float

    def ay(self, x: np.ndarray, u: np.ndarray, w: np.ndarray, form: str) -> np.ndarray:
        """a_y in g at samples (rows) of state, input and increments."""
        if form == "side_force":
            return self.ay_per_cy * (x @ self.cy_x + u @ self.cy_u + w[:, 0])
        beta_dot = x @ self.A[0] + u @ self.B[0] + w @ self.E[0]
        return (self.U / self.g * (beta_dot - np.sin(self.alpha0) * x[:, 1] + np.cos(self.alpha0) * x[:, 2])
                - np.cos(self.theta0) * x[:, 3])


def state_space(aircraft) -> StateSpace:
    """Build the quasi-steady lateral state equations of ``aircraft`` (see module doc)."""
    c = aircraft.constants()
    d = aircraft.derivatives
    U, q, S, b, m, g = c.U, c.qbar, c.S, c.b, c.mass, c.g
    rate = b / (2 * U)
    coeff_x = np.array([[d[f"C{a}b"], d[f"C{a}p"] * rate, d[f"C{a}r"] * rate, 0.0] for a in "yln"])
    coeff_u = np.array([[d[f"C{a}dr"], d[f"C{a}da"]] for a in "yln"])
    M = np.array([[1.0, 0, 0, 0], [0, c.Ix, -c.Ixz, 0], [0, -c.Ixz, c.Iz, 0], [0, 0, 0, 1.0]])
    Q = np.zeros((4, 3))
    Q[0, 0], Q[1, 1], Q[2, 2] = q * S / (m * U), q * S * b, q * S * b
    kinematics = np.array([
        [0.0, np.sin(c.alpha0), -np.cos(c.alpha0), g * np.cos(c.theta0) / U],
        [0, 0, 0, 0], [0, 0, 0, 0],
        [0.0, 1.0, np.tan(c.theta0), 0.0],
    ])
    return StateSpace(
        A=np.linalg.solve(M, Q @ coeff_x + kinematics),
        B=np.linalg.solve(M, Q @ coeff_u),
        E=np.linalg.solve(M, Q),
        cy_x=coeff_x[0], cy_u=coeff_u[0], ay_per_cy=q * S / (m * g),
        U=U, g=g, alpha0=c.alpha0, theta0=c.theta0,
    )


def foh_discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact step of x' = A x + B v for v linear over the step: x1 = Phi x0 + G0 v0 + G1 v1."""
    n, m = B.shape
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n], aug[:n, n:n + m], aug[n:n + m, n + m:] = A, B, np.eye(m)
    e = expm(aug * h)
    gamma1, gamma2 = e[:n, n:n + m], e[:n, n + m:] / h
    return e[:n, :n], gamma1 - gamma2, gamma2


def _check_grid(t: np.ndarray, u: np.ndarray) -> float:
    if t.ndim != 1 or t.size < 2:
        raise DataError(f"time grid must be 1-D with at least 2 samples, got shape {t.shape}")
    if u.shape != (t.size, 2):
        raise DataError(f"inputs must have shape (n, 2) = ({t.size}, 2) [dr, da], got {u.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
        raise DataError("time grid or inputs contain NaN or inf")
    steps = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    if dt <= 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise DataError(f"time grid must be strictly increasing and uniform (tolerance 1e-6 dt); "
                        f"steps range {steps.min():g}..{steps.max():g} s")
    return float(dt)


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
            "control point with zero passing height? regularise it with a finite passing height h)")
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


def _normalise_case(case) -> str:
    name = str(case).strip().upper()
    if name not in CASES:
        raise ModelError(f"unknown case {case!r}; expected one of {', '.join(CASES)}")
    return name


def _default_forms(aircraft) -> UnsteadyForms:
    from bayeslat.aero.indicial import unsteady_forms  # lazy: the simulator imports without it

    return unsteady_forms(aircraft, kind="fitted")


def simulate(aircraft, t, u, *, case: str = "III", forms: UnsteadyForms | None = None,
             ay: str = "side_force", fin_buildup: bool = False, x0=None,
             substeps: int = 4, extrapolate: bool = True) -> np.ndarray:
    """Simulate the lateral response to inputs ``u`` on the uniform time grid ``t``.

    Parameters
    ----------
    aircraft : Aircraft or str
        The airplane (or a built-in name / TOML path).
    t : array_like
        Uniform time grid, s.
    u : array_like
        Inputs ``(n, 2)`` = [dr, da] in rad, taken as linear between samples.
    case : {"I", "II", "III"}
        Unsteady model: I full Duhamel terms, II steady vortex terms only, III none.
    forms : UnsteadyForms, optional
        Indicial functions for cases I and II (and the fin build-up); by default
        ``bayeslat.aero.indicial.unsteady_forms(aircraft, kind="fitted")``. The simulator only
        calls them (and reads their steady values).
    ay : {"side_force", "kinematic"}
        a_y output: q S CY/(m g), or (U/g)(beta' - sin(alpha0) p + cos(alpha0) r) - cos(theta0) phi.
    fin_buildup : bool
        Add the fin side-force build-up (the paper's Eq. 4, ``forms.fin_buildup``).
    x0 : array_like, optional
        Initial state [beta, p, r, phi] at t[0] (a jump from trim; see module doc).
    substeps : int
        Sub-steps per sample interval for the Duhamel scheme (case I, fin build-up);
        the quasi-steady models are exact on ``t`` and ignore it.
    extrapolate : bool
        Richardson-extrapolate the Duhamel scheme from ``substeps`` and ``2 * substeps``
        ((4 z_fine - z_coarse)/3: fourth order instead of second).

    Returns
    -------
    numpy.ndarray
        Outputs ``(n, 5)`` = [beta, p, r, phi, ay] in rad, rad/s, rad/s, rad, g.
    """
    from bayeslat.aircraft import load_aircraft

    aircraft = load_aircraft(aircraft)
    case = _normalise_case(case)
    if ay not in AY_FORMS:
        raise ModelError(f"unknown a_y form {ay!r}; expected one of {', '.join(AY_FORMS)}")
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    dt = _check_grid(t, u)
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float).reshape(4)
    if int(substeps) != substeps or substeps < 1:
        raise ModelError(f"substeps = {substeps}: expected a positive integer")
    ss = state_space(aircraft)
    if case == "III" and not fin_buildup:
        x = _foh_run(ss.A, ss.B, dt, u, x0)
        return np.column_stack((x, ss.ay(x, u, np.zeros((t.size, 3)), ay)))

    aircraft.require(*_TAIL_KEYS)
    if forms is None:
        forms = _default_forms(aircraft)
    if fin_buildup and forms.fin_buildup is None:
        raise ModelError("fin_buildup=True but the unsteady forms have no fin_buildup (the paper's Eq. 4)")
    fin_arm = np.array([1.0, aircraft.z_v / aircraft.b, -aircraft.l_v / aircraft.b])
    tail_arm = np.array([0.0, -(aircraft.S_t / aircraft.S) * (aircraft.ybar_t / aircraft.b) * aircraft.a_t, 0.0])
    fin_area = aircraft.S_v / aircraft.S
    b_increments = ss.E @ np.column_stack((fin_arm, tail_arm))  # x' per unit [dCY_fin, eps]
    b_all = np.column_stack((ss.B, b_increments))

    if case == "II" and not fin_buildup:
        sigma2 = steady_value(forms.sidewash_aileron) * u[:, 1]
        eps = steady_value(forms.downwash_aileron) * u[:, 1]
        f_fin = -fin_area * aircraft.a_v * sigma2
        v = np.column_stack((u, f_fin, eps))
        x = _foh_run(ss.A, b_all, dt, v, x0)
        w = np.outer(f_fin, fin_arm) + np.outer(eps, tail_arm)
        return np.column_stack((x, ss.ay(x, u, w, ay)))

    def run(sub: int) -> np.ndarray:
        h = dt / sub
        tf = t[0] + h * np.arange((t.size - 1) * sub + 1)
        uf = np.column_stack([np.interp(tf, t, u[:, i]) for i in range(2)])
        x, f_fin, eps = _duhamel_run(ss, b_all, h, tf, uf, x0, case, forms, fin_buildup,
                                     fin_area, aircraft.a_v)
        return np.column_stack((x, f_fin, eps))[::sub]

    solution = run(int(substeps))
    if extrapolate:  # Richardson: the scheme's error is c h^2 + O(h^4)
        solution = (4 * run(2 * int(substeps)) - solution) / 3
    x, f_fin, eps = solution[:, :4], solution[:, 4], solution[:, 5]
    w = np.outer(f_fin, fin_arm) + np.outer(eps, tail_arm)
    return np.column_stack((x, ss.ay(x, u, w, ay)))


def _foh_run(A, B, h, v, x0):
    """Exact first-order-hold recursion of x' = A x + B v; returns the states."""
    phi, g0, g1 = foh_discretise(A, B, h)
    forcing = v[:-1] @ g0.T + v[1:] @ g1.T
    x = np.empty((v.shape[0], A.shape[0]))
    x[0] = x0
    for n in range(1, v.shape[0]):
        x[n] = phi @ x[n - 1] + forcing[n - 1]
    return x


def _duhamel_run(ss, b_all, h, tf, uf, x0, case, forms, fin_buildup, fin_area, a_v):
    """March the unsteady equations on the fine grid; returns x, dCY_fin and eps at nodes."""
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

    phi, g0, g1 = foh_discretise(ss.A, b_all, h)
    g_fin = g1[:, 2]
    known = uf[:-1] @ g0[:, :2].T + uf[1:] @ g1[:, :2].T + np.outer(eps[:-1], g0[:, 3]) + np.outer(eps[1:], g1[:, 3])

    x = np.empty((n_steps + 1, 4))
    f_fin = np.empty(n_steps + 1)
    d_beta = np.empty(n_steps)
    d_alpha = np.empty(n_steps)
    x[0] = x0
    beta0 = x0[0]
    s1 = sidewash.node[0] * beta0
    alpha_jump = (1 + ss_beta) * beta0 + s1 + sigma2[0]
    alpha_prev = alpha_jump
    f_fin[0] = fin_area * (-a_v * (s1 + sigma2[0]) + buildup.node[0] * alpha_jump)
    w0, b0 = sidewash.bar[0], buildup.bar[0]
    gain_alpha = 1 + ss_beta + w0
    coef = fin_area * (-a_v * w0 + b0 * gain_alpha)
    solve = 1.0 / (1.0 - g_fin[0] * coef)
    for n in range(1, n_steps + 1):
        beta_prev = x[n - 1, 0]
        hist1 = -w0 * beta_prev + sidewash.history(n, d_beta) + sidewash.node[n] * beta0
        rest_alpha = hist1 + sigma2[n]
        hist_b = buildup.history(n, d_alpha) + buildup.node[n] * alpha_jump
        rest = fin_area * (-a_v * rest_alpha + b0 * (rest_alpha - alpha_prev) + hist_b)
        rhs = phi @ x[n - 1] + g0[:, 2] * f_fin[n - 1] + known[n - 1] + g_fin * rest
        beta = rhs[0] * solve
        f_fin[n] = coef * beta + rest
        x[n] = rhs + g_fin * (coef * beta)
        alpha = gain_alpha * beta + rest_alpha
        d_beta[n - 1] = beta - beta_prev
        d_alpha[n - 1] = alpha - alpha_prev
        alpha_prev = alpha
    return x, f_fin, eps


def add_noise(z, fraction: float, rng_or_seed=0) -> np.ndarray:
    """Add Gaussian white noise of std ``fraction`` x RMS of each channel (column).

    The RMS is sqrt(mean(z^2)) of the noise-free channel (about zero, not about its
    mean), so "5 % noise" is ``fraction=0.05``. ``rng_or_seed`` is a
    :class:`numpy.random.Generator` or a seed; no global random state is used.

    Parameters
    ----------
    z : array_like
        Noise-free outputs ``(n, k)``.
    fraction : float
        Noise std as a fraction of each channel's RMS (>= 0).
    rng_or_seed : numpy.random.Generator or int
        Random source.

    Returns
    -------
    numpy.ndarray
        A noisy copy of ``z``.
    """
    z = np.asarray(z, dtype=float)
    if not fraction >= 0:
        raise ModelError(f"noise fraction {fraction}: expected >= 0 (e.g. 0.05 for 5 %)")
    rng = np.random.default_rng(rng_or_seed)
    rms = np.sqrt(np.mean(z**2, axis=0))
    return z + rng.standard_normal(z.shape) * (fraction * rms)


def simulate_flight(aircraft, *, input: str = "paper", case: str = "I", noise: float = 0.0,
                    seed: int = 0, duration: float = 30.0, dt: float = 0.02,
                    forms: UnsteadyForms | None = None, ay: str = "side_force",
                    fin_buildup: bool = False, **input_kw) -> FlightData:
    """Simulate one maneuver: input form, response, optional noise, as :class:`FlightData`.

    Parameters
    ----------
    aircraft : Aircraft or str
        The airplane (or a built-in name / TOML path).
    input : str
        Input form (``bayeslat.sim.inputs.INPUT_FORMS``).
    case : {"I", "II", "III"}
        Unsteady model of the simulated "truth".
    noise : float
        Output noise std as a fraction of each channel's RMS (:func:`add_noise`).
    seed : int
        Seed of the noise.
    duration, dt : float
        Record length and sample interval, s (samples at 0, dt, ..., duration).
    forms : UnsteadyForms, optional
        Indicial functions (default: the fitted forms of ``bayeslat.aero.indicial``).
    ay : {"side_force", "kinematic"}
        a_y output form.
    fin_buildup : bool
        Include the fin side-force build-up.
    **input_kw
        Parameters of the input form.

    Returns
    -------
    FlightData
        Outputs, inputs and metadata (aircraft, case, input, noise, seed, dt, duration,
        ay_form, fin_buildup, U and the input parameters as ``input_<name>``).
    """
    from bayeslat.aircraft import load_aircraft

    aircraft = load_aircraft(aircraft)
    case = _normalise_case(case)
    if not (duration > 0 and dt > 0 and duration / dt >= 2):
        raise ModelError(f"duration {duration} s and dt {dt} s: expected positive values, duration >= 2 dt")
    n = int(round(duration / dt)) + 1
    t = dt * np.arange(n)
    u = make_input(input, t, **input_kw)
    z = simulate(aircraft, t, u, case=case, forms=forms, ay=ay, fin_buildup=fin_buildup)
    if noise > 0:
        z = add_noise(z, noise, seed)
    metadata = {
        "input_hold": "linear between samples (first-order hold)",
        "aircraft": aircraft.name, "case": case, "input": input, "noise": float(noise),
        "seed": int(seed), "dt": float(dt), "duration": float(t[-1]), "ay_form": ay,
        "fin_buildup": bool(fin_buildup), "U": float(aircraft.U),
    }
    metadata.update({f"input_{k}": (v if np.isscalar(v) else str(tuple(v))) for k, v in input_kw.items()})
    return FlightData(
        t=t, outputs=z, inputs=u, metadata=metadata,
        source=f"simulated by bayeslat.sim.simulate ({aircraft.name}, case {case}, input {input}, noise {noise})",
    )
