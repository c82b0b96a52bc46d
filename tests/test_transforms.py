"""Transforms against independent references: quadrature, mpmath, sampled time functions.

Parameters are those of a light airplane (u = 53.6 m/s, c_r = 2.2 m, so 2u/c_r = 48.7/s).
"""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import quad

from bayeslat.errors import ModelError
from bayeslat.aero.forms import (
    DownwashAileronForm,
    FinBuildupForm,
    SampledIndicial,
    SidewashAileronForm,
    SidewashBetaForm,
    UnsteadyForms,
    steady_value,
)
from bayeslat.aero.transforms import (
    _exp_e1,
    exp_kernel,
    fin_buildup_factor,
    gauss_kernel,
    lorentz_kernel,
    pv_pole_kernel,
    regularised_pole_kernel,
    s_laplace,
    s_laplace_transient,
    unsteady_terms,
)

U, C_R = 53.6, 2.2
K_TRAVEL = 2 * U / C_R
OMEGA_BAND = np.logspace(-2, np.log10(30.0), 15)
OMEGA_WIDE = np.concatenate([np.logspace(-3, 3, 61), [1e4]])
KERNEL_TOL = 1e-9


def fourier_quad(g, omega, pieces, tail=None):
    """int g(t) e^{-j omega t} dt over finite pieces (QAWO) plus [tail, inf) (QAWF)."""
    re = im = 0.0
    for lo, hi in pieces:
        re += quad(g, lo, hi, weight="cos", wvar=omega, epsabs=1e-13, epsrel=1e-12, limit=400)[0]
        im -= quad(g, lo, hi, weight="sin", wvar=omega, epsabs=1e-13, epsrel=1e-12, limit=400)[0]
    if tail is not None:
        re += quad(g, tail, np.inf, weight="cos", wvar=omega, epsabs=1e-12, limlst=200)[0]
        im -= quad(g, tail, np.inf, weight="sin", wvar=omega, epsabs=1e-12, limlst=200)[0]
    return re + 1j * im


def peak_pieces(centre, width, end):
    """Finite pieces of [0, end] that isolate a peak of the given width at ``centre``."""
    edges = [0.0, centre - 30 * width, centre, centre + 30 * width, end]
    edges = sorted({min(max(e, 0.0), end) for e in edges})
    return list(zip(edges[:-1], edges[1:]))


def rel_error(value, reference):
    return np.max(np.abs(value - reference) / np.abs(reference))


# --- the scaled exponential integral ------------------------------------------------------

def test_exp_e1_matches_mpmath_across_the_plane_and_the_asymptotic_switch():
    mp.mp.dps = 30
    radii = [1e-3, 0.5, 3.0, 5.0, 20.0, 39.9, 40.0, 60.0, 300.0, 1e5]
    angles = np.concatenate([np.linspace(-np.pi, np.pi, 49)[1:-1], [np.pi - 1e-9, -np.pi + 1e-9]])
    z = np.array([r * np.exp(1j * a) for r in radii for a in angles])
    z = np.concatenate([z, [complex(-5.0, 0.0), complex(-50.0, 0.0)]])  # upper side of the cut
    reference = np.array([complex(mp.exp(mp.mpc(v)) * mp.e1(mp.mpc(v))) for v in z])
    assert rel_error(_exp_e1(z), reference) < 1e-12


# --- kernels against quadrature -----------------------------------------------------------

@pytest.mark.parametrize("E", [0.01, 0.3, 2.0])
@pytest.mark.parametrize("b", [0.0, 5.0, 60.0])
def test_gauss_kernel_matches_quadrature(E, b):
    a = E * K_TRAVEL**2
    end = (b + np.sqrt(b * b + 4 * a * 50)) / (2 * a)  # e^{-a t^2 - b t} < e^{-50} beyond
    reference = [fourier_quad(lambda t: np.exp(-a * t * t - b * t), w, [(0, end)])
                 for w in OMEGA_BAND]
    assert rel_error(gauss_kernel(OMEGA_BAND, a, b), reference) < KERNEL_TOL


def test_gauss_kernel_zero_rate_is_exponential_and_negative_omega_conjugates():
    omega = np.array([-3.0, 0.0, 2.0])
    assert np.allclose(gauss_kernel(omega, 0.0, 4.0), 1 / (1j * omega + 4.0), rtol=1e-15)
    assert np.allclose(gauss_kernel(-omega, 700.0, 3.0), np.conj(gauss_kernel(omega, 700.0, 3.0)))
    with pytest.raises(ModelError):
        gauss_kernel(omega, 0.0, 0.0)


@pytest.mark.parametrize("t_b", [-0.1, -1e-3, 0.0, 0.05, 0.5])
@pytest.mark.parametrize("d", [0.005, 0.05, 0.2])
def test_lorentz_kernel_matches_quadrature_for_both_signs_of_t_b(t_b, d):
    pieces = peak_pieces(t_b, d, max(t_b, 0) + 30 * d + 2)
    reference = [
        fourier_quad(lambda t: 1 / ((t - t_b) ** 2 + d * d), w, pieces, pieces[-1][1])
        for w in OMEGA_BAND
    ]
    assert rel_error(lorentz_kernel(OMEGA_BAND, t_b, d), reference) < KERNEL_TOL


@pytest.mark.parametrize("t_star", [-0.1, 0.2, 0.6])
@pytest.mark.parametrize("h", [1e-3, 0.01, 0.05])
def test_regularised_pole_kernel_matches_quadrature(t_star, h):
    pieces = peak_pieces(t_star, h, max(t_star, 0) + 30 * h + 2)
    reference = [
        fourier_quad(lambda t: (t_star - t) / ((t - t_star) ** 2 + h * h), w, pieces, pieces[-1][1])
        for w in OMEGA_BAND
    ]
    assert rel_error(regularised_pole_kernel(OMEGA_BAND, t_star, h), reference) < KERNEL_TOL


def test_kernels_match_quadrature_at_high_frequency_where_the_asymptotic_series_is_used():
    omega = np.array([300.0, 1000.0])  # omega d up to 200, |z| >= 40
    for t_b, d in [(0.5, 0.2), (-0.1, 0.2), (0.3, 0.05)]:
        pieces = peak_pieces(t_b, d, max(t_b, 0) + 30 * d + 2)
        reference = [fourier_quad(lambda t: 1 / ((t - t_b) ** 2 + d * d), w, pieces, pieces[-1][1])
                     for w in omega]
        assert rel_error(lorentz_kernel(omega, t_b, d), reference) < KERNEL_TOL
    t_star, h = 0.4, 0.05
    pieces = peak_pieces(t_star, h, t_star + 30 * h + 2)
    reference = [fourier_quad(lambda t: (t_star - t) / ((t - t_star) ** 2 + h * h), w, pieces,
                              pieces[-1][1]) for w in omega]
    assert rel_error(regularised_pole_kernel(omega, t_star, h), reference) < KERNEL_TOL


@pytest.mark.parametrize("t_star", [0.2, 0.6])
def test_pv_pole_kernel_matches_cauchy_quadrature(t_star):
    reference = []
    for w in OMEGA_BAND:
        # PV int_0^{2t*} e^{-jwt}/(t* - t) = -PV int (cos wt - j sin wt)/(t - t*) (QAWC)
        cos_pv = quad(lambda t: np.cos(w * t), 0, 2 * t_star, weight="cauchy", wvar=t_star,
                      epsabs=1e-14, epsrel=1e-13)[0]
        sin_pv = quad(lambda t: np.sin(w * t), 0, 2 * t_star, weight="cauchy", wvar=t_star,
                      epsabs=1e-14, epsrel=1e-13)[0]
        tail = fourier_quad(lambda t: 1 / (t_star - t), w, [], 2 * t_star)
        reference.append(-(cos_pv - 1j * sin_pv) + tail)
    assert rel_error(pv_pole_kernel(OMEGA_BAND, t_star), reference) < KERNEL_TOL


def test_pv_pole_kernel_without_a_pole_on_the_path_is_the_ordinary_integral():
    t_star = -0.1
    reference = [fourier_quad(lambda t: 1 / (t_star - t), w, [(0, 2)], 2) for w in OMEGA_BAND]
    assert rel_error(pv_pole_kernel(OMEGA_BAND, t_star), reference) < KERNEL_TOL
    with pytest.raises(ModelError):
        pv_pole_kernel(OMEGA_BAND, 0.0)


def test_regularised_pole_kernel_tends_to_principal_value():
    omega = OMEGA_BAND
    for t_star in (0.2, 0.6, -0.1):
        pv = pv_pole_kernel(omega, t_star)
        errors = [np.max(np.abs(regularised_pole_kernel(omega, t_star, h) - pv) / np.abs(pv))
                  for h in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)]
        assert all(later < 0.2 * earlier for earlier, later in zip(errors, errors[1:]))
        assert errors[-1] < 1e-4
    assert np.array_equal(regularised_pole_kernel(omega, 0.3, 0.0), pv_pole_kernel(omega, 0.3))


def test_lorentz_kernel_is_continuous_across_t_b_zero_and_exact_at_omega_zero():
    omega = np.concatenate([[0.0], OMEGA_BAND, [300.0]])
    centre = lorentz_kernel(omega, 0.0, 0.05)
    for t_b in (-1e-12, 1e-12):
        assert np.allclose(lorentz_kernel(omega, t_b, 0.05), centre, rtol=1e-9, atol=0)
    for t_b, d in [(0.3, 0.02), (-0.1, 0.2)]:
        static = quad(lambda t: 1 / ((t - t_b) ** 2 + d * d), 0, np.inf, points=None)[0]
        assert lorentz_kernel(0.0, t_b, d) == pytest.approx(static, rel=1e-10)
        assert lorentz_kernel(1e-9, t_b, d) == pytest.approx(static, rel=1e-7)


def test_kernels_are_finite_over_a_wide_band():
    for values in [
        gauss_kernel(OMEGA_WIDE, 0.01 * K_TRAVEL**2),
        gauss_kernel(OMEGA_WIDE, 2 * K_TRAVEL**2, 60.0),
        lorentz_kernel(OMEGA_WIDE, -0.1, 0.005),
        lorentz_kernel(OMEGA_WIDE, 0.5, 0.2),
        lorentz_kernel(OMEGA_WIDE, 5.0, 0.005),  # omega t_b up to 5e4
        regularised_pole_kernel(OMEGA_WIDE, 0.6, 1e-3),
        regularised_pole_kernel(OMEGA_WIDE, -0.1, 0.05),
        pv_pole_kernel(OMEGA_WIDE, 0.6),
        exp_kernel(OMEGA_WIDE, 20.0),
    ]:
        assert np.all(np.isfinite(values))
    # omega d = 2e3: e^{omega d} alone would overflow
    assert np.all(np.isfinite(lorentz_kernel(np.array([1e4, 1e6]), 0.5, 0.2)))


def test_kernels_broadcast_over_any_omega_shape():
    omega = np.linspace(0.0, 20.0, 12).reshape(3, 4)
    for kernel in [
        lambda w: gauss_kernel(w, 500.0, 2.0),
        lambda w: lorentz_kernel(w, 0.3, 0.02),
        lambda w: regularised_pole_kernel(w, 0.3, 0.01),
        lambda w: pv_pole_kernel(w, 0.3),
        lambda w: exp_kernel(w, 3.0),
    ]:
        values = kernel(omega)
        assert values.shape == (3, 4)
        assert np.array_equal(values.reshape(-1), kernel(omega.reshape(-1)))
        assert np.allclose(kernel(-omega), np.conj(values))


# --- forms ---------------------------------------------------------------------------------

def sidewash_beta(G=0.8, sweep=np.radians(30.0)):
    return SidewashBetaForm(ss=-0.05, D=0.9, E=0.3, F=0.02, G=G, H=1.2, sweep=sweep,
                            x_fin=2.3, h_fin=0.6, c_r=C_R, u=U)


def sidewash_aileron():
    return SidewashAileronForm(ss=0.12, I=1.0, J=0.05, K=0.1, x_fin=2.3, c_r=C_R, u=U)


def downwash_aileron(h_pass=0.03):
    return DownwashAileronForm(ss=0.35, alpha_delta=0.6, L=0.15, M=0.4, N=0.5,
                               x_tail=4.4, h_pass=h_pass, c_r=C_R, u=U)


def fin_buildup():
    return FinBuildupForm(a_v=3.0, y=0.5, z=0.3, c_v=1.2, u=U)


FORMS = {
    "sidewash_beta": sidewash_beta(),
    "sidewash_beta_t_b_negative": sidewash_beta(G=2.6),
    "sidewash_aileron": sidewash_aileron(),
    "downwash_aileron": downwash_aileron(),
    "fin_buildup": fin_buildup(),
}


def sampled(form, steady):
    """A fine graded sampling of the form: 1e-5 s steps to 1.5 s, then geometric to 1e6 s."""
    t = np.concatenate([np.linspace(0.0, 1.5, 150_001), np.geomspace(1.5, 1e6, 27_000)[1:]])
    return SampledIndicial(t=t, values=form(t), ss=steady)


def form_steady(form):
    return -form.a_v if isinstance(form, FinBuildupForm) else steady_value(form)


def test_time_constants_of_the_forms_are_what_the_kernels_assume():
    form = sidewash_beta()
    assert form.time_constants["b"] > 0 and sidewash_beta(G=2.6).time_constants["b"] < 0
    t = np.linspace(0, 1, 7)
    tc = form.time_constants
    lorentzian = tc["g"] / ((t - tc["b"]) ** 2 + tc["d"] ** 2)
    rebuilt = form.ss * (1 - form.D * np.exp(-tc["a"] * t**2)) - lorentzian
    assert np.allclose(form(t), rebuilt, rtol=1e-13)


@pytest.mark.parametrize("name", list(FORMS))
def test_s_laplace_of_each_form_matches_its_sampled_time_function(name):
    form = FORMS[name]
    closed = s_laplace(form, OMEGA_BAND)
    numeric = s_laplace(sampled(form, form_steady(form)), OMEGA_BAND)
    assert rel_error(closed, numeric) < 1e-6
    # the unsteady part alone, relative to its size over the band
    transient = s_laplace_transient(form, OMEGA_BAND)
    numeric_transient = s_laplace_transient(sampled(form, form_steady(form)), OMEGA_BAND)
    assert np.max(np.abs(transient - numeric_transient)) < 1e-6 * np.max(np.abs(transient))


def test_sampled_transform_is_exact_for_a_ramp_and_handles_a_final_step():
    # f = t on [0, 1], then 1: s L{f} = (1 - e^{-s}) / s; a trailing step to ss adds e^{-s}.
    omega = np.array([0.0, 1e-9, 0.3, 7.0, 300.0])
    ramp = SampledIndicial(t=np.array([0.0, 1.0]), values=np.array([0.0, 1.0]), ss=1.0)
    s = 1j * omega
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = np.where(omega == 0, 1.0, -np.expm1(-s) / s)
    assert np.allclose(s_laplace(ramp, omega), expected, rtol=1e-14, atol=0)
    stepped = SampledIndicial(t=np.array([0.0, 1.0]), values=np.array([0.0, 1.0]), ss=3.0)
    assert np.allclose(s_laplace(stepped, omega), expected + 2.0 * np.exp(-s), rtol=1e-14)
    late_start = SampledIndicial(t=np.array([0.5, 1.5]), values=np.array([2.0, 2.0]), ss=2.0)
    assert np.allclose(s_laplace(late_start, omega), 2.0)
    with pytest.raises(ModelError):
        s_laplace(SampledIndicial(t=np.array([0.0, 0.0]), values=np.zeros(2), ss=0.0), omega)


def test_downwash_principal_value_form_uses_the_pv_kernel_and_is_the_h_to_zero_limit():
    omega = OMEGA_BAND
    pv_form = downwash_aileron(h_pass=0.0)
    tc = pv_form.time_constants
    expected = steady_value(pv_form) * (
        1 - tc["ell"] * 1j * omega * pv_pole_kernel(omega, tc["t_star"])
        - pv_form.M * 1j * omega / (1j * omega + tc["n"])
    )
    assert np.allclose(s_laplace(pv_form, omega), expected, rtol=1e-14)
    nearly = s_laplace(downwash_aileron(h_pass=1e-7), omega)
    assert rel_error(nearly, s_laplace(pv_form, omega)) < 1e-5


@pytest.mark.parametrize("name", list(FORMS) + ["downwash_pv"])
def test_s_laplace_tends_to_the_steady_value_at_low_frequency(name):
    form = FORMS.get(name) or downwash_aileron(h_pass=0.0)
    steady = form_steady(form)
    values = s_laplace(form, np.array([0.0, 1e-9, 1e-7]))
    assert values[0] == steady
    assert np.allclose(values[1:], steady, rtol=1e-5, atol=0)
    assert s_laplace_transient(form, 0.0) == 0


def test_s_laplace_of_sampled_tends_to_its_steady_value():
    form = sidewash_aileron()
    t = np.linspace(0, 3, 3001)
    ind = SampledIndicial(t=t, values=form(t), ss=form.ss)
    values = s_laplace(ind, np.array([0.0, 1e-9]))
    assert np.allclose(values, form.ss, rtol=1e-8, atol=0)


@pytest.mark.parametrize("name", list(FORMS) + ["downwash_pv"])
def test_s_laplace_is_finite_over_a_wide_band(name):
    form = FORMS.get(name) or downwash_aileron(h_pass=0.0)
    assert np.all(np.isfinite(s_laplace(form, OMEGA_WIDE)))
    assert np.all(np.isfinite(s_laplace(form, np.array([0.0]))))


def test_s_laplace_sidewash_beta_at_large_omega_t_b():
    form = sidewash_beta(G=-60.0)  # t_b = 5.1 s: omega t_b = 5e4 at 1e4 rad/s
    assert form.time_constants["b"] > 5
    values = s_laplace(form, OMEGA_WIDE)
    assert np.all(np.isfinite(values))
    # s L{f} -> f(0+) as omega -> inf
    assert values[-1] == pytest.approx(float(form(0.0)), rel=1e-3)


def test_fin_buildup_factor_is_first_order_lag():
    form = fin_buildup()
    omega = np.array([0.0, 2.0, 1e9])
    factor = fin_buildup_factor(form, omega)
    assert np.allclose(factor, 1 - form.y * 1j * omega / (1j * omega + form.rate), rtol=1e-14)
    assert factor[0] == 1 and factor[-1] == pytest.approx(1 - form.y, rel=1e-6)
    assert np.allclose(s_laplace(form, omega), -form.a_v * factor)


# --- unsteady terms ---------------------------------------------------------------------

def unsteady_forms(h_pass=0.03):
    return UnsteadyForms(sidewash_beta(), sidewash_aileron(), downwash_aileron(h_pass))


def test_unsteady_terms_case_I_are_the_spec_formulas():
    omega = OMEGA_BAND
    forms = unsteady_forms()
    a_v, a_t = 3.1, 3.9
    p1, p2, p3 = unsteady_terms(forms, a_v, a_t, omega)
    beta = forms.sidewash_beta
    tc = beta.time_constants
    s = 1j * omega
    expected_p1 = a_v * (beta.ss * beta.D * s * gauss_kernel(omega, tc["a"])
                         + tc["g"] * s * lorentz_kernel(omega, tc["b"], tc["d"]))
    assert np.allclose(p1, expected_p1, rtol=1e-13)
    assert np.allclose(p1, a_v * (beta.ss - s_laplace(beta, omega)), rtol=1e-9)
    assert np.allclose(p2, a_v * s_laplace(forms.sidewash_aileron, omega), rtol=1e-15)
    assert np.allclose(p3, a_t * s_laplace(forms.downwash_aileron, omega), rtol=1e-15)
    p1_0, p2_0, p3_0 = unsteady_terms(forms, a_v, a_t, 0.0)
    assert p1_0 == 0
    assert p2_0 == a_v * forms.sidewash_aileron.ss
    assert p3_0 == pytest.approx(a_t * steady_value(forms.downwash_aileron), rel=1e-15)


def test_unsteady_terms_cases_II_and_III_and_shapes():
    omega = np.linspace(0.1, 12.0, 12).reshape(3, 4)
    forms = unsteady_forms()
    for case in ("I", "II", "III"):
        terms = unsteady_terms(forms, 3.1, 3.9, omega, case=case)
        assert all(p.shape == (3, 4) and np.iscomplexobj(p) for p in terms)
        flat = unsteady_terms(forms, 3.1, 3.9, omega.reshape(-1), case=case)
        assert all(np.array_equal(p.reshape(-1), q) for p, q in zip(terms, flat))
    p1, p2, p3 = unsteady_terms(forms, 3.1, 3.9, omega, case="II")
    assert np.all(p1 == 0)
    assert np.all(p2 == 3.1 * forms.sidewash_aileron.ss)
    assert np.all(p3 == 3.9 * steady_value(forms.downwash_aileron))
    assert all(np.all(p == 0) for p in unsteady_terms(forms, 3.1, 3.9, omega, case="III"))
    with pytest.raises(ModelError):
        unsteady_terms(forms, 3.1, 3.9, omega, case="IV")


def test_unsteady_terms_accept_sampled_indicials():
    omega = OMEGA_BAND
    fitted = unsteady_forms()
    t = np.concatenate([np.linspace(0.0, 1.5, 150_001), np.geomspace(1.5, 1e6, 27_000)[1:]])
    as_sampled = UnsteadyForms(*(SampledIndicial(t, f(t), steady_value(f))
                                 for f in (fitted.sidewash_beta, fitted.sidewash_aileron,
                                           fitted.downwash_aileron)))
    for p_fit, p_num in zip(unsteady_terms(fitted, 3.1, 3.9, omega),
                            unsteady_terms(as_sampled, 3.1, 3.9, omega)):
        assert np.max(np.abs(p_fit - p_num)) < 1e-6 * np.max(np.abs(p_fit))


def test_unknown_indicial_type_is_refused():
    with pytest.raises(ModelError):
        s_laplace(lambda t: t, OMEGA_BAND)
