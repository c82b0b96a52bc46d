"""Measured data: the NASA Twin Otter against SIDPAC's published estimates (Example 7.1)."""

import json
import math

import numpy as np
import pytest

from bayeslat.data.sidpac import load_twin_otter
from bayeslat.inference.likelihood import Likelihood
from bayeslat.data.frequency import FrequencyData
from bayeslat.datasets.twin_otter import data_folder
from bayeslat.inference.mle import equation_error_start, fit, prediction_error
from bayeslat.model.lateral import LateralModel

DATA = data_folder()
pytestmark = pytest.mark.skipif(not (DATA / "reference.json").exists(),
                                reason="Twin Otter data not found")
# bayeslat's aileron sign is SIDPAC's negated: the aileron derivatives flip sign.
SIGN = {"Clda": -1.0, "Cnda": -1.0}


BAND = (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9)   # 0.1-1.5 Hz


def _likelihood(maneuver, noise):
    data, aircraft = load_twin_otter(DATA / f"totter_f1_{maneuver}_data.mat")
    fdata = FrequencyData.from_flight(data, BAND, step=2 * math.pi * 0.02, detrend=True)
    return Likelihood(LateralModel(aircraft, "III"), fdata, noise=noise)


def _fit(noise):
    L = _likelihood("017", noise)
    return fit(L, equation_error_start(L)), L.data


@pytest.fixture(scope="module")
def reference():
    return json.loads((DATA / "reference.json").read_text())["frequency_domain_output_error"]


def test_sidpac_weighting_reproduces_published_estimates_and_bounds(reference):
    result, fdata = _fit("sidpac")
    assert result.converged and fdata.m == 71
    for name, published in reference["estimate"].items():
        bound = reference["cramer_rao"][name]
        ours = SIGN.get(name, 1.0) * result.value(name)
        # the estimates agree to within 0.16 published bounds (our spline transform
        # against SIDPAC's rectangle sums)
        assert abs(ours - published) <= 0.25 * bound, (name, ours, published, bound)
        # SIDPAC's information matrix omits the factor 2 of the complex-Gaussian
        # Fisher information: its bounds are sqrt(2) times ours. They agree within
        # 0.7 %; the published bounds have two or three digits (0.00055: +-0.9 %).
        assert math.sqrt(2) * result.bound(name) == pytest.approx(bound, rel=0.02), name
    # the zoom grid (0.02 Hz on a 20 s record) is finer than 2 pi/T: the recommended bound
    # carries the correction for the bins' correlation, sqrt(2 pi/(T d_omega)) ~ 1.58
    assert "finer than 2 pi/T" in result.bound_method
    ratio = result.bounds[:result.n_model] / result.crb[:result.n_model]
    np.testing.assert_allclose(ratio, math.sqrt((2 * math.pi / 20.0) / (2 * math.pi * 0.02)), rtol=0.02)


def test_diagonal_weighting_differs_but_stays_close(reference):
    # Not SIDPAC's weighting: the estimates move by up to a few published bounds.
    result, _ = _fit("diagonal")
    dev = [abs(SIGN.get(n, 1.0) * result.value(n) - v) / reference["cramer_rao"][n]
           for n, v in reference["estimate"].items()]
    assert result.converged and 0.5 < max(dev) < 5.0


def test_f1_017_estimates_predict_f1_014():
    """Validation maneuver: the 017 estimates predict 014 nearly as well as 017 fits itself."""
    result, _ = _fit("sidpac")
    fit_error = prediction_error(_likelihood("017", "sidpac"), result.values)
    pred_error = prediction_error(_likelihood("014", "sidpac"), result.values)
    print("f1_017 fit error", {k: round(v, 4) for k, v in fit_error.items()})
    print("f1_014 prediction error", {k: round(v, 4) for k, v in pred_error.items()})
    # an independent yardstick: the model with every derivative zero predicts nothing
    zero = prediction_error(_likelihood("014", "sidpac"), 0 * result.values)
    assert pred_error["mean"] < 0.35 * zero["mean"]
    assert fit_error["mean"] <= pred_error["mean"]


@pytest.mark.parametrize("maneuver", ["017", "014"])
@pytest.mark.parametrize("noise", ["sidpac", "full", "diagonal"])
def test_fits_end_at_the_fixed_point_of_their_noise_form(maneuver, noise):
    """With the default budget every form converges on both maneuvers, and where it says
    so theta and S are each other's answer: S re-estimated from the final residuals is
    the S returned, and the Gauss-Newton step at it is below 1e-4 of a bound in every
    parameter. (The alternation of S and theta contracts by ~0.97 per step under SIDPAC's
    weighting on f1_014: unaccelerated it stopped at the budget, not converged.)"""
    from bayeslat.inference.iterations import regularised
    from bayeslat.inference.likelihood import information, score

    L = _likelihood(maneuver, noise)
    r = fit(L, equation_error_start(L))
    assert r.converged, r.warnings
    v, J = L.residuals_and_jacobian(r.values)
    S = regularised(L.noise_covariance(v), L.data.Z)
    np.testing.assert_allclose(S, r.noise_covariance, rtol=1e-12, atol=0)
    Sinv = np.linalg.inv(S)
    F = information(J, Sinv)
    step = np.linalg.solve(F, score(J, Sinv, v))
    assert np.max(np.abs(step) * np.sqrt(np.diag(F))) < 1e-4
