"""Likelihood object: exact sensitivities, Whittle forms, MLE on synthetic spectra."""

import math

import numpy as np
import pytest

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit
from bayeslat.model.lateral import LateralModel


def _spectral_data(model, boundary_dx, noise=0.0, seed=0, natural=True):
    T = 30.0
    omega = 2 * math.pi * np.arange(1, 60) / T if natural else np.linspace(0.2, 12, 59)
    rng = np.random.default_rng(seed)
    U = 0.01 * (rng.standard_normal((omega.size, 2)) + 1j * rng.standard_normal((omega.size, 2)))
    if natural:
        dx = np.broadcast_to(boundary_dx, (omega.size, 4)).astype(complex)
        x0, xT = np.zeros(4), boundary_dx
    else:
        x0, xT = boundary_dx[:4], boundary_dx[4:]
        dx = xT[None] * np.exp(-1j * omega * T)[:, None] - x0[None]
    Y = model.response(model.theta0, omega, U, dx)
    Z = Y + noise * (rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape))
    return FrequencyData(omega=omega, Z=Z, U=U, duration=T, natural=natural,
                         detrended=False, x_start=x0 * 0, x_end=xT * 0,
                         band=(omega[0], omega[-1]))


@pytest.mark.parametrize("natural", [True, False])
@pytest.mark.parametrize("ay", ["side_force", "kinematic"])
def test_sensitivities_match_finite_differences(natural, ay):
    model = LateralModel("navion", ay=ay).with_parameters(Cyr={"free": True})
    dx = np.array([0.01, -0.02, 0.005, 0.03]) if natural else np.linspace(-0.02, 0.02, 8)
    L = Likelihood(model, _spectral_data(model, dx, natural=natural))
    theta = L.theta0 * 1.1 + 0.003
    v, J = L.residuals_and_jacobian(theta)
    np.testing.assert_allclose(v, L.residuals(theta), rtol=1e-12, atol=1e-15)
    h = 1e-6
    for i in range(L.n):
        e = np.zeros(L.n)
        e[i] = h
        fd = -(L.residuals(theta + e) - L.residuals(theta - e)) / (2 * h)
        scale = np.max(np.abs(J[..., i]))
        assert scale > 0
        assert np.max(np.abs(fd - J[..., i])) <= 1e-6 * scale, L.names[i]


def test_noise_free_spectra_recover_truth_from_a_far_start():
    model = LateralModel("navion-sweep30")
    dx = np.array([0.01, -0.02, 0.005, 0.03])
    L = Likelihood(model, _spectral_data(model, dx))
    start = np.concatenate([model.theta0 * 1.3 + 0.01, np.zeros(4)])
    result = fit(L, start)
    assert result.converged
    truth = np.concatenate([model.theta0, dx])
    np.testing.assert_allclose(result.values, truth, rtol=1e-8, atol=1e-10)


def test_profiled_loglike_equals_plugin_at_the_estimate():
    model = LateralModel("navion")
    L = Likelihood(model, _spectral_data(model, np.zeros(4), noise=1e-3, seed=3))
    th = L.theta0
    S = L.noise_covariance(L.residuals(th))
    # at S = S_hat(theta) the plug-in quadratic form is m * n_out exactly
    assert L.loglike(th) == pytest.approx(L.loglike(th, S), rel=1e-12)
    # batched evaluation equals single evaluations
    batch = th + 1e-3 * np.random.default_rng(0).standard_normal((5, th.size))
    np.testing.assert_allclose(L.loglike(batch, S), [L.loglike(b, S) for b in batch], rtol=1e-12)


def test_complex_gaussian_noise_bounds_match_monte_carlo():
    # Frequency-domain Monte Carlo: independent complex Gaussian noise of known S.
    model = LateralModel("navion-sweep30")
    truth = model.theta0
    estimates, bounds = [], []
    for seed in range(60):
        data = _spectral_data(model, np.zeros(4), noise=2e-4, seed=100 + seed)
        L = Likelihood(model, data, boundary="none")
        r = fit(L, truth)
        estimates.append(r.values)
        bounds.append(r.crb)
    sd = np.std(estimates, axis=0, ddof=1)
    crb = np.mean(bounds, axis=0)
    ratio = sd / crb
    # 60 seeds: each sample sd scatters by ~9 % (1/sqrt(2*59)); allow 3 sigma.
    assert np.all(np.abs(ratio - 1) < 0.30), ratio
    # The mean over the 14 parameters scatters by ~3 %: a factor sqrt(2) (0.71 or 1.41)
    # in every bound, the complex-Gaussian factor 2 of F forgotten or doubled, cannot
    # pass. (S is estimated from 59 x 5 residuals, which lifts the ratio by ~2 %.)
    assert abs(np.mean(ratio) - 1) < 0.12, np.mean(ratio)


def test_convergence_flag_follows_the_optimum_not_the_noise_loop():
    """Noise-free data: the fit sits at the truth and says converged; stopped after two
    steps from a far start it says not converged. (With a single noise update allowed,
    max_outer=1, the optimum check at S's floor hangs on rounding: not asserted.)"""
    from bayeslat.data.frequency import FrequencyData as FD
    from bayeslat.inference.mle import equation_error_start, fit
    from bayeslat.sim.simulate import simulate_flight

    data = simulate_flight("navion-sweep30", input="paper", case="III", duration=30.0, dt=0.02)
    model = LateralModel("navion-sweep30", "III")
    L = Likelihood(model, FD.from_flight(data, (0.1, 10.0)))
    exact = fit(L, equation_error_start(L))
    assert exact.converged, exact.warnings
    np.testing.assert_allclose(exact.model_values, model.theta0, atol=1e-5)
    early = fit(L, L.theta0 * 0.5, max_iter=2)
    assert not early.converged and any("not converged" in w for w in early.warnings)
