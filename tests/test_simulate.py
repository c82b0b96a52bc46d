"""The time-domain simulator against independent references.

The references here are written out from the lateral equations (docs/model.md section 4,
and the simulate module's docstring) in plain code, not taken from the simulator: a dense RK4
integration, a hand-built linear system for the steady state, Nelson's Navion modes,
and, for the Duhamel scheme, the exact augmented state space that exponential indicial
functions make (one extra state per exponential).
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from bayeslat.aero import forms as F
from bayeslat.aircraft import load_aircraft
from bayeslat.errors import ModelError
from bayeslat.data.record import FlightData
from bayeslat.sim.inputs import make_input
from bayeslat.sim.simulate import add_noise, simulate, simulate_flight, state_space

SWEEP = load_aircraft("navion-sweep30")
NAVION = load_aircraft("navion")
# A general flight condition: trim angles and inertia coupling (SI: rad, kg m^2).
GENERAL = SWEEP.with_values(alpha0=0.06, theta0=0.1, Ixz=120.0)


def rms(z):
    return np.sqrt(np.mean(z**2, axis=0))


def rel_err(z, ref):
    return np.max(np.abs(z - ref), axis=0) / rms(ref)


# ---------------------------------------------------------------- independent equations
class Equations:
    """x' and CY of the lateral equations, written out from docs/model.md section 4.

    ``dC`` are coefficient increments [dCY, dCl, dCn] (the unsteady terms).
    """

    def __init__(self, ac):
        self.ac, self.d = ac, ac.derivatives
        self.U, self.q, self.S, self.b, self.m, self.g = ac.U, ac.qbar, ac.S, ac.b, ac.mass, ac.g
        self.Ix, self.Iz, self.Ixz = ac.Ix, ac.Iz, ac.Ixz
        self.a0, self.th0 = ac.alpha0, ac.theta0

    def coefficients(self, x, u):
        beta, p, r, _ = x
        dr, da = u
        ph, rh = p * self.b / (2 * self.U), r * self.b / (2 * self.U)
        d = self.d
        return np.array([
            d[f"C{a}b"] * beta + d[f"C{a}p"] * ph + d[f"C{a}r"] * rh + d[f"C{a}dr"] * dr + d[f"C{a}da"] * da
            for a in "yln"])

    def rhs(self, x, u, dC=(0.0, 0.0, 0.0)):
        CY, Cl, Cn = self.coefficients(x, u) + np.asarray(dC)
        _, p, r, phi = x
        beta_dot = (self.q * self.S / (self.m * self.U) * CY + np.sin(self.a0) * p - np.cos(self.a0) * r
                    + self.g * np.cos(self.th0) / self.U * phi)
        L, N = self.q * self.S * self.b * Cl, self.q * self.S * self.b * Cn
        det = self.Ix * self.Iz - self.Ixz**2  # Ix p' - Ixz r' = L, Iz r' - Ixz p' = N
        p_dot = (self.Iz * L + self.Ixz * N) / det
        r_dot = (self.Ixz * L + self.Ix * N) / det
        return np.array([beta_dot, p_dot, r_dot, p + np.tan(self.th0) * r]), CY

    def ay(self, CY):
        return self.q * self.S * CY / (self.m * self.g)

    def matrices(self):
        """A, B and the CY rows of the quasi-steady model, column by column."""
        zero4, zero2 = np.zeros(4), np.zeros(2)
        A = np.column_stack([self.rhs(e, zero2)[0] for e in np.eye(4)])
        B = np.column_stack([self.rhs(zero4, e)[0] for e in np.eye(2)])
        cy_x = np.array([self.rhs(e, zero2)[1] for e in np.eye(4)])
        cy_u = np.array([self.rhs(zero4, e)[1] for e in np.eye(2)])
        return A, B, cy_x, cy_u


def rk4(A, B, t, u, x0, refine):
    """Classical RK4 with ``refine`` steps per sample, inputs linear between samples."""
    h = (t[1] - t[0]) / refine
    x = np.empty((t.size, A.shape[0]))
    x[0] = state = x0
    for n in range(1, t.size):
        u0, u1 = u[n - 1], u[n]
        for i in range(refine):
            ua = u0 + (u1 - u0) * i / refine
            um = u0 + (u1 - u0) * (i + 0.5) / refine
            ub = u0 + (u1 - u0) * (i + 1) / refine
            k1 = A @ state + B @ ua
            k2 = A @ (state + 0.5 * h * k1) + B @ um
            k3 = A @ (state + 0.5 * h * k2) + B @ um
            k4 = A @ (state + h * k3) + B @ ub
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[n] = state
    return x


# ---------------------------------------------------------------- quasi-steady model
@pytest.mark.parametrize("ac", [SWEEP, GENERAL], ids=["sweep30", "general"])
def test_foh_exact_discretisation_matches_dense_rk4(ac):
    t = 0.05 * np.arange(241)  # 12 s
    u = make_input("doublet", t, width=0.8, gap=1.0, start=0.5)
    x0 = np.array([0.01, -0.02, 0.01, 0.03])
    z = simulate(ac, t, u, case="III", x0=x0)
    eq = Equations(ac)
    A, B, cy_x, cy_u = eq.matrices()
    x = rk4(A, B, t, u, x0, refine=50)  # h = 1 ms: RK4 error ~1e-12
    ref = np.column_stack((x, eq.ay(x @ cy_x + u @ cy_u)))
    assert np.all(rel_err(z, ref) < 1e-8)


def test_state_space_matches_the_written_out_equations():
    A, B, cy_x, _ = Equations(GENERAL).matrices()
    ss = state_space(GENERAL)
    np.testing.assert_allclose(ss.A, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ss.B, B, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ss.cy_x, cy_x, rtol=1e-12, atol=1e-15)


def test_step_settles_to_steady_state_gain():
    # 600 s: the slowest (spiral) mode of navion-sweep30, -0.043 /s, decays by e^-26.
    dt = 0.05
    t = dt * np.arange(12001)
    step = np.deg2rad([1.0, -1.5])
    u = np.outer(np.clip(t, 0.0, 1.0), step)  # 1 s ramp, then hold
    z = simulate(SWEEP, t, u, case="III")
    A, B, cy_x, cy_u = Equations(SWEEP).matrices()
    x_ss = -np.linalg.solve(A, B @ step)
    np.testing.assert_allclose(z[-1, :4], x_ss, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(z[-1, 4], Equations(SWEEP).ay(cy_x @ x_ss + cy_u @ step), rtol=1e-9)


def test_navion_modes_match_nelson():
    # Nelson, Flight Stability and Automatic Control, Navion lateral modes.
    eig = np.linalg.eigvals(state_space(NAVION).A)
    roll = eig[np.argmin(eig.real)]
    spiral = eig[np.argmax(eig.real)]
    dutch = eig[np.argmax(eig.imag)]
    assert abs(roll.real / -8.4 - 1) < 0.02 and roll.imag == 0
    assert abs(dutch.real / -0.49 - 1) < 0.02 and abs(dutch.imag / 2.35 - 1) < 0.02
    # the quoted spiral root has one significant figure (-0.008); we get -0.0082
    assert abs(spiral.real / -0.008 - 1) < 0.05


def test_free_roll_mode_decays_at_nelson_rate():
    A, _, _, _ = Equations(NAVION).matrices()
    values, vectors = np.linalg.eig(A)
    roll = np.real(vectors[:, np.argmin(values.real)])
    x0 = np.deg2rad(5.0) * roll / abs(roll[1])  # 5 deg/s of roll rate in the roll mode only
    t = 0.01 * np.arange(101)
    z = simulate(NAVION, t, np.zeros((t.size, 2)), case="III", x0=x0)
    slope = np.polyfit(t, np.log(np.abs(z[:, 1])), 1)[0]
    assert abs(slope / -8.4 - 1) < 0.02


def test_kinematic_and_side_force_ay_agree():
    t = 0.02 * np.arange(1001)
    u = make_input("3211", t)
    for ac in (SWEEP, GENERAL):
        for case in ("III", "II"):
            kw = {"forms": exponential_forms()} if case == "II" else {}
            side = simulate(ac, t, u, case=case, ay="side_force", **kw)
            kin = simulate(ac, t, u, case=case, ay="kinematic", **kw)
            assert np.max(np.abs(side[:, 4] - kin[:, 4])) < 1e-6 * rms(side[:, 4])
            np.testing.assert_array_equal(side[:, :4], kin[:, :4])


# ---------------------------------------------------------------- unsteady terms
class Exponential:
    """Indicial function ss (1 - D e^{-n t}): only called, never inspected."""

    def __init__(self, ss, D, n):
        self.ss, self.D, self.n = ss, D, n

    def __call__(self, t):
        return self.ss * (1 - self.D * np.exp(-self.n * np.asarray(t)))


class ExponentialBuildup:
    """Fin build-up -a_v (1 - y e^{-rate t})."""

    def __init__(self, a_v, y, rate):
        self.a_v, self.y, self.rate = a_v, y, rate

    def __call__(self, t):
        return -self.a_v * (1 - self.y * np.exp(-self.rate * np.asarray(t)))


def exponential_forms(ac=SWEEP):
    # Time constants 0.03-0.12 s, as fast as the vortex transients of a light airplane.
    return F.UnsteadyForms(
        sidewash_beta=Exponential(-0.06, 0.8, 20.0),
        sidewash_aileron=Exponential(0.55, 1.0, 12.0),
        downwash_aileron=Exponential(0.135, 0.7, 8.0),
        fin_buildup=ExponentialBuildup(ac.a_v, 0.5, 30.0),
    )


def augmented_reference(ac, forms, t, u, fin_buildup):
    """Exact solution of case I with exponential indicial functions.

    Extra states y1 = sigma1 - ss1 beta (y1' = -n1 y1 - ss1 D1 beta'), r2, r3 with
    r' = -n r + da (then int e^{-n(t-tau)} da' dtau = da - n r, da(0) = 0), and rb with
    rb' = -rate rb + alpha_f (fin build-up: a_v y (alpha_f - rate rb)). Integrated with
    scipy.signal.lsim (first-order hold).
    """
    eq = Equations(ac)
    s1, s2, s3, fb = forms.sidewash_beta, forms.sidewash_aileron, forms.downwash_aileron, forms.fin_buildup
    Sv_S, a_v = ac.S_v / ac.S, ac.a_v
    arm_l, arm_n = ac.z_v / ac.b, -ac.l_v / ac.b
    tail = (ac.S_t / ac.S) * (ac.ybar_t / ac.b) * ac.a_t

    def full_rhs(X, u):
        x, (y1, r2, r3, rb) = X[:4], X[4:]
        da = u[1]
        sigma2 = s2.ss * da - s2.ss * s2.D * (da - s2.n * r2)
        eps = s3.ss * da - s3.ss * s3.D * (da - s3.n * r3)
        alpha = (1 + s1.ss) * x[0] + y1 + sigma2
        buildup = fb.a_v * fb.y * (alpha - fb.rate * rb) if fin_buildup else 0.0
        fin = Sv_S * (-a_v * (y1 + sigma2) + buildup)
        dC = (fin, arm_l * fin - tail * eps, arm_n * fin)
        xdot, CY = eq.rhs(x, u, dC)
        extra = [-s1.n * y1 - s1.ss * s1.D * xdot[0], -s2.n * r2 + da, -s3.n * r3 + da, -fb.rate * rb + alpha]
        return np.concatenate((xdot, extra)), CY

    A = np.column_stack([full_rhs(e, np.zeros(2))[0] for e in np.eye(8)])
    B = np.column_stack([full_rhs(np.zeros(8), e)[0] for e in np.eye(2)])
    C = np.array([full_rhs(e, np.zeros(2))[1] for e in np.eye(8)])
    D = np.array([full_rhs(np.zeros(8), e)[1] for e in np.eye(2)])
    _, _, X = signal.lsim((A, B, np.eye(8), np.zeros((8, 2))), u, t, interp=True)
    return np.column_stack((X[:, :4], eq.ay(X @ C + u @ D)))


@pytest.mark.parametrize("fin_buildup", [False, True])
def test_duhamel_matches_exact_augmented_state_space(fin_buildup):
    t = 0.02 * np.arange(751)  # 15 s
    u = make_input("paper", t, gap=1.5)
    forms = exponential_forms(GENERAL)
    ref = augmented_reference(GENERAL, forms, t, u, fin_buildup)
    z = simulate(GENERAL, t, u, case="I", forms=forms, fin_buildup=fin_buildup)
    assert np.all(rel_err(z, ref) < 1e-6)
    # the unsteady terms matter at this level: case I differs from case II by > 10 % of RMS
    z2 = simulate(GENERAL, t, u, case="II", forms=forms, fin_buildup=fin_buildup)
    assert np.max(rel_err(z2, ref)) > 0.1


def test_duhamel_scheme_converges_at_second_order():
    t = 0.02 * np.arange(501)
    u = make_input("multisine", t, period=8.0, start=0.5)
    forms = exponential_forms()
    ref = augmented_reference(SWEEP, forms, t, u, fin_buildup=True)
    errors = [np.max(rel_err(simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True,
                                      substeps=s, extrapolate=False), ref)) for s in (1, 2, 4)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4)), (errors, ratios)


def paper_forms(ac=SWEEP):
    """The paper's Eq. 1-4 forms with plausible constants (not fitted: a numerical test case only)."""
    c_r, u = ac.c_root, ac.U
    return F.UnsteadyForms(
        sidewash_beta=F.SidewashBetaForm(ss=-0.05, D=1.2, E=0.05, F=0.02, G=0.3, H=1.0, sweep=np.deg2rad(30.0),
                                         x_fin=2.1, h_fin=0.59, c_r=c_r, u=u),
        sidewash_aileron=F.SidewashAileronForm(ss=0.549, I=1.0, J=0.05, K=0.5, x_fin=2.1, c_r=c_r, u=u),
        downwash_aileron=F.DownwashAileronForm(ss=0.3, alpha_delta=0.45, L=0.1, M=0.8, N=0.3, x_tail=1.96,
                                               h_pass=0.1, c_r=c_r, u=u),
        fin_buildup=F.FinBuildupForm(a_v=ac.a_v, y=0.5, z=0.3, c_v=ac.c_v, u=u),
    )


def test_paper_forms_converge_and_extrapolation_is_accurate():
    # Lorentzian (1/t^2 memory) and regularised vortex-passage terms of Eqs. 1 and 3.
    t = 0.02 * np.arange(401)
    u = make_input("paper", t, gap=1.0)
    forms = paper_forms()
    ref = simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True, substeps=16)
    plain = [np.max(rel_err(simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True,
                                     substeps=s, extrapolate=False), ref)) for s in (2, 4)]
    assert 3.6 < plain[0] / plain[1] < 4.4
    default = simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True)
    assert np.max(rel_err(default, ref)) < 1e-6


def test_case_two_is_case_three_with_equivalent_aileron_derivatives():
    # the paper's Eq. 18: C''yda = Cyda - k8 a_v ss2, C''lda = Clda - k10 a_v ss2 - k9 a_t ss3, C''nda = Cnda + k11 a_v ss2
    forms = exponential_forms()
    k = SWEEP.constants()
    ss2, ss3 = forms.sidewash_aileron.ss, forms.downwash_aileron.ss
    a_v, a_t, d = SWEEP.a_v, SWEEP.a_t, SWEEP.derivatives
    equivalent = SWEEP.with_derivatives(
        Cyda=d["Cyda"] - k.k8 * a_v * ss2,
        Clda=d["Clda"] - k.k10 * a_v * ss2 - k.k9 * a_t * ss3,
        Cnda=d["Cnda"] + k.k11 * a_v * ss2)
    t = 0.02 * np.arange(1501)
    u = make_input("paper", t)
    z2 = simulate(SWEEP, t, u, case="II", forms=forms)
    z3 = simulate(equivalent, t, u, case="III")
    assert np.all(rel_err(z2, z3) < 1e-12)


def test_case_one_step_settles_to_case_two():
    # The transients die out; what remains is the steady vortex system of case II.
    dt = 0.1
    t = dt * np.arange(4001)
    u = np.outer(np.clip(t, 0.0, 1.0), np.deg2rad([1.0, -1.5]))
    forms = exponential_forms()
    z1 = simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True, substeps=1, extrapolate=False)
    z2 = simulate(SWEEP, t, u, case="II", forms=forms)
    assert np.all(np.abs(z1[-1] - z2[-1]) < 1e-8 * np.abs(z2).max(axis=0))


def test_simulator_only_calls_the_indicial_functions():
    class Opaque:
        def __init__(self, inner):
            self._inner, self.ss = inner, inner.ss

        def __call__(self, t):
            return self._inner(t)

    forms = exponential_forms()
    opaque = replace(forms, sidewash_beta=Opaque(forms.sidewash_beta),
                     sidewash_aileron=Opaque(forms.sidewash_aileron),
                     downwash_aileron=Opaque(forms.downwash_aileron))
    t = 0.02 * np.arange(201)
    u = make_input("doublet", t, start=0.2, width=0.5, gap=0.5)
    np.testing.assert_array_equal(simulate(SWEEP, t, u, case="I", forms=opaque),
                                  simulate(SWEEP, t, u, case="I", forms=forms))


# ---------------------------------------------------------------- noise, flight data, errors
def test_noise_std_is_the_fraction_of_channel_rms():
    t = 0.02 * np.arange(50001)
    z = np.column_stack((np.sin(t), 3.0 + 0.1 * np.cos(2 * t), 1e-3 * np.sin(0.3 * t)))
    state = np.random.get_state()[1].copy()
    noisy = add_noise(z, 0.05, 7)
    np.testing.assert_allclose(np.std(noisy - z, axis=0) / rms(z), 0.05, rtol=0.03)
    np.testing.assert_array_equal(noisy, add_noise(z, 0.05, np.random.default_rng(7)))
    assert not np.array_equal(noisy, add_noise(z, 0.05, 8))
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # no global random state
    np.testing.assert_array_equal(add_noise(z, 0.0, 1), z)


def test_simulate_flight_returns_flight_data_with_metadata():
    data = simulate_flight(SWEEP, input="3211", case="III", noise=0.02, seed=3, duration=20.0, dt=0.05,
                           unit=0.5)
    assert isinstance(data, FlightData)
    assert data.t.shape == (401,) and data.outputs.shape == (401, 5) and data.inputs.shape == (401, 2)
    assert data.t[-1] == pytest.approx(20.0)
    md = data.metadata
    assert (md["aircraft"], md["case"], md["input"], md["noise"], md["seed"]) == ("navion-sweep30", "III", "3211", 0.02, 3)
    assert md["dt"] == 0.05 and md["duration"] == 20.0 and md["ay_form"] == "side_force"
    assert md["input_unit"] == 0.5
    clean = simulate(SWEEP, data.t, data.inputs, case="III")
    np.testing.assert_array_equal(data.outputs, add_noise(clean, 0.02, 3))
    case_one = simulate_flight("navion-sweep30", input="paper", case="I", forms=exponential_forms())
    assert case_one.metadata["case"] == "I" and case_one.outputs.shape == (1501, 5)


def test_bad_requests_raise_model_errors():
    t = 0.02 * np.arange(101)
    u = np.zeros((t.size, 2))
    with pytest.raises(ModelError, match="unknown case"):
        simulate(SWEEP, t, u, case="IV")
    with pytest.raises(ModelError, match="a_y form"):
        simulate(SWEEP, t, u, ay="body")
    forms = replace(exponential_forms(), fin_buildup=None)
    with pytest.raises(ModelError, match="fin_buildup"):
        simulate(SWEEP, t, u, case="I", forms=forms, fin_buildup=True)
