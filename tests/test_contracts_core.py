"""Contracts of the estimation path that the rest of the suite left unchecked.

Each test states one documented behaviour and checks it against an independent
computation (the function's definition written out in the test, or a second route to the
same number): the Fourier methods chosen in ``FrequencyData.from_flight`` and what it
records, the prediction error's per-output norm, the Fisher information as the Hessian of
the Whittle cost, the marginal likelihood against the profiled one, batches evaluated in
blocks, row pivoting of the batched LU, and the transforms where omega dt > 1.
"""

import math

import numpy as np
import pytest

from bayeslat.data.fourier import endpoint_detrend, fourier_transform
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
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


def test_from_flight_input_method_follows_the_hold_and_records_its_settings(flight):
    from dataclasses import replace
    held = dict(flight.metadata)
    held.pop("input_hold")
    held["aileron_sign"] = "sidpac"
    other = replace(flight, metadata=held, source="no-hold.csv")
    fd = FrequencyData.from_flight(other, (0.3, 8.0), method="spline")
    t = flight.t - flight.t[0]
    # no "linear" hold in the metadata: the inputs are transformed like the outputs
    np.testing.assert_allclose(fd.U, fourier_transform(t, flight.inputs, fd.omega, "spline"),
                               rtol=1e-13, atol=0)
    assert fd.source == "no-hold.csv"
    assert fd.settings == {"step_rad_s": None, "method": "spline", "input_method": "spline",
                           "detrend": False, "aileron_sign": "sidpac"}
    assert fd.band == (0.3, 8.0)


def test_fisher_is_the_hessian_of_the_whittle_cost_at_zero_residual():
    # noise-free spectra: at the truth the residuals vanish and the Gauss-Newton matrix
    # 2 Re sum J^H S^-1 J is the exact Hessian of -ln p(theta; S)
    model = LateralModel("navion", "III").with_parameters(
        **{n: {"free": False} for n in ("Cyb", "Cyp", "Cydr", "Cyda", "Clb", "Cldr", "Cnp")})
    omega = 2 * math.pi * np.arange(1, 40) / 20.0
    rng = np.random.default_rng(2)
    U = 0.01 * (rng.standard_normal((omega.size, 2)) + 1j * rng.standard_normal((omega.size, 2)))
    Z = model.response(model.theta0, omega, U)
    data = FrequencyData(omega=omega, Z=Z, U=U, duration=20.0, natural=True, detrended=False,
                         x_start=np.zeros(4), x_end=np.zeros(4), band=(omega[0], omega[-1]))
    L = Likelihood(model, data, boundary="none")
    S = np.diag(np.mean(np.abs(Z) ** 2, axis=0)) * 1e-4
    theta = model.theta0
    F = L.fisher(theta, S)
    n = theta.size
    h = 1e-4 * np.maximum(np.abs(theta), 0.01)
    H = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ei, ej = np.eye(n)[i] * h[i], np.eye(n)[j] * h[j]
            f = lambda d: -float(L.loglike(theta + d, S))
            H[i, j] = (f(ei + ej) - f(ei - ej) - f(ej - ei) + f(-ei - ej)) / (4 * h[i] * h[j])
    np.testing.assert_allclose(F, H, rtol=1e-4, atol=1e-6 * np.max(np.abs(F)))


def test_marginal_loglike_is_the_profiled_one_shifted_by_a_constant():
    # diagonal S profiled out: -m [sum ln(pi S_ii) + n]; marginalised: -m sum ln(m S_ii)
    model = LateralModel("navion", "III")
    omega = 2 * math.pi * np.arange(1, 40) / 20.0
    rng = np.random.default_rng(3)
    U = 0.01 * (rng.standard_normal((omega.size, 2)) + 1j * rng.standard_normal((omega.size, 2)))
    Z = model.response(model.theta0, omega, U) * (1 + 0.01 * rng.standard_normal((omega.size, 5)))
    data = FrequencyData(omega=omega, Z=Z, U=U, duration=20.0, natural=True, detrended=False,
                         x_start=np.zeros(4), x_end=np.zeros(4), band=(omega[0], omega[-1]))
    L = Likelihood(model, data, boundary="none")
    m, k = omega.size, 5
    thetas = model.theta0 * (1 + 0.05 * rng.standard_normal((3, model.theta0.size)))
    for th in thetas:
        v = L.residuals(th)
        direct = -m * np.sum(np.log(np.sum(np.abs(v) ** 2, axis=0)))
        assert L.marginal_loglike(th) == pytest.approx(direct, rel=1e-12)
        shift = m * k * math.log(math.pi) + m * k - m * k * math.log(m)
        assert L.marginal_loglike(th) == pytest.approx(L.loglike(th) + shift, rel=1e-12)
    np.testing.assert_allclose(L.marginal_loglike(thetas), [L.marginal_loglike(t) for t in thetas],
                               rtol=1e-12)


def test_large_batches_are_evaluated_in_blocks_that_agree_with_single_calls(flight):
    model = LateralModel(AIRCRAFT, "III")
    L = Likelihood(model, FrequencyData.from_flight(flight, (0.3, 8.0), step=0.15))
    rng = np.random.default_rng(5)
    batch = L.theta0 * (1 + 0.1 * rng.standard_normal((400, L.n))) + 1e-3 * rng.standard_normal((400, L.n))
    assert batch.shape[0] * L.data.m > 8192          # more than one block
    v = L.residuals(batch)
    assert v.shape == (400, L.data.m, 5)
    for i in (0, 1, 150, 399):
        np.testing.assert_allclose(v[i], L.residuals(batch[i]), rtol=1e-12, atol=1e-15)
    # model.response broadcasts over the same batch
    Y = model.response(batch[:3, :L.n_model], L.data.omega, L.data.U)
    assert Y.shape == (3, L.data.m, 5)
    np.testing.assert_allclose(Y[2], model.response(batch[2, :L.n_model], L.data.omega, L.data.U),
                               rtol=1e-12)


def test_batch_lu_pivots_where_the_diagonal_vanishes():
    from bayeslat.model.linalg import BatchLU
    rng = np.random.default_rng(8)
    A = rng.standard_normal((50, 4, 4)) + 1j * rng.standard_normal((50, 4, 4))
    A[:, 0, 0] = 0.0                                   # no solve without a row swap
    A[10:20] = A[10:20][:, [3, 2, 1, 0]]               # the largest entries off the diagonal
    b = rng.standard_normal((50, 4, 3)) + 0j
    np.testing.assert_allclose(BatchLU(A).solve(b), np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


def test_fourier_transform_is_exact_for_polynomials_where_omega_dt_exceeds_one():
    # coarse samples (dt = 0.5 s, omega dt up to 10): the spline reproduces a cubic and the
    # linear interpolant a line exactly, so both transforms are exact integrals
    from scipy.integrate import quad
    t = 0.5 * np.arange(11)
    omega = np.array([0.3, 1.5, 2.5, 4.0, 9.0, 20.0])
    for method, f in (("spline", lambda s: 0.2 * s ** 3 - s ** 2 + 0.5 * s - 1.0),
                      ("linear", lambda s: 0.7 * s - 2.0)):
        ref = np.array([quad(lambda s: f(s) * np.cos(w * s), 0, 5, limit=400)[0]
                        - 1j * quad(lambda s: f(s) * np.sin(w * s), 0, 5, limit=400)[0]
                        for w in omega])
        got = fourier_transform(t, f(t), omega, method)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-11)


def test_batch_solve_matches_numpy():
    from bayeslat.model.linalg import batch_solve
    rng = np.random.default_rng(9)
    A = rng.standard_normal((3, 7, 4, 4)) + 1j * rng.standard_normal((3, 7, 4, 4))
    b = rng.standard_normal((3, 7, 4, 2)) + 1j * rng.standard_normal((3, 7, 4, 2))
    np.testing.assert_allclose(batch_solve(A, b), np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


def test_fit_json_and_as_dict_report_the_fit_itself(flight):
    from bayeslat.inference.mle import fit, fit_json
    model = LateralModel(AIRCRAFT, "III").with_parameters(Cyda={"free": False})
    L = Likelihood(model, FrequencyData.from_flight(flight, (0.3, 8.0)))
    r = fit(L, L.theta0)
    doc = fit_json(r, L)
    assert doc["converged"] is bool(r.converged) and doc["iterations"] == r.iterations
    assert doc["outputs"] == ["beta", "p", "r", "phi", "ay"]
    assert doc["free_parameters"] == list(L.names) and doc["n_frequencies"] == L.data.m
    assert doc["boundary"] == "delta" and doc["grid"] == "natural 2*pi*k/T"
    for i, name in enumerate(L.names):
        entry = doc["parameters"][name]
        assert entry == {"value": r.values[i], "crb": r.crb[i], "bound": r.bounds[i],
                         "fixed": False}
    assert doc["parameters"]["Cyda"] == {"value": 0.0, "crb": None, "bound": None, "fixed": True}
    k = r.n_model
    assert doc["correlation"]["parameters"] == list(L.names[:k])
    np.testing.assert_allclose(doc["correlation"]["matrix"], r.correlation[:k, :k], rtol=1e-15)
    np.testing.assert_allclose(doc["noise_covariance"], np.real(r.noise_covariance), rtol=1e-15)
