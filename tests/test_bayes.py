"""Posterior sampling, convergence report, InferenceData files, LOO and overlaps.

Test data are synthetic spectra of the model itself (no simulator): omega = 2 pi k/30,
k = 1..60, random complex inputs, complex Gaussian noise of known standard deviation, no
boundary term. With 5 % noise the output-error problem is nearly linear-Gaussian, so the
posterior must reproduce the MLE and its Cramer-Rao bounds.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from bayeslat.inference.arviz_io import load_netcdf, save_netcdf, to_inference_data
from bayeslat.inference.compare import (compare_models, crosscheck, format_table, overlap,
                                        posterior_shifts)
from bayeslat.inference.posterior import Posterior
from bayeslat.inference.sampler import sample
from bayeslat.errors import ModelError, OutputExistsError
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit
from bayeslat.model.lateral import LateralModel
from bayeslat.plots import posterior as posterior_plots

T = 30.0
OMEGA = 2 * math.pi * np.arange(1, 61) / T


def _spectra(model, noise_fraction=0.05, seed=1):
    rng = np.random.default_rng(seed)
    U = 0.01 * (rng.standard_normal((OMEGA.size, 2)) + 1j * rng.standard_normal((OMEGA.size, 2)))
    Y = model.response(model.theta0, OMEGA, U, None)
    sd = noise_fraction * np.sqrt(np.mean(np.abs(Y) ** 2, axis=0))
    noise = sd * (rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape)) / math.sqrt(2)
    return FrequencyData(omega=OMEGA, Z=Y + noise, U=U, duration=T, natural=True,
                         detrended=False, x_start=np.zeros(4), x_end=np.zeros(4),
                         band=(OMEGA[0], OMEGA[-1]), source="synthetic")


def _problem(model, data, boundary="none", noise="diagonal"):
    likelihood = Likelihood(model, data, boundary=boundary, noise=noise)
    result = fit(likelihood)
    assert result.converged, result.warnings
    return likelihood, result


@pytest.fixture(scope="module")
def model():
    return LateralModel("navion-sweep30", case="III")


@pytest.fixture(scope="module")
def problem(model):
    return _problem(model, _spectra(model))


@pytest.fixture(scope="module")
def posterior(problem):
    return Posterior(*problem)


@pytest.fixture(scope="module")
def short_result(posterior):
    # DE moves: tau ~50 steps, so 200 kept steps are a chain too short (the default moves
    # reach 50 tau in them)
    return sample(posterior, walkers=32, steps=300, burn=100, seed=5, moves="de")


# ----------------------------------------------------------------------------- log_prob
def test_log_prob_is_vectorised_and_minus_inf_outside_the_prior(posterior, problem):
    likelihood, mle = problem
    assert posterior.names == likelihood.names and posterior.n == 14
    rng = np.random.default_rng(0)
    batch = mle.values + mle.crb * rng.standard_normal((7, posterior.n))
    batch[2, 5] = 5.5                       # outside the +/- 5 derivative bound
    batch[4, 0] = -5.0 - 1e-9
    lp = posterior.log_prob(batch)
    single = np.array([posterior.log_prob(row)[0] for row in batch])
    np.testing.assert_array_equal(lp, single)
    assert np.isneginf(lp[[2, 4]]).all() and np.isfinite(np.delete(lp, [2, 4])).all()
    # plug-in: the likelihood's own Whittle sum at the MLE's S, plus the uniform log prior
    ll = likelihood.loglike(batch[0], mle.noise_covariance)
    assert lp[0] == pytest.approx(ll - np.sum(np.log(posterior.upper - posterior.lower)),
                                  rel=1e-12)
    np.testing.assert_allclose(posterior.log_likelihood_per_frequency(batch[:2]).sum(-1),
                               posterior.log_likelihood(batch[:2]), rtol=1e-12)


def test_priors_model_bounds_and_nuisance_width(model):
    data = _spectra(model)
    likelihood, mle = _problem(model, data, boundary="delta")
    post = Posterior(likelihood, mle, prior_bounds={"Clp": (-1.0, 0.0)})
    lo_m, hi_m = model.parameter_set.bounds
    k = likelihood.n_model
    i_clp = post.names.index("Clp")
    np.testing.assert_array_equal(np.delete(post.lower[:k], i_clp), np.delete(lo_m, i_clp))
    assert (post.lower[i_clp], post.upper[i_clp]) == (-1.0, 0.0)
    np.testing.assert_allclose(post.lower[k:], mle.values[k:] - 50 * mle.crb[k:])
    np.testing.assert_allclose(post.upper[k:], mle.values[k:] + 50 * mle.crb[k:])
    assert post.prior_source[k] == "MLE +/- 50 CRB"
    with pytest.raises(ModelError, match="Cyb"):
        Posterior(likelihood, mle, prior_bounds={"Cyb": (0.0, 1.0)})   # MLE outside


def test_marginal_noise_uses_the_likelihood_and_refuses_full_S(model, problem):
    likelihood, mle = problem
    post = Posterior(likelihood, mle, noise="marginal")
    batch = mle.values + 1e-3 * np.random.default_rng(1).standard_normal((4, post.n))
    np.testing.assert_allclose(post.log_likelihood(batch), likelihood.marginal_loglike(batch),
                               rtol=1e-12)
    # the pointwise terms sum to the marginal up to one constant for all theta
    diff = post.log_likelihood_per_frequency(batch).sum(-1) - post.log_likelihood(batch)
    np.testing.assert_allclose(diff, diff[0], rtol=1e-10)
    full = Likelihood(model, likelihood.data, boundary="none", noise="full")
    with pytest.raises(ModelError, match="diagonal"):
        Posterior(full, fit(full), noise="marginal")
    other = Likelihood(model.with_parameters(Cyp={"free": False}), likelihood.data,
                       boundary="none")
    with pytest.raises(ModelError, match="not the likelihood's"):
        Posterior(other, mle)


# ----------------------------------------------------------------------------- sampling
def _assert_gaussian_crosscheck(mle, result):
    rows = crosscheck(mle, result)
    assert [r["parameter"] for r in rows] == list(mle.names)
    for row in rows:
        assert not row["flagged"], (row["parameter"], row["reason"])
        assert abs(row["skewness"]) < 0.3, row


#: healthy mean acceptance per moves. DE: between too bold and too timid. The default
#: (independence) accepts the better its t proposal fits: on a Gaussian target in 14
#: dimensions a t_10 proposal with the target's covariance accepts 0.72 (Monte Carlo of
#: E min(1, w'/w), w = p/q), so 70 % of such steps and 30 % of DE ones give ~0.6
ACCEPTANCE = {None: (0.45, 1.0), "de": (0.2, 0.6)}


@pytest.mark.parametrize("moves", [None, "de"])
def test_posterior_reproduces_mle_and_crb_when_near_gaussian(problem, posterior, moves):
    likelihood, mle = problem
    # start in a ball 10x smaller than the CRBs: the chain has to expand to the posterior
    result = sample(posterior, walkers=56, steps=2000, burn=500, seed=11,
                    init_scale=0.1, **({} if moves is None else {"moves": moves}))
    assert result.chain.shape == (1500, 56, 14)
    low, high = ACCEPTANCE[moves]
    assert low < result.acceptance_fraction.mean() < high
    assert np.all(result.ess_tau > 1000)
    _assert_gaussian_crosscheck(mle, result)


@pytest.mark.slow
@pytest.mark.parametrize("noise", ["plugin", "marginal"])
def test_long_chain_converges_and_matches_crb(problem, noise):
    likelihood, mle = problem
    post = Posterior(likelihood, mle, noise=noise)
    result = sample(post, steps=12000, burn=2000, seed=21, init_scale=0.1)
    assert result.converged, result.warnings
    assert np.all(result.n_over_tau >= 50) and np.all(result.ess >= 400)
    _assert_gaussian_crosscheck(mle, result)
    # tighter in the long run: mean within 0.1 CRB, sd within 10 %
    for row in crosscheck(mle, result):
        assert abs(row["shift_crb"]) < 0.1 and 0.9 < row["sd_crb"] < 1.1, row


def test_independence_moves_converge_fast_and_reproduce_the_crb(problem, posterior):
    likelihood, mle = problem
    result = sample(posterior, walkers=32, steps=400, burn=50, seed=11, init_scale=0.1,
                    moves="independence")
    assert result.converged, result.warnings
    assert np.all(result.n_over_tau >= 50)
    _assert_gaussian_crosscheck(mle, result)


def _independence_draws(log_p, centre, cov, start, steps=5000):
    import emcee

    from bayeslat.inference.sampler import independence_move

    walkers = 40
    sampler = emcee.EnsembleSampler(walkers, len(centre), log_p, vectorize=True,
                                    moves=[(independence_move(centre, cov), 1.0)])
    ball = start + 0.1 * np.random.default_rng(3).normal(size=(walkers, len(centre)))
    sampler.run_mcmc(emcee.State(ball, random_state=np.random.RandomState(3).get_state()),
                     steps)
    tau = np.max(emcee.autocorr.integrated_time(sampler.get_chain(discard=300), tol=0))
    draws = sampler.get_chain(discard=300, flat=True)
    return draws, draws.shape[0] / tau


def test_independence_move_samples_targets_it_is_not_centred_on():
    """Against closed forms: a correlated Gaussian off the proposal's centre, and a
    gamma(3) density (skewed, with a hard edge), each sampled by the independence move
    alone."""
    from scipy import stats

    mean = np.array([1.0, -0.5])
    cov = np.array([[0.25, 0.3], [0.3, 4.0]])
    icov = np.linalg.inv(cov)

    def gauss(x):
        d = x - mean
        return -0.5 * np.einsum("ki,ij,kj->k", d, icov, d)

    draws, ess = _independence_draws(gauss, np.zeros(2), 4.0 * np.eye(2), mean)
    assert np.all(np.abs(draws.mean(0) - mean) < 5 * np.sqrt(np.diag(cov) / ess))
    np.testing.assert_allclose(np.cov(draws.T), cov, rtol=0.05, atol=0.01)

    def gamma(x):
        return np.where(x[:, 0] > 0, stats.gamma(3).logpdf(np.abs(x[:, 0])), -np.inf)

    draws, ess = _independence_draws(gamma, np.zeros(1), 9.0 * np.eye(1), np.array([3.0]))
    x = draws[:, 0]
    assert abs(x.mean() - 3.0) < 5 * np.sqrt(3.0 / ess)
    assert abs(x.var() - 3.0) < 0.15
    assert abs(stats.skew(x) - 2 / np.sqrt(3)) < 0.1


class _GaussianTarget:
    """What ``sample`` reads of a Posterior, over the closed-form target N(mean, cov), with
    an "MLE" (the centre and covariance of the starting ball and of the independence
    proposal) elsewhere."""

    def __init__(self, mean, cov, centre, centre_cov):
        self.mean, self.icov, self.n = mean, np.linalg.inv(cov), mean.size
        self.names = tuple(f"x{i}" for i in range(self.n))
        sd = np.sqrt(np.diag(cov))
        self.lower, self.upper = mean - 50 * sd, mean + 50 * sd
        self.fit_result = SimpleNamespace(values=centre, covariance=centre_cov,
                                          bounds=np.sqrt(np.diag(centre_cov)), information={})

    def log_prob(self, theta):
        d = np.atleast_2d(theta) - self.mean
        return -0.5 * np.einsum("ki,ij,kj->k", d, self.icov, d)


def test_default_moves_recover_a_posterior_off_the_mle_and_wider_and_say_so():
    """The default moves on a correlated Gaussian 3 proposal sd off the MLE in every
    parameter and twice as wide as its covariance: the walkers start at the MLE, the
    independence proposal rarely lands in the posterior, and the DE share has to carry
    the chain there. Means and variances against the closed form within 4 Monte Carlo
    standard errors (the variance's from the autocorrelation time of the squared
    deviations); the low acceptance is reported and names the remedy."""
    import emcee

    rng = np.random.default_rng(8)
    a = rng.standard_normal((4, 4))
    centre_cov = a @ a.T / 4 + 0.5 * np.eye(4)
    centre = rng.standard_normal(4)
    mean, cov = centre + 3 * np.sqrt(np.diag(centre_cov)), 2 * centre_cov
    result = sample(_GaussianTarget(mean, cov, centre, centre_cov), steps=5000, seed=2)
    assert result.settings["moves"] == "independence"
    ess = np.minimum(result.ess, result.ess_tau)
    assert np.all(ess > 1000)
    var = np.diag(cov)
    assert np.all(np.abs(result.mean - mean) < 4 * np.sqrt(var / ess))
    squared = (result.chain - mean) ** 2
    ess_squared = squared.shape[0] * squared.shape[1] / emcee.autocorr.integrated_time(
        squared, tol=0)
    # Var[(x - mean)^2] = 2 var^2 for a Gaussian
    assert np.all(np.abs(squared.mean(axis=(0, 1)) - var) < 4 * var * np.sqrt(2 / ess_squared))
    assert result.acceptance_fraction.mean() < 0.15 and not result.converged
    assert any("--moves de" in w for w in result.warnings), result.warnings


def test_same_seed_same_chain_other_seed_other_chain(posterior):
    def run(seed):
        return sample(posterior, walkers=32, steps=40, burn=0, seed=seed)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a.chain, b.chain)
    np.testing.assert_array_equal(a.log_prob, b.log_prob)
    assert not np.array_equal(a.chain, c.chain)
    assert not np.array_equal(a.chain[0], c.chain[0])      # the starting ball differs too


def test_short_chain_is_flagged_by_name(short_result):
    assert not short_result.converged
    text = "\n".join(short_result.warnings)
    tau_warnings = [w for w in short_result.warnings if "autocorrelation times" in w]
    assert tau_warnings
    assert all(w.split(":")[0] in short_result.names for w in tau_warnings)
    assert "ESS" in text
    assert short_result.autocorr_time.shape == (14,) and np.all(short_result.autocorr_time > 0)
    np.testing.assert_allclose(short_result.n_over_tau, 200 / short_result.autocorr_time)


def test_backend_hook_writes_the_chain_and_refuses_an_existing_file(posterior, tmp_path):
    import emcee

    path = tmp_path / "chain.h5"
    result = sample(posterior, walkers=32, steps=20, burn=5, seed=1, backend_path=path)
    stored = emcee.backends.HDFBackend(str(path), read_only=True)
    np.testing.assert_array_equal(stored.get_chain(discard=5), result.chain)
    with pytest.raises(OutputExistsError):
        sample(posterior, walkers=32, steps=20, burn=5, seed=1, backend_path=path)


def test_bad_sampler_settings_are_refused(posterior):
    with pytest.raises(ModelError, match="walkers"):
        sample(posterior, walkers=20)
    with pytest.raises(ModelError, match="burn"):
        sample(posterior, walkers=32, steps=10, burn=10)
    with pytest.raises(ModelError, match="moves"):
        sample(posterior, walkers=32, steps=10, burn=0, moves="gibbs")


# ----------------------------------------------------------------------------- files
def test_netcdf_round_trip_keeps_names_attributes_and_pointwise_loglike(short_result,
                                                                        posterior, tmp_path):
    idata = to_inference_data(short_result)
    path = save_netcdf(idata, tmp_path / "POSTERIOR.nc")
    back = load_netcdf(path)
    assert set(back.posterior.data_vars) == set(short_result.names)
    for i, name in enumerate(short_result.names):
        np.testing.assert_array_equal(back.posterior[name].transpose("draw", "chain").values,
                                      short_result.chain[..., i])
    attrs = back.posterior.attrs
    assert attrs["model"] == "III" and attrs["aircraft"] == "navion-sweep30"
    np.testing.assert_allclose(attrs["band_rad_s"], [OMEGA[0], OMEGA[-1]])
    assert attrs["seed"] == 5 and attrs["walkers"] == 32 and attrs["steps"] == 300
    assert list(attrs["parameters"]) == list(short_result.names)
    np.testing.assert_allclose(attrs["autocorr_time"], short_result.autocorr_time)
    np.testing.assert_allclose(attrs["acceptance_fraction"], short_result.acceptance_fraction)
    assert attrs["converged"] == 0 and "autocorrelation" in attrs["warnings"]
    ll = back.log_likelihood["Z"]
    assert ll.dims == ("chain", "draw", "frequency") and ll.sizes["frequency"] == 60
    np.testing.assert_allclose(ll["frequency"].values, OMEGA)
    # the stored pointwise terms are the likelihood's at the stored draws
    draw = short_result.chain[7, 3]
    np.testing.assert_allclose(ll.sel(chain=3, draw=7).values,
                               posterior.log_likelihood_per_frequency(draw)[0], rtol=1e-12)
    z = back.observed_data["Z"]
    np.testing.assert_allclose(z.sel(part="real").values + 1j * z.sel(part="imag").values,
                               posterior.likelihood.data.Z)
    assert back.sample_stats["lp"].dims == ("chain", "draw")
    with pytest.raises(OutputExistsError):
        save_netcdf(idata, path)
    save_netcdf(idata, path, force=True)


# ----------------------------------------------------------------------------- LOO
def test_loo_ranks_the_model_with_the_missing_parameter_first(model):
    truth_model = model.with_parameters(Cyp=-0.5)
    data = _spectra(truth_model, seed=7)
    candidates = {"Cyp free": truth_model,
                  "Cyp = 0": truth_model.with_parameters(Cyp={"value": 0.0, "free": False})}
    idatas = {}
    for label, candidate in candidates.items():
        post = Posterior(*_problem(candidate, data))
        result = sample(post, walkers=32, steps=700, burn=200, thin=2, seed=2)
        idatas[label] = to_inference_data(result)
    table = compare_models(idatas)
    assert [row["model"] for row in table] == ["Cyp free", "Cyp = 0"]
    assert table[0]["rank"] == 1 and table[0]["d_elpd"] == 0.0
    assert table[1]["d_elpd"] > 5 * table[1]["d_se"] > 0
    for row in table:
        assert np.isfinite([row["elpd_loo"], row["se"], row["p_loo"]]).all()
        assert isinstance(row["messages"], list) and 0 <= row["n_bad_k"] <= 60


# ----------------------------------------------------------------------------- overlap
def test_overlap_bhattacharyya_coefficient():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(20000), rng.standard_normal(20000)
    assert overlap(a, a) == pytest.approx(1.0, abs=1e-6)
    assert overlap(a, b) > 0.99
    assert overlap(a, b + 50) < 1e-3
    assert overlap(a, b + 1) == pytest.approx(math.exp(-1 / 8), abs=0.03)
    with pytest.raises(ModelError):
        overlap(a, np.ones(10))


# ----------------------------------------------------------------------------- tables
def test_posterior_shifts_against_truth_and_equivalent(short_result, model):
    truth = dict(zip(model.param_names, model.theta0))
    cases = {"III": short_result, "III again": short_result}
    rows = posterior_shifts(cases, truth, {"III": {"Clp": -0.5}})
    assert len(rows) == 2 * 14 and rows[0]["parameter"] == "Cyb"
    clp = [r for r in rows if r["parameter"] == "Clp"]
    x = short_result.samples("Clp")
    assert clp[0]["mean"] == pytest.approx(x.mean())
    assert clp[0]["z_truth"] == pytest.approx((x.mean() - truth["Clp"]) / x.std(ddof=1))
    assert clp[0]["z_equivalent"] == pytest.approx((x.mean() + 0.5) / x.std(ddof=1))
    assert clp[1]["equivalent"] is None and clp[1]["z_equivalent"] is None
    flat = posterior_shifts({"III": short_result}, truth, {"Clp": -0.5})
    assert [r for r in flat if r["parameter"] == "Clp"][0]["equivalent"] == -0.5
    assert "shift_crb" in format_table(crosscheck(fit_of(short_result), short_result))


def fit_of(result):
    return result.posterior.fit_result


# ----------------------------------------------------------------------------- figures
def test_figures_are_returned(short_result, model):
    truth = dict(zip(model.param_names, model.theta0))
    names = ["Cyb", "Clp", "Cnr"]
    figs = [
        posterior_plots.corner_plot(short_result, names=names, truths=truth),
        posterior_plots.posterior_shift_figure({"III": short_result}, truth,
                                               {"Clp": -0.45}, names=names),
        posterior_plots.input_form_overlay({"III": {"doublet": short_result,
                                                    "3211": short_result}}, names=names),
        posterior_plots.trace_figure(short_result, names=names),
    ]
    assert all(isinstance(f, Figure) for f in figs)
    assert len(figs[0].axes) == 9
    assert "overlap 1.00" in figs[2].axes[0].get_title()
    assert "tau =" in figs[3].axes[1].get_title()
