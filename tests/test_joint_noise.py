"""Several maneuvers with turbulence in the noise model, and their posterior.

Independent references: each segment's own ProcessNoiseLikelihood (its log-likelihood,
score and Fisher information) for the joint sums; the simulation's truth (the
time-domain simulator's turbulence, not the likelihood's model of it) for the estimates;
the binomial mixture's tail by Monte Carlo for the threshold; the joint MLE and its
bounds for the posterior.
"""

import json
import math

import numpy as np
import pytest
from conftest import assert_posterior_matches_bound

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.estimate import estimate, mixture_threshold
from bayeslat.inference.joint import JointLikelihood
from bayeslat.inference.joint_noise import JointProcessNoiseLikelihood, white_state
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.inference.process_noise import (JointNoiseState, NoiseState,
                                              ProcessNoiseLikelihood)
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight
from bayeslat.sim.turbulence import Turbulence

AC = "navion-sweep30"
GUST = Turbulence("beta_gust", 0.003, L=533 * 0.3048)
CHANNELS = ("beta_gust", "r_process")


def _turbulent(seed, input="paper"):
    data = simulate_flight(AC, input=input, case="III", noise=0.02, seed=seed, duration=30.0,
                           dt=0.02, turbulence=[GUST], turbulence_seed=seed)
    return Likelihood(LateralModel(AC, "III"), FrequencyData.from_flight(data, (0.1, 10.0)))


@pytest.fixture(scope="module")
def turbulent():
    La, Lb = _turbulent(11), _turbulent(12, input="3211")
    return La, Lb, JointLikelihood([La, Lb])


def _states(segments, theta, joint):
    """Two distinct noise models (each segment its own R, levels and time constants)."""
    states = []
    for s, (L, sigma2, tau) in enumerate(zip(segments, ([4e-6, 1e-4], [9e-6, 3e-5]),
                                             ([2.0, 0.5], [1.2, 0.8]))):
        R = np.real(np.diag(L.noise_covariance(L.residuals(joint.segment_theta(theta, s)))))
        states.append(NoiseState(CHANNELS, R, np.array(sigma2), np.array(tau)))
    return JointNoiseState(tuple(states))


def test_joint_loglike_score_and_information_are_the_segments_sums(turbulent):
    La, Lb, joint = turbulent
    P = JointProcessNoiseLikelihood(joint, CHANNELS)
    rng = np.random.default_rng(3)
    theta = joint.theta0 * (1 + 0.02 * rng.standard_normal(joint.n))
    state = _states((La, Lb), theta, joint)
    psi = P.pack(theta, state)
    assert psi.size == len(P.names) == joint.n + 2 * (5 + 2 * len(CHANNELS))
    ll, g, F, _, _ = P.score_and_information(psi)
    # the references: each segment's own likelihood at its own parameters
    expected_ll, expected_g = 0.0, np.zeros(psi.size)
    expected_F = np.zeros((psi.size, psi.size))
    for s, (L, st) in enumerate(zip((La, Lb), state.segments)):
        Ps = ProcessNoiseLikelihood(L, CHANNELS)
        psi_s = Ps.pack(theta[joint.segment_columns(s)], st)
        np.testing.assert_array_equal(P.segment_psi(psi, s), psi_s)
        ll_s, g_s, F_s, _, _ = Ps.score_and_information(psi_s)
        assert ll_s == pytest.approx(Ps.loglike(psi_s), rel=1e-12)
        # where segment s's psi_s sits in the joint vector, found by name
        names_s = [n if i < L.n_model else f"s{s + 1}.{n}" for i, n in enumerate(Ps.names)]
        idx = [P.names.index(n) for n in names_s]
        expected_ll += ll_s
        expected_g[idx] += g_s
        expected_F[np.ix_(idx, idx)] += F_s
    assert ll == pytest.approx(expected_ll, rel=1e-12)
    assert P.loglike(psi) == pytest.approx(expected_ll, rel=1e-12)
    assert P.per_frequency_loglike(psi).sum() == pytest.approx(expected_ll, rel=1e-12)
    np.testing.assert_allclose(g, expected_g, rtol=1e-10, atol=1e-10 * np.abs(g).max())
    np.testing.assert_allclose(F, expected_F, rtol=1e-10, atol=1e-12 * np.abs(F).max())
    # the segments share the model parameters only: no noise parameter of one segment
    # meets the other's
    n1 = [i for i, n in enumerate(P.names) if n.startswith("s1.")]
    n2 = [i for i, n in enumerate(P.names) if n.startswith("s2.")]
    assert not np.any(F[np.ix_(n1, n2)])
    # the batch (Woodbury) form the posterior evaluates equals the dense one
    batch = theta + 1e-4 * rng.standard_normal((3, joint.n))
    dense = np.stack([P.per_frequency_loglike(P.pack(b, state)) for b in batch])
    np.testing.assert_allclose(P.batch_per_frequency(batch, state), dense, rtol=1e-10,
                               atol=1e-8)
    # unpack inverts pack
    theta_back, state_back = P.unpack(psi)
    np.testing.assert_allclose(theta_back, theta)
    for a, b in zip(state_back.segments, state.segments):
        np.testing.assert_allclose(a.sigma2, b.sigma2, rtol=1e-12)
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-12)


def test_the_threshold_of_several_boundary_intensities_is_the_binomial_mixture():
    assert mixture_threshold(0.01, 2, 1) == pytest.approx(mixture_threshold(0.005), rel=1e-12)
    rng = np.random.default_rng(0)
    for n_boundary in (2, 3):
        # each intensity's statistic: 0 with probability 1/2, else chi2(1)
        draws = (rng.standard_normal((400_000, n_boundary)) ** 2
                 * (rng.random((400_000, n_boundary)) < 0.5)).sum(axis=1)
        c = mixture_threshold(0.05, 1, n_boundary)
        assert np.mean(draws > c) == pytest.approx(0.05, abs=0.002), n_boundary
        assert c > mixture_threshold(0.05, 1, n_boundary - 1)


@pytest.fixture(scope="module")
def joint_fit(turbulent):
    *_, joint = turbulent
    return estimate(joint, process_noise="auto")


def test_two_turbulent_maneuvers_turn_the_gust_on_and_recover_the_truth(turbulent, joint_fit):
    La, Lb, joint = turbulent
    r = joint_fit
    model = r.noise_model
    tests = model["tests"]
    print("selection:", [(t["disturbance"], round(t["statistic"], 1), round(t["threshold"], 2),
                          t["accepted"]) for t in tests])
    assert model["decision"] == "on" and tests[0]["disturbance"] == "beta_gust"
    assert tests[0]["statistic"] > tests[0]["threshold"]
    assert model["per_segment"] and set(model["segments"]) == {"s1", "s2"}
    assert "beta_gust" in r.noise_state.channels
    # both maneuvers flew in the same gust (sigma 0.003 rad): each its own intensity, both on
    for label in ("s1", "s2"):
        sigma = model["segments"][label]["disturbances"]["beta_gust"]["sigma"]
        print(f"{label}: beta_gust sigma {sigma:.4f} rad (simulated 0.003)")
        assert sigma > 0
    n = joint.n_model
    z = (r.values[:n] - joint.model.theta0) / r.bounds[:n]
    print("max |z| of the joint process-noise estimates:", float(np.max(np.abs(z))))
    assert r.converged
    assert np.all(np.abs(z) <= 3), dict(zip(joint.names, z))
    # its log-likelihood is the sum of the segments' at their own noise models
    parts = 0.0
    for s, (L, st) in enumerate(zip((La, Lb), r.noise_state.segments)):
        Ps = ProcessNoiseLikelihood(L, st.channels)
        parts += Ps.loglike(Ps.pack(r.values[joint.segment_columns(s)], st))
    assert r.log_likelihood == pytest.approx(parts, rel=1e-12)
    # the bounds of two maneuvers against each maneuver's own process-noise fit: about
    # 1/sqrt(2) for two equally informative ones
    singles = [estimate(L, process_noise="auto") for L in (La, Lb)]
    ratios = [float(np.median(r.recommended[:n] / one.recommended[:n])) for one in singles]
    print("median joint/one-maneuver process-noise bound ratio:", ratios)
    for one in singles:
        assert one.noise_model["decision"] == "on"
    assert all(0.5 <= ratio <= 0.9 for ratio in ratios)


def test_white_noise_maneuvers_keep_process_noise_off():
    data = [simulate_flight(AC, input=form, case="III", noise=0.02, seed=seed, duration=30.0)
            for seed, form in ((21, "paper"), (22, "3211"))]
    joint = JointLikelihood([Likelihood(LateralModel(AC, "III"),
                                        FrequencyData.from_flight(d, (0.1, 10.0)))
                             for d in data])
    r = estimate(joint, process_noise="auto")
    assert r.noise_model["decision"] == "off", r.noise_model["tests"]
    assert r.noise_state is None


def test_white_state_of_a_joint_fit_is_each_segments_diagonal(turbulent):
    La, Lb, joint = turbulent
    white = fit(La, equation_error_start(La))
    state = white_state(La, white.noise_covariance)
    np.testing.assert_array_equal(state.R, np.real(np.diag(white.noise_covariance)))
    S = np.zeros((10, 10))
    S[range(10), range(10)] = np.arange(1, 11)
    joint_state = white_state(joint, S)
    np.testing.assert_array_equal(joint_state.segments[1].R, np.arange(6, 11))


# ----- the posterior of several maneuvers

def _white_joint():
    data = [simulate_flight("navion", input=form, case="III", noise=0.05, seed=seed)
            for seed, form in ((1, "doublet"), (2, "3211"))]
    return JointLikelihood([Likelihood(LateralModel("navion", "III"),
                                       FrequencyData.from_flight(d)) for d in data])


def test_joint_posterior_matches_the_joint_mle_and_its_bounds():
    from bayeslat.inference.posterior import Posterior
    from bayeslat.inference.sampler import sample

    joint = _white_joint()
    r = estimate(joint, process_noise="off")
    post = Posterior(joint, r)
    assert post.m == sum(seg.data.m for seg in joint.segments)
    assert post.describe()["n_segments"] == 2
    # at the MLE the posterior's likelihood is the sum of the segments' own
    S = r.noise_covariance
    expected = sum(seg.per_frequency_loglike(r.values[joint.segment_columns(s)], Ss).sum()
                   for s, (seg, Ss) in enumerate(zip(joint.segments, joint.blocks(S))))
    assert post.log_likelihood(r.values[None])[0] == pytest.approx(expected, rel=1e-12)
    res = sample(post, walkers=48, steps=1500, burn=300, seed=3)
    shift = (res.mean[:joint.n_model] - r.values[:joint.n_model]) / r.bounds[:joint.n_model]
    ratio = res.sd[:joint.n_model] / r.bounds[:joint.n_model]
    print(f"joint posterior: max |mean - MLE|/bound {np.max(np.abs(shift)):.3f}, "
          f"sd/bound {ratio.min():.3f}-{ratio.max():.3f}")
    assert_posterior_matches_bound(r, res, joint.n_model)


def test_joint_posterior_with_turbulence_evaluates_each_segments_noise_model(turbulent,
                                                                            joint_fit):
    from bayeslat.inference.posterior import Posterior

    La, Lb, joint = turbulent
    post = Posterior(joint, joint_fit)
    assert post.adjustment is not None       # the bounds include the noise model's
    # at the MLE the adjustment is the identity: each segment's own noise model
    expected = np.concatenate([
        ProcessNoiseLikelihood(L, st.channels).per_frequency_loglike(
            ProcessNoiseLikelihood(L, st.channels).pack(joint_fit.values[joint.segment_columns(s)],
                                                        st))
        for s, (L, st) in enumerate(zip((La, Lb), joint_fit.noise_state.segments))])
    np.testing.assert_allclose(post.log_likelihood_per_frequency(joint_fit.values[None])[0],
                               expected, rtol=1e-10)


def test_sample_command_takes_several_maneuvers(tmp_path, capsys):
    import arviz as az
    from conftest import run_cli

    from bayeslat.data.io import write_flight_data

    for name, (seed, form) in (("a", (1, "doublet")), ("b", (2, "3211"))):
        write_flight_data(simulate_flight("navion", input=form, case="III", noise=0.05,
                                          seed=seed), tmp_path / f"{name}.csv")
    code, _, err = run_cli(capsys, "sample", tmp_path / "a.csv", tmp_path / "b.csv",
                           "-o", tmp_path / "post.nc", "--walkers", "48", "--steps", "60",
                           "--burn", "10", "--no-progress", "--pointwise")
    assert code in (0, 3), err
    idata = az.from_netcdf(tmp_path / "post.nc")
    posterior = idata["posterior"] if hasattr(idata, "children") else idata.posterior
    assert "s2.dx_beta" in posterior.data_vars and "Cnr" in posterior.data_vars
    assert posterior.attrs["n_segments"] == 2
    joint = _white_joint()
    assert idata["log_likelihood"]["Z"].shape[-1] == joint.n_frequencies
    assert "estimation" not in posterior.attrs
