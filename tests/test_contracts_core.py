"""Contracts of the estimation path that the rest of the suite left unchecked.

Each test states one documented behaviour and checks it against an independent
computation (the function's definition written out in the test, or a second route to the
same number): the Fourier method chosen in ``FrequencyData.from_flight``, the
prediction error's per-output norm.
"""

import math

import numpy as np
import pytest

from bayeslat.data.fourier import endpoint_detrend, fourier_transform
from bayeslat.inference.likelihood import FrequencyData, Likelihood
from bayeslat.inference.mle import prediction_error
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight

AIRCRAFT = "navion-sweep30"


@pytest.fixture(scope="module")
def flight():
    return simulate_flight(AIRCRAFT, input="doublet", case="III", duration=10.0, dt=0.02,
                           noise=0.02, seed=4)


@pytest.mark.parametrize("method", ["spline", "linear", "dft"])
@pytest.mark.parametrize("step", [None, 0.15])
def test_from_flight_transforms_outputs_and_inputs_with_the_chosen_methods(flight, method, step):
    band = (0.3, 8.0)
    fd = FrequencyData.from_flight(flight, band, step=step, method=method)
    t = flight.t - flight.t[0]
    np.testing.assert_allclose(fd.Z, fourier_transform(t, flight.outputs, fd.omega, method),
                               rtol=1e-13, atol=0)
    # the simulator's inputs are linear between samples: their transform is "linear"
    np.testing.assert_allclose(fd.U, fourier_transform(t, flight.inputs, fd.omega, "linear"),
                               rtol=1e-13, atol=0)
    assert fd.settings["method"] == method and fd.settings["input_method"] == "linear"
    other = FrequencyData.from_flight(flight, band, step=step, method=method, input_method=method)
    np.testing.assert_allclose(other.U, fourier_transform(t, flight.inputs, fd.omega, method),
                               rtol=1e-13, atol=0)
    assert fd.natural == (step is None) and fd.duration == pytest.approx(t[-1], rel=1e-15)
    np.testing.assert_array_equal(fd.x_start, flight.outputs[0, :4])
    np.testing.assert_array_equal(fd.x_end, flight.outputs[-1, :4])


def test_from_flight_detrend_transforms_the_detrended_channels(flight):
    fd = FrequencyData.from_flight(flight, (0.3, 8.0), detrend=True)
    t = flight.t - flight.t[0]
    np.testing.assert_allclose(fd.Z, fourier_transform(t, endpoint_detrend(flight.outputs), fd.omega),
                               rtol=1e-13, atol=0)
    assert fd.detrended and Likelihood(LateralModel(AIRCRAFT, "III"), fd).boundary == "none"
    # detrended channels start and end at zero: x_start, x_end are those of the detrended data
    np.testing.assert_allclose(fd.x_start, 0, atol=1e-15)
    np.testing.assert_allclose(fd.x_end, 0, atol=1e-15)


def test_prediction_error_is_the_per_output_relative_norm(flight):
    model = LateralModel(AIRCRAFT, "III")
    # detrended: no boundary parameters, so the error is that of the model parameters alone
    L = Likelihood(model, FrequencyData.from_flight(flight, (0.3, 8.0), detrend=True))
    assert L.nuisance_names == ()
    theta = model.theta0 * 1.05
    err = prediction_error(L, theta)
    v = L.data.Z - model.response(theta, L.data.omega, L.data.U)
    expected = np.sqrt(np.sum(np.abs(v) ** 2, axis=0) / np.sum(np.abs(L.data.Z) ** 2, axis=0))
    names = ("beta", "p", "r", "phi", "ay")
    for i, name in enumerate(names):
        assert err[name] == pytest.approx(expected[i], rel=1e-6), name
    assert err["mean"] == pytest.approx(np.mean(expected), rel=1e-6)
    assert len(set(round(err[n], 8) for n in names)) == 5     # five different numbers
