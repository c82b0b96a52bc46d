"""Numerical edge cases: each is handled (regularised, documented) or reported in warnings.

Synthetic frequency-domain data of the model itself (no simulator, no boundary term):
omega = 2 pi k/30, k = 1..60, random complex inputs, complex Gaussian output noise of
a given fraction of each output's RMS. What happens in each case:

- noise-free data: the residual covariance S would be zero; ``iterations.regularised`` floors
  it at 1e-12 of each output's power and the fit lands on the truth to rounding;
- one output perfectly predicted (its S near singular): the same floor keeps S
  invertible and the fit stays within a few bounds of the truth;
- an output constant in the time domain (dead sensor): refused on read (DataError);
- omega = 0 and very large omega: ``predict`` and the unsteady transforms stay finite;
  omega -> 0 tends to the steady values (case I -> case II), omega -> inf to the direct
  feedthrough D with the state outputs falling as 1/omega;
- a parameter with no information (rudder never moved): no bound (NaN), held at its
  start, a warning naming it; the posterior is flat in it;
- a start far from the optimum: recovered from zeros; from the mirror image of the
  truth the fit does not converge and says so, and the equation-error start recovers it;
- eigenvalues crossing into instability (Cnb < 0): predict finite across the crossing,
  the likelihood and posterior finite, and the fit recovers an unstable truth (the
  frequency-domain output error holds on a finite record).
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest

from bayeslat.inference.posterior import Posterior
from bayeslat.errors import DataError
from bayeslat.data.record import FlightData, validate
from bayeslat.data.fourier import natural_grid, uniform_grid
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.names import OUTPUT_NAMES
from bayeslat.model.lateral import LateralModel
from bayeslat.aero.transforms import unsteady_terms

T = 30.0
OMEGA = 2 * math.pi * np.arange(1, 61) / T


@pytest.fixture(scope="module")
def navion():
    return LateralModel("navion", case="III")


def _with(model, **derivatives):
    return LateralModel(model.aircraft, case=model.case,
                        derivatives={**dict(model.aircraft.derivatives), **derivatives})


def _spectra(model, noise=0.05, seed=1, U=None):
    rng = np.random.default_rng(seed)
    if U is None:
        U = 0.01 * (rng.standard_normal((OMEGA.size, 2)) + 1j * rng.standard_normal((OMEGA.size, 2)))
    Y = model.response(model.theta0, OMEGA, U, None)
    sd = noise * np.sqrt(np.mean(np.abs(Y) ** 2, axis=0))
    Z = Y + sd * (rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape)) / math.sqrt(2)
    return FrequencyData(omega=OMEGA, Z=Z, U=U, duration=T, natural=True, detrended=False,
                         x_start=np.zeros(4), x_end=np.zeros(4), band=(OMEGA[0], OMEGA[-1]),
                         source="synthetic")


def _floor(Z):
    """iterations.regularised's floor of each output's noise variance (written out here:
    the test checks the fit against it)."""
    return 1e-24 + 1e-12 * np.mean(np.abs(Z) ** 2, axis=0)


# ----------------------------------------------------------------------- noise-free data
def test_noise_free_data_regularise_s_and_recover_the_truth_exactly(navion):
    data = _spectra(navion, noise=0.0)
    likelihood = Likelihood(navion, data, boundary="none")
    start = navion.theta0 * 1.2
    result = fit(likelihood, start)
    assert result.converged, result.warnings
    np.testing.assert_allclose(result.values, navion.theta0, rtol=1e-8, atol=1e-10)
    S = np.real(np.diag(result.noise_covariance))
    # zero residuals: S sits at the floor, positive definite, and everything stays finite
    assert np.all(S > 0) and np.all(S <= 1.01 * _floor(data.Z))
    assert np.linalg.cond(result.noise_covariance) < 1e6
    assert np.isfinite(result.log_likelihood) and np.all(np.isfinite(result.crb))
    assert np.all(result.crb < 1e-5)


def test_one_output_perfectly_predicted_keeps_s_invertible(navion):
    data = _spectra(navion, noise=0.05)
    Z = data.Z.copy()
    phi = OUTPUT_NAMES.index("phi")
    Z[:, phi] = navion.response(navion.theta0, OMEGA, data.U, None)[:, phi]
    likelihood = Likelihood(navion, dataclasses.replace(data, Z=Z), boundary="none")
    result = fit(likelihood)
    assert result.converged, result.warnings
    S = np.real(np.diag(result.noise_covariance))
    assert S[phi] == pytest.approx(_floor(Z)[phi], rel=0.01)          # floored, not zero
    others = np.delete(S, phi)
    assert np.all(others > 1e6 * S[phi])                               # near singular S ...
    assert np.all(np.isfinite(result.crb)) and np.isfinite(result.log_likelihood)
    assert np.all(np.abs(result.values - navion.theta0) < 5 * result.crb)   # ... handled
    posterior = Posterior(likelihood, result)
    assert np.isfinite(posterior.log_prob(result.values)[0])


def test_an_output_constant_in_time_is_refused_as_a_dead_sensor():
    n = 200
    t = np.arange(n) * 0.05
    outputs = 0.01 * np.column_stack([np.sin(t * (k + 1)) for k in range(5)])
    outputs[:, OUTPUT_NAMES.index("ay")] = 0.0
    inputs = 0.01 * np.column_stack([np.sin(t), np.zeros(n)])        # a constant input is fine
    data = FlightData(t=t, outputs=outputs, inputs=inputs, source="dead.csv")
    with pytest.raises(DataError, match=r"dead\.csv: column 'ay' is constant .*sensor"):
        validate(data)
    outputs[:, OUTPUT_NAMES.index("ay")] = 0.001 * np.cos(t)
    validate(FlightData(t=t, outputs=outputs, inputs=inputs, source="ok.csv"))


# ------------------------------------------------------------------- omega = 0 and huge
HUGE = np.array([1e3, 1e6, 1e9, 1e12])


@pytest.mark.parametrize("case", ["I", "II", "III"])
def test_predict_is_finite_at_omega_zero_and_at_huge_omega(case):
    model = LateralModel("navion-sweep30", case=case)
    omega = np.concatenate([[0.0, 1e-12], HUGE])
    with warnings.catch_warnings():
        warnings.simplefilter("error")                   # no overflow, no division by zero
        H = model.predict(model.theta0, omega)
        batch = model.predict(np.stack([model.theta0, model.theta0 * 0.9]), omega)
    assert np.all(np.isfinite(H)) and np.all(np.isfinite(batch))
    np.testing.assert_allclose(H[0], H[1], atol=1e-9 * np.abs(H[0]).max())   # the limit omega -> 0
    # rigid-body states fall at least as 1/omega, phi (the integral of p) as 1/omega^2
    # (the unsteady terms tend to constants) ...
    for name, order in (("beta", 1), ("p", 1), ("r", 1), ("phi", 2)):
        ratio = np.abs(H[-1, OUTPUT_NAMES.index(name)]) / np.abs(H[-2, OUTPUT_NAMES.index(name)])
        assert np.all(ratio <= 1.001 * (HUGE[-2] / HUGE[-1]) ** order), (name, ratio)
    # ... and a_y tends to its direct feedthrough
    ay = OUTPUT_NAMES.index("ay")
    np.testing.assert_allclose(H[-1, ay], H[-2, ay], rtol=1e-3, atol=1e-6 * np.abs(H[2:, ay]).max())


def test_case_one_at_omega_zero_is_the_steady_case_two():
    omega = np.array([0.0])
    one, two = (LateralModel("navion-sweep30", case=c) for c in ("I", "II"))
    np.testing.assert_allclose(one.predict(one.theta0, omega), two.predict(two.theta0, omega),
                               rtol=1e-9)


@pytest.mark.parametrize("case", ["I", "II"])
def test_unsteady_transforms_are_finite_at_the_ends(case):
    model = LateralModel("navion-sweep30", case=case)
    omega = np.concatenate([[0.0], HUGE])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        terms = unsteady_terms(model.forms, model.aircraft.a_v, model.aircraft.a_t, omega,
                               case=case)
    for P in terms:
        assert np.all(np.isfinite(P))
        np.testing.assert_allclose(P[-1], P[-2], rtol=1e-6, atol=1e-9)   # settle at infinity


def test_frequency_grids_never_hold_omega_zero():
    assert natural_grid(T, (0.0, 1.0))[0] == pytest.approx(2 * math.pi / T)
    with pytest.raises(DataError, match="0 < lo"):
        uniform_grid((0.0, 1.0), 0.1)


# ---------------------------------------------------------------- parameter with no info
def test_a_parameter_without_information_gets_no_bound_and_a_warning(navion):
    rng = np.random.default_rng(2)
    U = 0.01 * (rng.standard_normal((OMEGA.size, 2)) + 1j * rng.standard_normal((OMEGA.size, 2)))
    U[:, 0] = 0.0                                                     # the rudder never moved
    likelihood = Likelihood(navion, _spectra(navion, U=U), boundary="none")
    start = likelihood.theta0 + 0.01
    result = fit(likelihood, start)
    assert result.converged
    for name in ("Cydr", "Cldr", "Cndr"):
        i = result.names.index(name)
        assert math.isnan(result.crb[i]) and result.values[i] == start[i]
        assert any(w.startswith(f"{name}: no information") for w in result.warnings)
    informed = [i for i, n in enumerate(result.names) if n not in ("Cydr", "Cldr", "Cndr")]
    assert np.all(np.isfinite(result.crb[informed]))
    # the posterior is flat in it: its (finite) model bounds are its prior
    posterior = Posterior(likelihood, result)
    i = result.names.index("Cndr")
    moved = result.values.copy()
    moved[i] = 4.0
    assert posterior.log_prob(moved)[0] == pytest.approx(posterior.log_prob(result.values)[0],
                                                         rel=1e-12)


# --------------------------------------------------------------------------- far starts
def test_a_start_far_from_the_optimum(navion):
    likelihood = Likelihood(navion, _spectra(navion), boundary="none")
    truth = fit(likelihood)
    assert truth.converged
    from_zero = fit(likelihood, np.zeros_like(navion.theta0))
    assert from_zero.converged
    np.testing.assert_allclose(from_zero.values, truth.values, atol=1e-3 * np.max(truth.crb))
    mirrored = fit(likelihood, -navion.theta0)
    if mirrored.converged:
        np.testing.assert_allclose(mirrored.values, truth.values, atol=0.01 * np.max(truth.crb))
    else:
        assert any(w.startswith("not converged") for w in mirrored.warnings)
    recovered = fit(likelihood, equation_error_start(likelihood))
    np.testing.assert_allclose(recovered.values, truth.values, atol=1e-3 * np.max(truth.crb))


# --------------------------------------------------------------------------- instability
def test_predict_stays_finite_as_eigenvalues_cross_into_instability(navion):
    largest = []
    for cnb in np.linspace(0.071, -0.06, 27):
        model = _with(navion, Cnb=cnb)
        largest.append(np.max(np.real(model.eigenvalues())))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            H = model.predict(model.theta0, np.concatenate([[0.0], OMEGA, HUGE]))
        assert np.all(np.isfinite(H)), cnb
    assert largest[0] < 0 < largest[-1]                   # the sweep does cross


@pytest.fixture(scope="module")
def unstable_fit(navion):
    truth = _with(navion, Cnb=-0.05)
    assert np.max(np.real(truth.eigenvalues())) > 0.5     # a divergence doubling in ~1 s
    likelihood = Likelihood(navion, _spectra(truth, seed=5), boundary="none")
    return truth, likelihood, fit(likelihood, equation_error_start(likelihood))


def test_an_unstable_truth_is_recovered_in_the_frequency_domain(unstable_fit):
    truth, likelihood, result = unstable_fit
    assert result.converged, result.warnings
    assert np.all(np.abs(result.values - truth.theta0) < 3 * result.crb)
    assert np.max(np.real(likelihood.model.eigenvalues(result.values))) > 0
    posterior = Posterior(likelihood, result)
    ball = result.values + result.crb * np.random.default_rng(0).standard_normal((16, result.crb.size))
    assert np.all(np.isfinite(posterior.log_prob(ball)))


def test_an_unstable_estimate_is_reported_in_the_warnings(unstable_fit):
    _, _, result = unstable_fit
    assert any("unstable" in w for w in result.warnings)


def test_noise_free_data_say_so_in_the_warnings(navion):
    result = fit(Likelihood(navion, _spectra(navion, noise=0.0), boundary="none"))
    assert any("floor" in w for w in result.warnings)
