"""Process noise in the likelihood: exact gradients, the Woodbury form, the decision by
evidence, and no loss without turbulence.

Turbulent spectra here are drawn in the frequency domain from the model's own
disturbance transfer (complex Gaussian bins with variance T Phi(omega)); the Monte Carlo
checks with turbulence from the independent time-domain simulator are in
tests/test_turbulence_bounds.py.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import assert_posterior_matches_bound

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.estimate import estimate, mixture_threshold
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.inference.process_noise import NoiseState, ProcessNoiseLikelihood
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, simulate_flight

AC = "navion-sweep30"
TAU = 533 * 0.3048 / 53.6          # 533 ft scale length at ~176 ft/s


@pytest.fixture(scope="module")
def clean():
    data = simulate_flight(AC, input="paper", case="III", noise=0.0, duration=30.0, dt=0.02)
    return data, FrequencyData.from_flight(data, (0.1, 10.0))


def _turbulent(fd, model, seed, channels=("beta_gust",), sigma=(0.003,), noise=0.02):
    """Z + G d + white noise, d complex Gaussian of variance T Phi per bin."""
    _, _, _, G, _ = model.response_and_disturbances(model.theta0, fd.omega, fd.U, None, channels)
    state = NoiseState(tuple(channels), np.ones(5), np.square(sigma), np.full(len(channels), TAU))
    phi = state.phi(fd.omega)
    rng = np.random.default_rng(seed)
    d = np.sqrt(fd.duration * phi / 2) * (rng.standard_normal(phi.shape)
                                          + 1j * rng.standard_normal(phi.shape))
    R = noise ** 2 * np.mean(np.abs(fd.Z) ** 2, axis=0)
    e = np.sqrt(R / 2) * (rng.standard_normal(fd.Z.shape) + 1j * rng.standard_normal(fd.Z.shape))
    return replace(fd, Z=fd.Z + np.einsum("kic,kc->ki", G, d) + e)


def test_score_is_the_gradient_of_the_loglikelihood(clean):
    _, fd = clean
    model = LateralModel(AC, "III")
    L = Likelihood(model, _turbulent(fd, model, 0))
    P = ProcessNoiseLikelihood(L, ("beta_gust", "r_process"))
    white = fit(L, equation_error_start(L))
    state = NoiseState(P.channels, np.real(np.diag(white.noise_covariance)),
                       np.array([4e-6, 1e-4]), np.array([2.0, 0.5]))
    psi = P.pack(white.values, state)
    ll, score, F, _, _ = P.score_and_information(psi)
    assert ll == pytest.approx(P.loglike(psi), rel=1e-12)
    for i in range(psi.size):
        h = 1e-5 * max(abs(psi[i]), 1e-3)
        e = np.zeros_like(psi)
        e[i] = h
        fd_grad = (P.loglike(psi + e) - P.loglike(psi - e)) / (2 * h)
        assert score[i] == pytest.approx(fd_grad, rel=2e-4, abs=1e-6 * np.abs(score).max()), P.names[i]
    assert np.all(np.linalg.eigvalsh(F) > -1e-8 * np.abs(F).max())


def test_woodbury_batch_equals_the_dense_per_frequency_form(clean):
    _, fd = clean
    model = LateralModel(AC, "III")
    L = Likelihood(model, _turbulent(fd, model, 1))
    for channels in (("beta_gust",), ("beta_gust", "p_process")):
        P = ProcessNoiseLikelihood(L, channels)
        state = NoiseState(channels, np.full(5, 1e-5), np.full(len(channels), 3e-6),
                           np.full(len(channels), 1.5))
        rng = np.random.default_rng(2)
        batch = L.theta0 + 1e-3 * rng.standard_normal((4, L.n))
        woodbury = P.batch_per_frequency(batch, state)
        dense = np.stack([P.per_frequency_loglike(P.pack(b, state)) for b in batch])
        np.testing.assert_allclose(woodbury, dense, rtol=1e-11, atol=1e-9)


def test_boundary_threshold_is_the_chi2_mixture():
    # P(chi2_1 > c) = 2 alpha for the 50:50 mixture of chi2_0 and chi2_1
    assert mixture_threshold(0.05) == pytest.approx(2.705543, rel=1e-5)
    assert mixture_threshold(0.01, 2) == pytest.approx(mixture_threshold(0.005), rel=1e-12)


def test_without_turbulence_estimates_and_bounds_are_as_before(clean):
    data, _ = clean
    model = LateralModel(AC, "III")
    noisy = replace(data, outputs=add_noise(data.outputs, 0.05, 4))
    L = Likelihood(model, FrequencyData.from_flight(noisy, (0.1, 10.0)))
    white = fit(L, equation_error_start(L))
    auto = estimate(L, process_noise="auto")
    assert auto.noise_model["decision"] == "off"
    np.testing.assert_array_equal(auto.values, white.values)
    np.testing.assert_array_equal(auto.bounds, white.crb)


def test_turbulence_is_found_and_its_intensity_recovered(clean):
    _, fd = clean
    model = LateralModel(AC, "III")
    # intensity and time constant trade off where the spectrum's corner lies near the
    # band's lower edge; the spectrum level in the band is what the data fix
    omega = np.array([0.5, 2.0])
    truth_phi = NoiseState(("beta_gust",), np.ones(5), np.array([0.003 ** 2]),
                           np.array([TAU])).phi(omega)[:, 0]
    ratios = []
    for seed in range(4):
        L = Likelihood(model, _turbulent(fd, model, 10 + seed))
        r = estimate(L, process_noise="auto", candidates=("beta_gust", "p_process"))
        assert r.noise_model["decision"] == "on"
        assert r.noise_model["tests"][0]["disturbance"] == "beta_gust"
        ratios.append(r.noise_state.phi(omega)[:, 0] / truth_phi)
        k = L.n_model
        assert np.all(np.abs(r.values[:k] - model.theta0) <= 4 * r.bounds[:k])
    level = np.exp(np.mean(np.log(ratios), axis=0))
    assert np.all((level > 0.6) & (level < 1.6)), level


def test_roll_equation_disturbance_alone_is_attributed_to_roll(clean):
    _, fd = clean
    model = LateralModel(AC, "III")
    L = Likelihood(model, _turbulent(fd, model, 3, channels=("p_process",), sigma=(0.05,)))
    r = estimate(L, process_noise="auto")
    accepted = [t["disturbance"] for t in r.noise_model["tests"] if t["accepted"]]
    assert accepted and accepted[0] == "p_process"
    k = L.n_model
    assert np.all(np.abs(r.values[:k] - model.theta0) <= 4 * r.bounds[:k])


def test_process_noise_is_off_with_sidpac_weighting_and_refused_names(clean):
    _, fd = clean
    model = LateralModel(AC, "III")
    L = Likelihood(model, fd, noise="full")
    r = estimate(L, process_noise="auto")
    assert r.noise_model["decision"] == "off" and "diagonal" in r.noise_model["reason"]
    with pytest.raises(Exception, match="process-noise mode"):
        estimate(L, process_noise="maybe")
    assert math.isfinite(r.log_likelihood)


def test_posterior_with_process_noise_matches_the_mle_and_its_bound(clean):
    from bayeslat.inference.posterior import Posterior
    from bayeslat.inference.sampler import sample

    _, fd = clean
    model = LateralModel(AC, "III")
    L = Likelihood(model, _turbulent(fd, model, 5))
    r = estimate(L, process_noise="on", candidates=("beta_gust",))
    post = Posterior(L, r)
    assert post.describe()["likelihood_adjusted"] == 1
    res = sample(post, walkers=48, steps=1500, burn=300, seed=3)
    assert_posterior_matches_bound(r, res, L.n_model)
