"""Time-domain simulation of the lateral equations with unsteady (Duhamel) aerodynamics.

This is the package's second, independent implementation of the lateral model: it
builds its state equations from the aircraft data and integrates them in time, with the
unsteady terms as Duhamel convolutions of the indicial functions (the paper's Eqs. 5-9). It
does not use the frequency-domain model (``bayeslat.model.lateral``), which is tested against it.

Equations (SI; x = [beta, p, r, phi], u = [dr, da], w = [dCY, dCl, dCn] increments;
disturbances beta_g, p_g, r_g (gusts) and w_p, w_r (process noise), zero unless given)::

    beta' = (qS/(mU)) CY + sin(alpha0) p - cos(alpha0) r + (g cos(theta0)/U) phi
    Ix p' - Ixz r' = q S b Cl + Ix w_p,   Iz r' - Ixz p' = q S b Cn + Iz w_r
    phi' = p + tan(theta0) r
    CY = Cyb (beta + beta_g) + (Cyp (p + p_g) + Cyr (r + r_g)) b/(2U) + Cydr dr + Cyda da + dCY

(Cl, Cn alike). The gusts change the air-relative motion, so every aerodynamic term sees
them (the unsteady sidewash and the fin angle too, below) and the kinematic terms do
not; the process noise is an angular acceleration (rad/s^2) of the roll or yaw equation
before the Ixz coupling is solved. Outputs: the vane reads beta + beta_g, the gyros and
phi the inertial states, a_y = qS CY/(m g) with the gust in CY ("side_force") or
(U/g)(beta' - sin(alpha0) p + cos(alpha0) r) - cos(theta0) phi ("kinematic").
Random disturbances come from :mod:`bayeslat.sim.turbulence`.

Unsteady increments, with fin force dCY_fin and sidewash/downwash convolutions
sigma1 = int d_sigma1(t-tau) beta_a'(tau) dtau of the aerodynamic sideslip
beta_a = beta + beta_g, sigma2 and eps (input da)::

    dCY_fin = -(S_v/S) a_v [(sigma1 - ss_beta beta_a) + sigma2] (+ fin build-up term)
    dCY = dCY_fin,  dCl = (z_v/b) dCY_fin - (S_t/S)(ybar_t/b) a_t eps,  dCn = -(l_v/b) dCY_fin

Case I uses the full indicial functions, case II their steady values (sigma1 = ss_beta
beta_a, sigma2 = ss_sigma_da da, eps = ss_eps da), case III no increments.

The optional fin build-up (the paper's Eq. 4) adds (S_v/S) int [dC_y(t-tau) + a_v] alpha_f'(tau)
dtau to dCY_fin, the increment of the build-up fin force over the quasi-steady one, with
alpha_f = beta_a + sigma1 + sigma2 as defined in the chosen case (case III: sigma1 =
ss_beta beta_a, sigma2 = 0) and a_v the aircraft's fin lift slope.

History: the airplane is at trim (zero perturbation, zero input) for t < 0, so an
initial state ``x0``, a nonzero first input or a gust's first value is a jump at t = 0
that the convolutions see (sigma1(0+) = d_sigma1(0) beta_a(0)). This matches the
Laplace-domain model, where sigma1(s) = s L{d_sigma1}(s) beta_a(s). A random gust is
stationary from t = 0, the airplane is not: its response starts with a transient.

Numerics
--------
- Inputs and disturbances are linear between samples; the disturbances are extra input
  columns of the same equations.
- Quasi-steady models (case III, case II; no fin build-up): exact discretisation of the
  linear equations under a first-order hold of the inputs: one matrix exponential of the
  augmented matrix, then a recursion. Exact to round-off on the given grid.
- Case I (and fin build-up): the rigid-body part keeps the exact first-order-hold step,
  and the increments w(t) are held piecewise linear between the nodes of a grid
  ``substeps`` times finer than ``t``; the convolutions are product integrals, exact for
  piecewise-linear beta_a, alpha_f and da (:mod:`bayeslat.sim.duhamel`). Inputs and
  disturbances are interpolated linearly from ``t`` onto that grid, so both grids of the
  extrapolation below see the same continuous signals.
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
from typing import Mapping, Sequence

import numpy as np
from scipy.linalg import expm

from bayeslat.aircraft import load_aircraft
from bayeslat.errors import DataError, ModelError
from bayeslat.data.record import FlightData
from bayeslat.aero.forms import UnsteadyForms, steady_value
from bayeslat.names import AY_FORMS, CASES, DISTURBANCES
from bayeslat.sim.duhamel import duhamel_run
from bayeslat.sim.inputs import make_input
from bayeslat.sim.turbulence import Turbulence, histories

_TAIL_KEYS = ("S_v", "a_v", "z_v", "l_v", "S_t", "ybar_t", "a_t")
_BETA_GUST = DISTURBANCES.index("beta_gust")


@dataclass(frozen=True)
class StateSpace:
    """The quasi-steady lateral equations x' = A x + B u + E w + Bd d, and the side force.

    ``E`` maps the coefficient increments w = [dCY, dCl, dCn] into x', ``Bd`` the
    disturbances d (columns in the order of :data:`bayeslat.names.DISTURBANCES`).
    ``cy_x``, ``cy_u``, ``cy_d`` give the quasi-steady CY = cy_x x + cy_u u + cy_d d;
    ``ay_per_cy`` = qS/(m g) converts CY to a_y in g. ``U``, ``g``, ``alpha0``,
    ``theta0`` are for the kinematic a_y.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    Bd: np.ndarray
    cy_x: np.ndarray
    cy_u: np.ndarray
    cy_d: np.ndarray
    ay_per_cy: float
    U: float
    g: float
    alpha0: float
    theta0: float

    def ay(self, x: np.ndarray, u: np.ndarray, w: np.ndarray, form: str,
           d: np.ndarray | None = None) -> np.ndarray:
        """a_y in g at samples (rows) of state, input, increments (and disturbances)."""
        if form == "side_force":
            cy = x @ self.cy_x + u @ self.cy_u + w[:, 0]
            return self.ay_per_cy * (cy if d is None else cy + d @ self.cy_d)
        beta_dot = x @ self.A[0] + u @ self.B[0] + w @ self.E[0]
        if d is not None:
            beta_dot = beta_dot + d @ self.Bd[0]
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
    # disturbance columns of M x' (a gust: its state's aerodynamic column; process noise:
    # the inertia times a unit angular acceleration) and of CY
    forcing_d = np.zeros((4, len(DISTURBANCES)))
    cy_d = np.zeros(len(DISTURBANCES))
    for k, name in enumerate(DISTURBANCES):
        state, kind = name.split("_")
        col = ("beta", "p", "r").index(state)
        if kind == "gust":
            forcing_d[:, k] = Q @ coeff_x[:, col]
            cy_d[k] = coeff_x[0, col]
        else:
            forcing_d[col, k] = M[col, col]
    return StateSpace(
        A=np.linalg.solve(M, Q @ coeff_x + kinematics),
        B=np.linalg.solve(M, Q @ coeff_u),
        E=np.linalg.solve(M, Q),
        Bd=np.linalg.solve(M, forcing_d),
        cy_x=coeff_x[0], cy_u=coeff_u[0], cy_d=cy_d, ay_per_cy=q * S / (m * g),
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
             substeps: int = 4, extrapolate: bool = True,
             disturbances: Sequence[Turbulence] | Mapping[str, np.ndarray] = (),
             seed: int | np.random.SeedSequence = 0, return_disturbances: bool = False):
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
    disturbances : sequence of Turbulence, or mapping of str to array_like
        Unmeasured disturbances (:data:`bayeslat.names.DISTURBANCES`; see module doc):
        random ones as :class:`bayeslat.sim.turbulence.Turbulence` specifications drawn
        with ``seed``, or given time histories ``(n,)`` on ``t`` by channel, in rad,
        rad/s or rad/s^2, taken as linear between samples. A channel that is zero
        throughout leaves the result exactly as without it.
    seed : int or numpy.random.SeedSequence
        Seed of the random disturbances (:func:`bayeslat.sim.turbulence.histories`).
    return_disturbances : bool
        Also return the disturbances' time histories.

    Returns
    -------
    numpy.ndarray
        Outputs ``(n, 5)`` = [beta, p, r, phi, ay] in rad, rad/s, rad/s, rad, g.
    dict of str to numpy.ndarray
        With ``return_disturbances``: each requested channel's time history ``(n,)``.
    """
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
    given = _disturbance_histories(disturbances, t, float(aircraft.U), seed)
    z = _simulate(aircraft, t, u, dt, given, case=case, forms=forms, ay=ay,
                  fin_buildup=fin_buildup, x0=x0, substeps=int(substeps), extrapolate=extrapolate)
    return (z, given) if return_disturbances else z


def _disturbance_histories(disturbances, t, U, seed) -> dict[str, np.ndarray]:
    """The disturbances as time histories on ``t``, by channel (drawn or checked)."""
    if not isinstance(disturbances, Mapping):
        return histories(tuple(disturbances), t, U, seed)
    out = {}
    for name, values in disturbances.items():
        if name not in DISTURBANCES:
            raise ModelError(f"unknown disturbance channel {name!r}; expected one of "
                             f"{', '.join(DISTURBANCES)}")
        values = np.asarray(values, dtype=float)
        if values.shape != t.shape or not np.all(np.isfinite(values)):
            raise DataError(f"disturbance {name}: expected {t.size} finite samples on the time "
                            f"grid, got shape {values.shape}")
        out[name] = values
    return out


def _simulate(aircraft, t, u, dt, given, *, case, forms, ay, fin_buildup, x0, substeps,
              extrapolate) -> np.ndarray:
    """The outputs for checked arguments; ``given`` the disturbances by channel."""
    ss = state_space(aircraft)
    d = np.zeros((t.size, len(DISTURBANCES)))
    for name, values in given.items():
        d[:, DISTURBANCES.index(name)] = values
    active = np.flatnonzero(np.any(d != 0, axis=0))   # zero channels: not even round-off
    d_on, bd_on = d[:, active], ss.Bd[:, active]
    d = d if active.size else None

    def outputs(x, w):
        z = np.column_stack((x, ss.ay(x, u, w, ay, d)))
        if d is not None:
            z[:, 0] += d[:, _BETA_GUST]          # the vane reads beta + beta_g
        return z

    if case == "III" and not fin_buildup:
        x = _foh_run(ss.A, np.column_stack((ss.B, bd_on)), dt, np.column_stack((u, d_on)), x0)
        return outputs(x, np.zeros((t.size, 3)))

    aircraft.require(*_TAIL_KEYS)
    if forms is None:
        forms = _default_forms(aircraft)
    if fin_buildup and forms.fin_buildup is None:
        raise ModelError("fin_buildup=True but the unsteady forms have no fin_buildup (the paper's Eq. 4)")
    fin_arm = np.array([1.0, aircraft.z_v / aircraft.b, -aircraft.l_v / aircraft.b])
    tail_arm = np.array([0.0, -(aircraft.S_t / aircraft.S) * (aircraft.ybar_t / aircraft.b) * aircraft.a_t, 0.0])
    fin_area = aircraft.S_v / aircraft.S
    b_increments = ss.E @ np.column_stack((fin_arm, tail_arm))  # x' per unit [dCY_fin, eps]
    b_all = np.column_stack((ss.B, b_increments, bd_on))        # [dr, da, dCY_fin, eps, d...]

    if case == "II" and not fin_buildup:
        sigma2 = steady_value(forms.sidewash_aileron) * u[:, 1]
        eps = steady_value(forms.downwash_aileron) * u[:, 1]
        f_fin = -fin_area * aircraft.a_v * sigma2
        x = _foh_run(ss.A, b_all, dt, np.column_stack((u, f_fin, eps, d_on)), x0)
        return outputs(x, np.outer(f_fin, fin_arm) + np.outer(eps, tail_arm))

    beta_gust = np.zeros((t.size, 1)) if d is None else d[:, [_BETA_GUST]]

    def run(sub: int) -> np.ndarray:
        h = dt / sub
        tf = t[0] + h * np.arange((t.size - 1) * sub + 1)

        def fine(v):
            out = np.empty((tf.size, v.shape[1]))
            for i in range(v.shape[1]):
                out[:, i] = np.interp(tf, t, v[:, i])
            return out

        phi, g0, g1 = foh_discretise(ss.A, b_all, h)
        x, f_fin, eps = duhamel_run(phi, g0, g1, tf, fine(u), fine(d_on),
                                    fine(beta_gust)[:, 0], x0, case=case, forms=forms,
                                    fin_buildup=fin_buildup, fin_area=fin_area, a_v=aircraft.a_v)
        return np.column_stack((x, f_fin, eps))[::sub]

    solution = run(substeps)
    if extrapolate:  # Richardson: the scheme's error is c h^2 + O(h^4)
        solution = (4 * run(2 * substeps) - solution) / 3
    x, f_fin, eps = solution[:, :4], solution[:, 4], solution[:, 5]
    return outputs(x, np.outer(f_fin, fin_arm) + np.outer(eps, tail_arm))


def _foh_run(A, B, h, v, x0):
    """Exact first-order-hold recursion of x' = A x + B v; returns the states."""
    phi, g0, g1 = foh_discretise(A, B, h)
    forcing = v[:-1] @ g0.T + v[1:] @ g1.T
    x = np.empty((v.shape[0], A.shape[0]))
    x[0] = x0
    for n in range(1, v.shape[0]):
        x[n] = phi @ x[n - 1] + forcing[n - 1]
    return x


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
                    fin_buildup: bool = False, turbulence: Sequence[Turbulence] = (),
                    turbulence_seed: int = 0, keep_disturbances: bool = False,
                    **input_kw) -> FlightData:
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
    turbulence : sequence of Turbulence
        Random gusts and process noise (:mod:`bayeslat.sim.turbulence`).
    turbulence_seed : int
        Seed of the turbulence (independent of the noise's ``seed``).
    keep_disturbances : bool
        Keep the disturbances' time histories as extra channels named by channel.
    **input_kw
        Parameters of the input form.

    Returns
    -------
    FlightData
        Outputs, inputs and metadata (aircraft, case, input, noise, seed, dt, duration,
        ay_form, fin_buildup, U and the input parameters as ``input_<name>``; with
        turbulence its channels as ``turbulence``, ``turbulence_seed`` and per channel
        ``turbulence_<channel>_spectrum``, ``_sigma_<unit>``, ``_tau_s`` and ``_L_m``).
    """
    aircraft = load_aircraft(aircraft)
    case = _normalise_case(case)
    if not (duration > 0 and dt > 0 and duration / dt >= 2):
        raise ModelError(f"duration {duration} s and dt {dt} s: expected positive values, duration >= 2 dt")
    n = int(round(duration / dt)) + 1
    t = dt * np.arange(n)
    u = make_input(input, t, **input_kw)
    turbulence = tuple(turbulence)
    z, given = simulate(aircraft, t, u, case=case, forms=forms, ay=ay, fin_buildup=fin_buildup,
                        disturbances=turbulence, seed=turbulence_seed, return_disturbances=True)
    if noise > 0:
        z = add_noise(z, noise, seed)
    metadata = {
        "input_hold": "linear between samples (first-order hold)",
        "aircraft": aircraft.name, "case": case, "input": input, "noise": float(noise),
        "seed": int(seed), "dt": float(dt), "duration": float(t[-1]), "ay_form": ay,
        "fin_buildup": bool(fin_buildup), "U": float(aircraft.U),
    }
    metadata.update({f"input_{k}": (v if np.isscalar(v) else str(tuple(v))) for k, v in input_kw.items()})
    if turbulence:
        metadata["turbulence"] = ",".join(item.channel for item in turbulence)
        metadata["turbulence_seed"] = int(turbulence_seed)
        for item in turbulence:
            metadata.update(item.metadata(float(aircraft.U)))
    described = f", turbulence {metadata['turbulence']}" if turbulence else ""
    return FlightData(
        t=t, outputs=z, inputs=u, metadata=metadata,
        extra=given if keep_disturbances else {},
        source=f"simulated by bayeslat.sim.simulate ({aircraft.name}, case {case}, input {input}, "
               f"noise {noise}{described})",
    )
