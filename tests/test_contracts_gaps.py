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
