"""CI-sized versions of the full-size statistical checks (the slow-marked ones).

The full checks (tests/test_paper.py, tests/test_bayes.py) need minutes; these keep their
claims, on problems small enough to run in seconds:

- Monte Carlo scatter within 15 % of the Cramer-Rao bounds and the mean within 0.25 of
  them, over 200 seeds (1/sqrt(2 x 199) = 5 % scatter of each sample sd: 15 % is 3 sigma),
  on six free derivatives of a fixed design (the inputs do not change between seeds);
- an emcee chain with N/tau >= 50 whose posterior sd and mean agree with the MLE and its
  bounds, on the same six-parameter problem.
"""

import math

import numpy as np
import pytest

from bayeslat.inference.compare import crosscheck
from bayeslat.inference.posterior import Posterior
from bayeslat.inference.sampler import sample
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit
from bayeslat.model.lateral import LateralModel

FREE = ("Clp", "Clr", "Clda", "Cnb", "Cnr", "Cndr")
T = 30.0
OMEGA = 2 * math.pi * np.arange(1, 60) / T


@pytest.fixture(scope="module")
def model():
    full = LateralModel("navion", "III")
    return full.with_parameters(**{n: {"free": False} for n in full.param_names if n not in FREE})


@pytest.fixture(scope="module")
def design(model):
    rng = np.random.default_rng(0)
    U = 0.01 * (rng.standard_normal((OMEGA.size, 2)) + 1j * rng.standard_normal((OMEGA.size, 2)))
    Y = model.response(model.theta0, OMEGA, U)
    sigma = 0.02 * np.sqrt(np.mean(np.abs(Y) ** 2, axis=0))
    return U, Y, sigma


def _data(design, seed):
    U, Y, sigma = design
    rng = np.random.default_rng(seed)
    Z = Y + sigma * (rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape)) / math.sqrt(2)
    return FrequencyData(omega=OMEGA, Z=Z, U=U, duration=T, natural=True, detrended=False,
                         x_start=np.zeros(4), x_end=np.zeros(4), band=(OMEGA[0], OMEGA[-1]))


def test_monte_carlo_scatter_within_15_percent_of_the_bounds(model, design):
    assert model.param_names == FREE
    estimates, bounds = [], []
    for seed in range(200):
        r = fit(Likelihood(model, _data(design, 3000 + seed), boundary="none"), model.theta0)
        assert r.converged
        estimates.append(r.values)
        bounds.append(r.crb)
    crb = np.mean(bounds, axis=0)
    ratio = np.std(estimates, axis=0, ddof=1) / crb
    bias = (np.mean(estimates, axis=0) - model.theta0) / crb
    assert np.all(np.abs(ratio - 1) <= 0.15), ratio
    # the mean of 200 estimates scatters by 1/sqrt(200) = 0.07 bound; 0.25 (3.5 sigma)
    # leaves room for the small bias of a nonlinear estimator on six parameters
    assert np.all(np.abs(bias) <= 0.25), bias


def test_chain_reaches_50_autocorrelation_times_and_matches_the_bounds(model, design):
    likelihood = Likelihood(model, _data(design, 11), boundary="none")
    mle = fit(likelihood, model.theta0)
    assert mle.converged
    post = Posterior(likelihood, mle)
    result = sample(post, steps=2000, burn=300, seed=5, init_scale=0.1)
    assert result.converged, result.warnings
    assert np.all(result.n_over_tau >= 50), result.n_over_tau
    # the problem is nearly linear-Gaussian: posterior mean and sd are the MLE and its CRB
    for row in crosscheck(mle, result):
        assert abs(row["shift_crb"]) < 0.2 and 0.85 < row["sd_crb"] < 1.15, row
