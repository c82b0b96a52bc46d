"""The "exact" indicial responses of the seed's vortex systems, and the fit of Eqs. 1-4.

Exact responses (Biot-Savart, :mod:`bayeslat.aero.vortex`), for a unit step at t = 0:

- ``sigma_beta``: sidewash at the fin a.c. R3 for a unit step in sideslip (d_sigma1);
- ``sigma_aileron``: sidewash at R3 for a unit step in aileron (d_sigma2);
- ``eps_aileron``: downwash at the left stabilator a.c. R1 for a unit step in aileron
  (d_eps, alpha_delta included; R2 sees exactly its negative).

Steady values (spec 3.1): (d sigma/d beta)_ss and (d eps/d alpha)_ss from the DATCOM-type
formulas (:func:`sidewash_gradient_datcom`, :func:`downwash_gradient_datcom`), (d sigma /
d delta_a)_ss from the Biot-Savart steady state. The raw Biot-Savart responses are made to
end on those values (docs/vortex.md):

- d_eps: multiplied by (d eps/d alpha)_ss alpha_delta / eps_BS(inf) (the seed's "ensuring
  its correctness at the known steady-state conditions");
- d_sigma1 = BS(t) + (ss - BS(inf)) g(t): the whole Biot-Savart response BS is kept, and
  what the wing-only vortex model lacks against the DATCOM value (fuselage sidewash,
  wing-body interference) is added with the build-up g(t) of the trimmed wing's own
  sidewash (its wake turning with beta), normalised to end at 1. For Lambda = 0, BS = BS(inf)
  g and this is the seed's plain rescaling, ss BS(t)/BS(inf). For a swept wing the
  antisymmetric circulation change adds a large steady sidewash of the other sign and a
  starting-vortex transient; a plain rescaling would then flip them (navion-sweep30:
  BS(inf) = -0.083 against DATCOM +0.064) or blow them up (at the sweep where BS(inf)
  crosses zero); this correction never divides by a quantity that can vanish;
- d_sigma2: as computed (its steady value defines (d sigma/d delta_a)_ss).

Fits (:func:`fit_indicial`) of the forms of :mod:`bayeslat.aero.forms` (dimensionless in
tau = 2 u t / c_r) by ``scipy.optimize.least_squares`` with bounds and several seeded
starts, excluding tau < ``tau_near`` ("the region very near to the origin") and, for
Eq. 3, a few core radii of wake travel around the instant the starting vortex passes
under R1. ``python -m bayeslat.aero.indicial`` prints the table of fit quality.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np
from scipy.optimize import least_squares

from bayeslat.aircraft import Aircraft, load_aircraft
from bayeslat.errors import ModelError
from bayeslat.aero.forms import (
    DownwashAileronForm,
    FinBuildupForm,
    SampledIndicial,
    SidewashAileronForm,
    SidewashBetaForm,
    UnsteadyForms,
)
from bayeslat.aero.vortex import VortexGeometry, aileron_system, horseshoe_system, wake_length

__all__ = [
    "DEFAULT_CORE_FRACTION",
    "SEED_TABLE2_CYDA_OFFSET",
    "ExactResponses",
    "FitResult",
    "aileron_sidewash_offset",
    "aileron_vortex_offsets",
    "calibrate_aileron_effectiveness",
    "default_core_radius",
    "downwash_gradient_datcom",
    "exact_responses",
    "fin_buildup_form",
    "fit_indicial",
    "fit_time_grid",
    "sampled_time_grid",
    "sidewash_gradient_datcom",
    "steady_values",
    "unsteady_forms",
]

#: Vortex core radius as a fraction of the mean aerodynamic chord (docs/vortex.md).
DEFAULT_CORE_FRACTION = 0.05
#: Seed Table 2: C''yda = Cyda - k8 a_v (d sigma/d delta_a)_ss = -0.1209 with Cyda = 0.
SEED_TABLE2_CYDA_OFFSET = 0.1209
#: Sideslip step for the central difference d sigma / d beta of the wake geometry, rad.
_BETA_STEP = 1e-4
#: Default number of least-squares starts and their seed.
_N_STARTS = 8
_SEED = 0

_RESPONSES = ("sigma_beta", "sigma_aileron", "eps_aileron")
#: Frequencies of the frequency-domain comparison of exact and fitted forms, rad/s.
_OMEGA_COMPARE = tuple(np.linspace(0.1, 10.0, 100))


def _aircraft(ac: Aircraft | str) -> Aircraft:
    return ac if isinstance(ac, Aircraft) else load_aircraft(ac)


def default_core_radius(aircraft: Aircraft) -> float:
    """Vortex core radius used unless one is given: 0.05 of the MAC, m."""
    return DEFAULT_CORE_FRACTION * aircraft.cbar


# --------------------------------------------------------------------- steady values
def sidewash_gradient_datcom(aircraft: Aircraft) -> float:
    """(d sigma / d beta)_ss from the DATCOM-type wing-body sidewash formula (spec 3.1).

    (1 + d sigma/d beta) eta_v = 0.724 + 3.06 (S_v/S) / (1 + cos Lambda) + 0.4 z_w/d + 0.009 A,
    Lambda the wing quarter-chord sweep, z_w the fuselage centreline to wing-root quarter
    chord distance (positive, wing below), d the maximum fuselage depth, A = b^2/S.
    """
    ac = _aircraft(aircraft)
    ac.require("S_v", "eta_v", "z_w", "d")
    sweep = ac.sweep_qc if ac.has("sweep_qc") else 0.0
    aspect = ac.b**2 / ac.S
    product = (0.724 + 3.06 * (ac.S_v / ac.S) / (1 + math.cos(sweep))
               + 0.4 * ac.z_w / ac.d + 0.009 * aspect)
    return product / ac.eta_v - 1.0


def downwash_gradient_datcom(aircraft: Aircraft) -> float:
    """(d eps / d alpha)_ss from the DATCOM downwash formula (spec 3.1).

    d eps/d alpha = 4.44 [K_A K_lambda K_H sqrt(cos Lambda)]^1.19, K_A = 1/A - 1/(1 + A^1.7),
    K_lambda = (10 - 3 lambda)/7, K_H = (1 - |h_H|/b) / (2 l_H/b)^(1/3). A symmetric
    (whole-wing) gradient: the seed's one-panel (d eps/d alpha)_{l,ss} is only stood in
    for by it (docs/vortex.md compares the Biot-Savart one-panel value).
    """
    ac = _aircraft(aircraft)
    ac.require("c_root", "c_tip", "h_H", "l_H")
    sweep = ac.sweep_qc if ac.has("sweep_qc") else 0.0
    aspect = ac.b**2 / ac.S
    taper = ac.c_tip / ac.c_root
    k_a = 1 / aspect - 1 / (1 + aspect**1.7)
    k_lambda = (10 - 3 * taper) / 7
    k_h = (1 - abs(ac.h_H) / ac.b) / (2 * ac.l_H / ac.b) ** (1 / 3)
    return 4.44 * (k_a * k_lambda * k_h * math.sqrt(math.cos(sweep))) ** 1.19


# ------------------------------------------------------------------ raw Biot-Savart
def _raw_responses(ac: Aircraft, t: np.ndarray, core_radius: float,
                   core_model: str) -> dict[str, np.ndarray]:
    """Unscaled Biot-Savart responses on ``t`` (inf allowed): per rad of beta or delta_a."""
    geo = VortexGeometry.from_aircraft(ac)
    points = geo.control_points
    length = wake_length(ac, t)
    ac.require("CL")
    gamma0 = ac.S * ac.CL / (2 * ac.b)

    def sidewash(system, *kinds) -> np.ndarray:
        part = system.select(*kinds)
        return -part.induced_velocity(points[2:], core_radius, core_model)[..., 0, 1]

    def turned(beta):
        return horseshoe_system(geo, gamma0, gamma0, length,
                                (-math.cos(beta), -math.sin(beta), 0.0))

    # d/d beta of gamma0 cos^2(Lambda -/+ beta)/cos^2(Lambda) = +/- 2 gamma0 tan(Lambda)
    d_gamma = 2 * gamma0 * math.tan(geo.sweep)
    antisym = horseshoe_system(geo, -d_gamma, d_gamma, length, (-1.0, 0.0, 0.0))
    out = {}
    for name, kinds in (("growth", ("bound", "trailing")), ("starting", ("starting",))):
        sym = (sidewash(turned(_BETA_STEP), *kinds)
               - sidewash(turned(-_BETA_STEP), *kinds)) / (2 * _BETA_STEP)
        sweep = sidewash(antisym, *kinds)
        out[f"sigma_beta_symmetric_{name}"] = sym
        out[f"sigma_beta_sweep_{name}"] = sweep
        out[f"sigma_beta_{name}"] = sym + sweep
    aileron = aileron_system(ac, t, 1.0).induced_velocity(points, core_radius, core_model)
    out.update({"sigma_aileron": -aileron[..., 2, 1], "eps_aileron": aileron[..., 0, 2],
                "eps_aileron_right": aileron[..., 1, 2]})
    return out


def _steady_raw(ac: Aircraft, core_radius: float, core_model: str) -> dict[str, float]:
    raw = _raw_responses(ac, np.array([np.inf]), core_radius, core_model)
    return {k: float(v[0]) for k, v in raw.items()}


def steady_values(aircraft: Aircraft | str, core_radius: float | None = None,
                  core_model: str = "vatistas") -> dict[str, float]:
    """Steady values of the indicial responses and their Biot-Savart counterparts.

    Returns
    -------
    dict
        ``dsigma_dbeta`` (DATCOM), ``deps_dalpha`` (DATCOM, stands in for the one-panel
        (d eps/d alpha)_{l,ss}), ``dsigma_ddelta_a`` (Biot-Savart), ``alpha_delta``,
        ``eps_aileron`` = deps_dalpha * alpha_delta; and the raw Biot-Savart values
        ``bs_dsigma_dbeta`` (= ``bs_dsigma_dbeta_symmetric`` + ``bs_dsigma_dbeta_sweep``),
        ``bs_eps_aileron`` (downwash at R1 per rad of aileron) and
        ``bs_deps_dalpha_l`` = bs_eps_aileron / alpha_delta. All per rad.
    """
    ac = _aircraft(aircraft)
    rc = default_core_radius(ac) if core_radius is None else core_radius
    raw = _steady_raw(ac, rc, core_model)
    ac.require("alpha_delta")
    deps = downwash_gradient_datcom(ac)
    return {
        "dsigma_dbeta": sidewash_gradient_datcom(ac),
        "deps_dalpha": deps,
        "dsigma_ddelta_a": raw["sigma_aileron"],
        "alpha_delta": ac.alpha_delta,
        "eps_aileron": deps * ac.alpha_delta,
        "bs_dsigma_dbeta": raw["sigma_beta_growth"],
        "bs_dsigma_dbeta_symmetric": raw["sigma_beta_symmetric_growth"],
        "bs_dsigma_dbeta_sweep": raw["sigma_beta_sweep_growth"],
        "bs_eps_aileron": raw["eps_aileron"],
        "bs_deps_dalpha_l": raw["eps_aileron"] / ac.alpha_delta,
    }


def aileron_vortex_offsets(aircraft: Aircraft | str) -> dict[str, float]:
    """The steady aileron-vortex terms of the equivalent derivatives (seed Eq. 18).

    ``k8_av_dsigma_dda`` (C''yda = Cyda - it), ``k10_av_dsigma_dda`` and
    ``k9_at_deps_alpha_delta`` (C''lda = Clda - both), ``k11_av_dsigma_dda``
    (C''nda = Cnda + it).
    """
    ac = _aircraft(aircraft)
    ss = steady_values(ac)
    k = ac.constants()
    p2 = ac.a_v * ss["dsigma_ddelta_a"]
    return {
        "k8_av_dsigma_dda": k.k8 * p2,
        "k10_av_dsigma_dda": k.k10 * p2,
        "k11_av_dsigma_dda": k.k11 * p2,
        "k9_at_deps_alpha_delta": k.k9 * ac.a_t * ss["deps_dalpha"] * ss["alpha_delta"],
    }


def aileron_sidewash_offset(aircraft: Aircraft | str) -> float:
    """k8 a_v (d sigma / d delta_a)_ss: minus the aileron-vortex part of C''yda."""
    return aileron_vortex_offsets(aircraft)["k8_av_dsigma_dda"]


def calibrate_aileron_effectiveness(aircraft: Aircraft | str,
                                    target: float = SEED_TABLE2_CYDA_OFFSET) -> float:
    """C_L_delta_a (1/rad) that makes k8 a_v (d sigma/d delta_a)_ss equal ``target``.

    The aileron horseshoes' strength, hence (d sigma/d delta_a)_ss, is proportional to
    C_L_delta_a, so one Biot-Savart evaluation at C_L_delta_a = 1 fixes it. Default target:
    seed Table 2 (C''yda = -0.1209 with Cyda = 0).
    """
    ac = _aircraft(aircraft).with_values(CL_delta_a=1.0)
    return target / aileron_sidewash_offset(ac)


def fin_buildup_form(aircraft: Aircraft | str) -> FinBuildupForm:
    """Seed Eq. 4 with the one-term Wagner-type constants y, z of the aircraft file."""
    ac = _aircraft(aircraft)
    ac.require("a_v", "c_v", "buildup_y", "buildup_z")
    return FinBuildupForm(a_v=ac.a_v, y=ac.buildup_y, z=ac.buildup_z, c_v=ac.c_v, u=ac.U)


# ------------------------------------------------------------------ exact responses
def fit_time_grid(aircraft: Aircraft | str, dtau: float = 0.01, settle: float = 4.0) -> np.ndarray:
    """Uniform grid in tau for the fits: until the starting vortex is ``settle`` times as
    far behind the wing root as the farther tail control point. Times in s."""
    ac = _aircraft(aircraft)
    geo = VortexGeometry.from_aircraft(ac)
    reach = settle * max(geo.x_fin, geo.tail_passage_distance(), geo.x_tail)
    tau_end = 4 * reach / geo.c_root
    tau = np.linspace(0.0, tau_end, int(round(tau_end / dtau)) + 1)
    return tau * geo.c_root / (2 * ac.U)


def sampled_time_grid(aircraft: Aircraft | str, t_end: float = 60.0, n_tail: int = 400,
                      dtau: float = 0.01) -> np.ndarray:
    """The fit grid continued geometrically to ``t_end`` (s): for SampledIndicial forms.

    dtau = 0.01 resolves the starting vortex passing h_H under R1 (width ~4 h_H/c_r in tau)
    with ~50 samples; at t_end = 60 s the wake is ~1.6 km long and every response is
    within ~1e-6 of its steady value.
    """
    t_fit = fit_time_grid(aircraft, dtau=dtau)
    tail = np.geomspace(t_fit[-1], t_end, n_tail + 1)[1:]
    return np.concatenate([t_fit, tail])


@dataclass(frozen=True)
class ExactResponses:
    """The "exact" indicial responses of one airplane on a time grid (per rad of input).

    ``sigma_beta``, ``sigma_aileron``, ``eps_aileron`` (alpha_delta included) are scaled to
    the steady values in ``steady`` (:func:`steady_values`); ``raw`` holds the unscaled
    Biot-Savart parts and ``scale`` the factors applied (module docstring).
    """

    t: np.ndarray
    tau: np.ndarray
    sigma_beta: np.ndarray
    sigma_aileron: np.ndarray
    eps_aileron: np.ndarray
    steady: Mapping[str, float]
    raw: Mapping[str, np.ndarray]
    scale: Mapping[str, float]
    core_radius: float
    core_model: str

    def steady_value(self, response: str) -> float:
        """The t -> inf value of ``response`` ("sigma_beta", "sigma_aileron", "eps_aileron")."""
        key = {"sigma_beta": "dsigma_dbeta", "sigma_aileron": "dsigma_ddelta_a",
               "eps_aileron": "eps_aileron"}[response]
        return self.steady[key]


def exact_responses(aircraft: Aircraft | str, t=None, core_radius: float | None = None,
                    core_model: str = "vatistas") -> ExactResponses:
    """The scaled Biot-Savart indicial responses at times ``t`` (s; default the fit grid).

    Raises
    ------
    ModelError
        If the trimmed wing carries no lift (C_L = 0: the beta response is undefined) or
        the Biot-Savart steady downwash is zero.
    """
    ac = _aircraft(aircraft)
    t = fit_time_grid(ac) if t is None else np.asarray(t, dtype=float)
    if t.ndim != 1 or np.any(t < 0):
        raise ModelError("t must be a 1-D array of times >= 0 s")
    rc = default_core_radius(ac) if core_radius is None else float(core_radius)
    steady = steady_values(ac, rc, core_model)
    raw = _raw_responses(ac, t, rc, core_model)
    if steady["bs_dsigma_dbeta_symmetric"] <= 0 or steady["bs_eps_aileron"] == 0:
        raise ModelError(
            f"aircraft '{ac.name}': the Biot-Savart steady sidewash of the trimmed wing "
            f"({steady['bs_dsigma_dbeta_symmetric']:.3g}, C_L = {ac.CL}) must be > 0 and the "
            f"steady downwash ({steady['bs_eps_aileron']:.3g}) nonzero to scale the responses")
    added = steady["dsigma_dbeta"] - steady["bs_dsigma_dbeta"]
    build_up = raw["sigma_beta_symmetric_growth"] / steady["bs_dsigma_dbeta_symmetric"]
    k_eps = steady["eps_aileron"] / steady["bs_eps_aileron"]
    geo = VortexGeometry.from_aircraft(ac)
    return ExactResponses(
        t=t, tau=2 * ac.U * t / geo.c_root,
        sigma_beta=raw["sigma_beta_growth"] + raw["sigma_beta_starting"] + added * build_up,
        sigma_aileron=raw["sigma_aileron"],
        eps_aileron=k_eps * raw["eps_aileron"],
        steady=MappingProxyType(steady), raw=MappingProxyType(raw),
        scale=MappingProxyType({"sigma_beta_added": added, "eps_aileron": k_eps}),
        core_radius=rc, core_model=core_model)


# ------------------------------------------------------------------------ the fits
@dataclass(frozen=True)
class FitResult:
    """Fitted forms of seed Eqs. 1-4 and how well they follow the exact responses.

    ``quality[response]`` (response in "sigma_beta", "sigma_aileron", "eps_aileron") holds
    RMS and max errors in rad per rad of input over the whole record (``*_all``), outside
    the near-origin region tau < tau_near (``*_outside_near``) and over the fitted region
    (``*_fit``, for Eq. 3 also without the starting-vortex passage window); ``rel_*`` are
    the same divided by |steady value|; ``freq_max_error`` / ``freq_rel_error`` compare
    s L{exact} with s L{form} over ``omega`` (absolute, and divided by max |s L{exact}|)
    when :mod:`bayeslat.aero.transforms` is available. ``exact`` is the record fitted.
    """

    forms: UnsteadyForms
    quality: Mapping[str, Mapping[str, float]]
    exact: ExactResponses
    settings: Mapping[str, object] = field(default_factory=dict)


def _multistart(residual, x0, lower, upper, box_lo, box_hi, n_starts, rng, log_mask):
    """Best of least_squares runs from x0 and n_starts - 1 random points in the box."""
    starts = [np.asarray(x0, float)]
    for _ in range(n_starts - 1):
        u = rng.uniform(size=len(x0))
        lin = box_lo + u * (box_hi - box_lo)
        lo_pos, hi_pos = np.where(log_mask, box_lo, 1.0), np.where(log_mask, box_hi, 1.0)
        log = lo_pos * (hi_pos / lo_pos) ** u
        starts.append(np.where(log_mask, log, lin))
    best = None
    for x in starts:
        x = np.clip(x, lower + 1e-12 * (upper - lower), upper - 1e-12 * (upper - lower))
        res = least_squares(residual, x, bounds=(lower, upper), x_scale="jac",
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
        if best is None or res.cost < best.cost:
            best = res
    return best


def _errors(diff: np.ndarray, ss: float, masks: dict[str, np.ndarray]) -> dict[str, float]:
    out = {}
    for name, mask in masks.items():
        d = diff[mask]
        out[f"rms_{name}"] = float(np.sqrt(np.mean(d**2)))
        out[f"max_{name}"] = float(np.max(np.abs(d)))
    scale = abs(ss)
    for key in list(out):
        out[f"rel_{key}"] = out[key] / scale if scale > 0 else math.nan
    return out


def _fit_all(ac: Aircraft, core_radius, core_model, tau_near, passage_cores, n_starts, seed,
             omega) -> FitResult:
    geo = VortexGeometry.from_aircraft(ac)
    c_r, u = geo.c_root, ac.U
    exact = exact_responses(ac, None, core_radius, core_model)
    tau, t = exact.tau, exact.t
    rng = np.random.default_rng(seed)
    near = tau >= tau_near
    x_fin, h_fin = geo.x_fin / c_r, geo.h_fin / c_r

    # Eq. 1 ---------------------------------------------------------------
    ss1 = exact.steady_value("sigma_beta")
    swept = abs(math.tan(geo.sweep)) > 1e-12
    y1 = exact.sigma_beta
    scale1 = max(np.max(np.abs(y1)), 1e-12)

    def form1(p):
        if swept:
            D, E, F, G, H = p
        else:
            (D, E), F, G, H = p, 0.0, 0.0, 1.0
        return SidewashBetaForm(ss=ss1, D=D, E=E, F=F, G=G, H=H, sweep=geo.sweep,
                                x_fin=x_fin, h_fin=h_fin, c_r=c_r, u=u)

    e_guess = (1 / (4 * x_fin)) ** 2
    if swept:
        x0 = [1.0, e_guess, 0.0, 0.0, 1.0]
        lo = np.array([-50, 1e-6, -50, -x_fin, 0.02])
        hi = np.array([50, 10, 50, x_fin, 20])
        blo = np.array([-3, e_guess / 10, -1, -x_fin / 2, 0.2])
        bhi = np.array([3, e_guess * 10, 1, x_fin / 2, 5])
        logm = np.array([False, True, False, False, True])
    else:
        x0 = [1.0, e_guess]
        lo, hi = np.array([-50, 1e-6]), np.array([50, 10])
        blo, bhi = np.array([-3, e_guess / 10]), np.array([3, e_guess * 10])
        logm = np.array([False, True])
    res1 = _multistart(lambda p: (form1(p)(t[near]) - y1[near]) / scale1,
                       x0, lo, hi, blo, bhi, n_starts, rng, logm)
    f1 = form1(res1.x)

    # Eq. 2 ---------------------------------------------------------------
    ss2 = exact.steady_value("sigma_aileron")
    y2 = exact.sigma_aileron
    scale2 = max(np.max(np.abs(y2)), 1e-12)

    def form2(p):
        return SidewashAileronForm(ss=ss2, I=p[0], J=p[1], K=p[2], x_fin=x_fin, c_r=c_r, u=u)

    res2 = _multistart(lambda p: (form2(p)(t[near]) - y2[near]) / scale2,
                       [1.0, e_guess, 0.0], np.array([-50, 1e-6, -1]), np.array([50, 10, 10]),
                       np.array([0, e_guess / 10, 0]), np.array([3, e_guess * 10, 0.5]),
                       n_starts, rng, np.array([False, True, False]))
    f2 = form2(res2.x)

    # Eq. 3 ---------------------------------------------------------------
    ss3 = exact.steady["deps_dalpha"]
    alpha_delta = exact.steady["alpha_delta"]
    y3 = exact.eps_aileron
    scale3 = max(np.max(np.abs(y3)), 1e-12)
    passage = geo.tail_passage_distance() / c_r
    x_tail = passage + 1.0          # the form's pole sits at tau/4 = x_tail - 1
    h_pass = geo.h_tail / (c_r * math.cos(geo.sweep))
    window = 4 * passage_cores * exact.core_radius / c_r
    fit3 = near & (np.abs(tau - 4 * passage) > window)

    def form3(p):
        return DownwashAileronForm(ss=ss3, alpha_delta=alpha_delta, L=p[0], M=p[1], N=p[2],
                                   x_tail=x_tail, h_pass=h_pass, c_r=c_r, u=u)

    n_guess = 1 / (4 * passage)
    res3 = _multistart(lambda p: (form3(p)(t[fit3]) - y3[fit3]) / scale3,
                       [0.1, 0.5, n_guess], np.array([-20, -20, 1e-4]), np.array([20, 20, 20]),
                       np.array([-1, -1, n_guess / 10]), np.array([1, 2, n_guess * 10]),
                       n_starts, rng, np.array([False, False, True]))
    f3 = form3(res3.x)

    forms = UnsteadyForms(sidewash_beta=f1, sidewash_aileron=f2, downwash_aileron=f3,
                          fin_buildup=fin_buildup_form(ac) if ac.has("buildup_y") else None)
    whole = np.ones_like(tau, dtype=bool)
    masks = {"all": whole, "outside_near": near, "fit": near}
    quality = {
        "sigma_beta": _errors(f1(t) - y1, ss1, masks),
        "sigma_aileron": _errors(f2(t) - y2, ss2, masks),
        "eps_aileron": _errors(f3(t) - y3, ss3 * alpha_delta,
                               {"all": whole, "outside_near": near, "fit": fit3}),
    }
    for name, res in zip(_RESPONSES, (res1, res2, res3)):
        quality[name]["optimality"] = float(res.optimality)
    if omega is not None:
        _frequency_quality(ac, forms, quality, np.asarray(omega, float), exact.core_radius,
                           core_model)
    settings = {"tau_near": tau_near, "passage_cores": passage_cores, "n_starts": n_starts,
                "seed": seed, "core_radius": exact.core_radius, "core_model": core_model,
                "x_tail_form": x_tail, "h_pass": h_pass, "passage_window_tau": window}
    return FitResult(forms=forms, quality=MappingProxyType(quality), exact=exact,
                     settings=MappingProxyType(settings))


def _frequency_quality(ac, forms, quality, omega, core_radius, core_model) -> None:
    try:
        from bayeslat.aero.transforms import s_laplace
    except ImportError:  # transforms not built yet: no frequency-domain comparison
        return
    key = _key(ac, "exact", core_radius, core_model)
    if key not in _CACHE:
        _CACHE[key] = _sampled_forms(ac, core_radius, core_model)
    exact = _CACHE[key]
    pairs = zip(_RESPONSES, (forms.sidewash_beta, forms.sidewash_aileron, forms.downwash_aileron),
                (exact.sidewash_beta, exact.sidewash_aileron, exact.downwash_aileron))
    for name, fitted, sampled in pairs:
        ref = s_laplace(sampled, omega)
        err = np.abs(s_laplace(fitted, omega) - ref)
        quality[name]["freq_max_error"] = float(np.max(err))
        quality[name]["freq_rel_error"] = float(np.max(err) / np.max(np.abs(ref)))


def _sampled_forms(ac: Aircraft, core_radius, core_model) -> UnsteadyForms:
    t = sampled_time_grid(ac)
    ex = exact_responses(ac, t, core_radius, core_model)
    return UnsteadyForms(
        sidewash_beta=SampledIndicial(t=t, values=ex.sigma_beta,
                                      ss=ex.steady_value("sigma_beta")),
        sidewash_aileron=SampledIndicial(t=t, values=ex.sigma_aileron,
                                         ss=ex.steady_value("sigma_aileron")),
        downwash_aileron=SampledIndicial(t=t, values=ex.eps_aileron,
                                         ss=ex.steady_value("eps_aileron")),
        fin_buildup=fin_buildup_form(ac) if ac.has("buildup_y") else None)


_CACHE: dict[tuple, object] = {}


def _key(ac: Aircraft, *extra) -> tuple:
    values = tuple(sorted((k, q.value) for k, q in ac.values.items()))
    return (ac.name, values) + extra


def fit_indicial(aircraft: Aircraft | str, *, core_radius: float | None = None,
                 core_model: str = "vatistas", tau_near: float = 2.0,
                 passage_cores: float = 3.0, n_starts: int = _N_STARTS, seed: int = _SEED,
                 omega=_OMEGA_COMPARE) -> FitResult:
    """Fit seed Eqs. 1-3 to the exact responses (cached per aircraft and settings).

    Parameters
    ----------
    aircraft : Aircraft or str
    core_radius : float, optional
        Vortex core radius, m (default :func:`default_core_radius`).
    core_model : {"vatistas", "scully", "none"}
    tau_near : float
        Travel tau = 2ut/c_r below which the fits ignore the record (the seed's "region very
        near to the origin"): 2 means until the starting vortex is half a root chord behind
        the bound vortex, inside which a lifting line says little about a tail 2+ chords away.
    passage_cores : float
        Eq. 3 also ignores wake travel within this many core radii of the starting vortex's
        passage under R1.
    n_starts, seed : int
        Least-squares starts (the first is a physical guess, the rest drawn from a box with
        ``numpy.random.default_rng(seed)``).
    omega : array_like or None
        Frequencies (rad/s) of the frequency-domain comparison (default 100 points over
        [0.1, 10]); None skips it.

    Returns
    -------
    FitResult
    """
    ac = _aircraft(aircraft)
    omega_key = None if omega is None else tuple(np.asarray(omega, float).ravel())
    key = _key(ac, "fit", core_radius, core_model, tau_near, passage_cores, n_starts, seed,
               omega_key)
    if key not in _CACHE:
        _CACHE[key] = _fit_all(ac, core_radius, core_model, tau_near, passage_cores, n_starts,
                               seed, omega)
    return _CACHE[key]


def unsteady_forms(aircraft: Aircraft | str, kind: str = "fitted") -> UnsteadyForms:
    """The airplane's indicial functions for the lateral model (cached).

    ``kind="fitted"``: the forms of seed Eqs. 1-4 fitted by :func:`fit_indicial` (default
    settings). ``kind="exact"``: :class:`~bayeslat.aero.forms.SampledIndicial` objects of the
    exact responses on :func:`sampled_time_grid` (0 to 60 s, fine where the vortices pass
    the tail), with the same Eq. 4 fin build-up form.
    """
    ac = _aircraft(aircraft)
    if kind == "fitted":
        return fit_indicial(ac).forms
    if kind == "exact":
        rc = default_core_radius(ac)
        key = _key(ac, "exact", rc, "vatistas")
        if key not in _CACHE:
            _CACHE[key] = _sampled_forms(ac, rc, "vatistas")
        return _CACHE[key]
    raise ModelError(f"unsteady_forms: kind {kind!r} unknown; expected 'fitted' or 'exact'")


# --------------------------------------------------------------------------- report
def _report(names=("navion", "navion-sweep30")) -> str:
    lines = []
    for name in names:
        ac = load_aircraft(name)
        fit = fit_indicial(ac)
        ss = fit.exact.steady
        off = aileron_vortex_offsets(ac)
        geo = VortexGeometry.from_aircraft(ac)
        lines.append(f"== {name}: sweep {math.degrees(geo.sweep):.0f} deg, C_L_delta_a = "
                     f"{ac.CL_delta_a:.4f}/rad, core r_c = {fit.exact.core_radius:.4f} m ==")
        lines.append(
            f"steady: dsigma/dbeta = {ss['dsigma_dbeta']:+.4f} (DATCOM; Biot-Savart "
            f"{ss['bs_dsigma_dbeta']:+.4f} = sym {ss['bs_dsigma_dbeta_symmetric']:+.4f} + sweep "
            f"{ss['bs_dsigma_dbeta_sweep']:+.4f}), dsigma/dda = {ss['dsigma_ddelta_a']:+.4f} "
            f"(Biot-Savart), deps/dalpha = {ss['deps_dalpha']:.4f} (DATCOM; Biot-Savart one-panel "
            f"{ss['bs_deps_dalpha_l']:.4f}), alpha_delta = {ss['alpha_delta']:.3f}")
        lines.append(
            f"offsets: k8 a_v dsig/dda = {off['k8_av_dsigma_dda']:.4f}, k10 a_v dsig/dda = "
            f"{off['k10_av_dsigma_dda']:.4f}, k11 a_v dsig/dda = {off['k11_av_dsigma_dda']:.4f}, "
            f"k9 a_t deps/dalpha alpha_delta = {off['k9_at_deps_alpha_delta']:.4f}")
        f1, f2, f3 = (fit.forms.sidewash_beta, fit.forms.sidewash_aileron,
                      fit.forms.downwash_aileron)
        lines.append(f"Eq1 D={f1.D:.4g} E={f1.E:.4g} F={f1.F:.4g} G={f1.G:.4g} H={f1.H:.4g} | "
                     f"Eq2 I={f2.I:.4g} J={f2.J:.4g} K={f2.K:.4g} | Eq3 L={f3.L:.4g} "
                     f"M={f3.M:.4g} N={f3.N:.4g} (x_tail={f3.x_tail:.4g}, h_pass={f3.h_pass:.4g})")
        head = (f"{'response':14s} {'ss':>9s} | {'RMS all':>9s} {'max all':>9s} | "
                f"{'RMS tau>2':>9s} {'max tau>2':>9s} | {'RMS fit':>9s} {'max fit':>9s} | "
                f"{'freq err':>9s}   (errors in % of |ss|; freq: max|dsL| / max|sL|, 0.1-10 rad/s)")
        lines.append(head)
        for resp in _RESPONSES:
            q = fit.quality[resp]
            lines.append(
                f"{resp:14s} {fit.exact.steady_value(resp):+9.4f} | "
                f"{100*q['rel_rms_all']:9.2f} {100*q['rel_max_all']:9.2f} | "
                f"{100*q['rel_rms_outside_near']:9.2f} {100*q['rel_max_outside_near']:9.2f} | "
                f"{100*q['rel_rms_fit']:9.2f} {100*q['rel_max_fit']:9.2f} | "
                f"{100*q.get('freq_rel_error', math.nan):8.2f}%")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    """Print steady values, fitted constants and fit quality for navion and navion-sweep30."""
    print(_report())


if __name__ == "__main__":
    main()
