"""Tests for the gaps the mutation run left (docs/mutation.md: survivors marked "gap")."""

import dataclasses
import math

import numpy as np
import pytest

from bayeslat.aero.transforms import pv_pole_kernel, regularised_pole_kernel
from bayeslat.aircraft import load_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.errors import BayeslatError, ModelError
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import prediction_error
from bayeslat.model.effects import compose, make_effect
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight


def test_pole_kernels_diverge_to_minus_infinity_at_zero_frequency():
    # int_0^inf (t* - t)/((t - t*)^2 + h^2) dt diverges like -ln t: -inf at omega = 0
    for values in (pv_pole_kernel(np.array([0.0, 0.5]), 0.3),
                   regularised_pole_kernel(np.array([0.0, 0.5]), 0.3, 0.05)):
        assert values[0] == -np.inf and np.isfinite(values[1])


def test_a_parameter_defined_by_two_pieces_is_refused():
    base = LateralModel("navion", "III")
    delay = make_effect("sensor_delay:p", base.aircraft)
    with pytest.raises(ModelError, match="defined by two pieces"):
        LateralModel("navion", "III", pieces=(delay, make_effect("sensor_delay:p", base.aircraft)))


def test_an_airplane_without_the_tail_lift_slope_is_refused_for_case_I():
    from types import MappingProxyType

    ac = load_aircraft("navion-sweep30")
    values = {k: v for k, v in ac.values.items() if k != "a_t"}
    stripped = dataclasses.replace(ac, values=MappingProxyType(values))
    with pytest.raises(BayeslatError, match="a_t"):
        LateralModel(stripped, "I")
    LateralModel(stripped, "III")          # the quasi-steady model needs no tail data


def test_the_base_fin_buildup_equals_the_loop_effect_at_scale_one():
    """Two paths of one class: the base model's constant-scale build-up and the loop's
    free-scale one, relative to the same case, give the same response at scale 1."""
    omega = np.linspace(0.2, 8.0, 9)
    U = np.ones((omega.size, 2))
    built_in = LateralModel("navion-sweep30", "I", fin_buildup=True)
    plain = LateralModel("navion-sweep30", "I")
    effect = make_effect("fin_buildup", plain.aircraft, base_case="I", forms=plain.forms)
    loop = compose(plain, [effect]).with_parameters(**{"fin_buildup.scale_fin": 1.0})
    Y0 = plain.response(plain.theta0, omega, U)
    Y1 = built_in.response(built_in.theta0, omega, U)
    Y2 = loop.response(loop.theta0, omega, U)
    assert np.max(np.abs(Y1 - Y0)) > 1e-3 * np.max(np.abs(Y0))      # it does something
    np.testing.assert_allclose(Y1, Y2, rtol=1e-12, atol=1e-15)


def test_prediction_error_refits_the_boundary_terms_of_another_record():
    """Noise-free data, wrong measured end states: the least-squares refit of the boundary
    nuisance recovers a prediction error near zero (without it the error is large)."""
    data = simulate_flight("navion-sweep30", input="doublet", case="III", duration=12.0,
                           dt=0.02)
    fd = FrequencyData.from_flight(data, (0.2, 8.0))
    assert np.max(np.abs(fd.x_end - fd.x_start)) > 1e-4       # the record ends off trim
    wrong = dataclasses.replace(fd, x_start=np.zeros(4), x_end=np.zeros(4))
    model = LateralModel("navion-sweep30", "III")
    L = Likelihood(model, wrong)
    err = prediction_error(L, model.theta0)
    assert err["mean"] < 1e-3, err
    raw = np.linalg.norm(L.residuals(np.concatenate([model.theta0, L.nuisance0])), axis=0)
    assert np.max(raw / np.linalg.norm(wrong.Z, axis=0)) > 10 * err["mean"]
    assert math.isfinite(err["ay"])


@pytest.fixture(scope="module")
def noisy():
    from bayeslat.sim.simulate import add_noise

    data = simulate_flight("navion-sweep30", input="paper", case="III", duration=30.0, dt=0.02)
    return dataclasses.replace(data, outputs=add_noise(data.outputs, 0.05, 2))


def test_an_exactly_collinear_pair_is_warned_about_and_gets_pseudo_inverse_bounds(noisy):
    from bayeslat.inference.mle import equation_error_start, fit
    from bayeslat.model.pieces import LinearDerivatives

    base = LateralModel("navion-sweep30", "III")
    model = base.with_pieces(LinearDerivatives.change("Cyb"))     # Cyb twice: collinear
    L = Likelihood(model, FrequencyData.from_flight(noisy, (0.1, 10.0)))
    r = fit(L, equation_error_start(L))
    assert any("near singular" in w for w in r.warnings), r.warnings
    assert np.all(np.isfinite(r.crb[:L.n_model]))


def test_the_equation_error_start_is_clipped_into_the_bounds(noisy):
    from bayeslat.inference.mle import equation_error_start

    model = LateralModel("navion-sweep30", "III").with_parameters(
        Cyb={"lower": -0.1, "upper": 0.1}, Clp={"lower": -0.2, "upper": 0.2})
    L = Likelihood(model, FrequencyData.from_flight(noisy, (0.1, 10.0)))
    start = equation_error_start(L)
    lo, hi = model.parameter_set.bounds
    k = L.n_model
    assert np.all((start[:k] > lo) & (start[:k] < hi))
    # the regression itself lands outside (truth Cyb -0.37, Clp -0.45): the clip acted
    names = list(model.param_names)
    assert start[names.index("Cyb")] == pytest.approx(-0.099)
    assert start[names.index("Clp")] == pytest.approx(-0.198)


def test_the_profile_polish_reaches_the_profiled_optimum(noisy):
    """From a start off the optimum, the L-BFGS-B polish of ln det S_hat(theta) moves
    toward the point the alternating fit ends at (full S) and lowers the profiled
    objective."""
    from bayeslat.inference.iterations import profile_polish
    from bayeslat.inference.mle import equation_error_start, fit
    from bayeslat.inference.priors import GaussianPenalty

    model = LateralModel("navion-sweep30", "III")
    L = Likelihood(model, FrequencyData.from_flight(noisy, (0.1, 10.0)), noise="full")
    r = fit(L, equation_error_start(L))
    lo = np.concatenate([model.parameter_set.bounds[0], np.full(L.n - L.n_model, -np.inf)])
    hi = np.concatenate([model.parameter_set.bounds[1], np.full(L.n - L.n_model, np.inf)])
    start = r.values + 0.5 * r.crb
    theta, v, J, iterations, ok = profile_polish(L, start, lo, hi, GaussianPenalty(L))
    assert iterations > 0       # (L-BFGS-B may stop on its line search at this tolerance)

    def profiled(th):
        return np.linalg.slogdet(L.noise_covariance(L.residuals(th)))[1]

    assert profiled(theta) < profiled(start)
    assert np.linalg.norm((theta - r.values) / r.crb) < 0.8 * np.linalg.norm(0.5 * np.ones(L.n))
