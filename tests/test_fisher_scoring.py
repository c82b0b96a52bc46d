"""Fisher scoring with Anderson acceleration: the same estimate as plain Fisher scoring in
fewer iterations, on a quadratic with a closed-form maximum and on a process-noise fit."""

import numpy as np
import pytest

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.fisher_scoring import FisherScoring
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.inference.estimate import white_state
from bayeslat.inference.process_noise import ProcessNoiseLikelihood
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight
from bayeslat.sim.turbulence import Turbulence


class _NoPrior:
    precision = np.zeros(0)

    @staticmethod
    def value(psi):
        return 0.0

    @staticmethod
    def gradient(psi):
        return np.zeros(0)


class _Quadratic(FisherScoring):
    """ln L = -(psi - a)' H (psi - a) / 2 with a wrong information F = H^1/2 (I + D) H^1/2:
    plain scoring contracts by d/(1 + d) per eigen-direction (0.9 at d = 9). H has the
    size of the information of a record (1e6 per unit of psi), so that the fit's
    absolute stopping rules in ln L sit where they do on data."""

    n, penalty = 0, _NoPrior()

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        Q = np.linalg.qr(rng.standard_normal((4, 4)))[0]
        eig = 1e6 * np.array([1.0, 3.0, 10.0, 30.0])
        self.H = Q @ np.diag(eig) @ Q.T
        root = Q @ np.diag(np.sqrt(eig)) @ Q.T
        self.F = root @ np.diag([0.5, 2.0, 9.0, 4.0]) @ root + self.H
        self.a = rng.standard_normal(4) * 0.3

    def loglike(self, psi):
        d = psi - self.a
        return -0.5 * d @ self.H @ d

    def score_and_information(self, psi):
        return self.loglike(psi), self.H @ (self.a - psi), self.F, None, None

    def log_indices(self):
        return np.array([0])

    def level_tau_pairs(self):
        return []


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accelerated_scoring_reaches_the_closed_form_maximum_in_few_steps(seed):
    problem = _Quadratic(seed)
    lower, upper = np.full(4, -np.inf), np.full(4, np.inf)
    psi, ll, _, converged, iterations = problem.fit(np.zeros(4), lower, upper)
    problem.anderson_depth = 0
    psi0, _, _, converged0, iterations0 = problem.fit(np.zeros(4), lower, upper, max_iter=400)
    assert converged and converged0
    np.testing.assert_allclose(psi, problem.a, atol=1e-5)
    np.testing.assert_allclose(psi0, problem.a, atol=1e-4)
    # on a linear map Anderson with depth >= dimension terminates like GMRES (n + 1
    # extrapolations); plain scoring needs ln(1e-6) / ln(0.9) ~ 130 steps to the same decrement
    assert iterations <= 8 < 40 <= iterations0, (iterations, iterations0)


@pytest.mark.parametrize("seed", [3, 6])
def test_process_noise_fit_accelerated_equals_plain_scoring(seed):
    """Simulated turbulence (the time-domain simulator's Dryden gust, and at seed 6 white
    roll process noise the model is not told of) with model error (case I data, case III
    model): both iterations stop at the same maximum, and no log-scale parameter is
    frozen there (a spectrum level's information, ~1e12 and more, once made every ln R
    and ln tau look uninformative beside it)."""
    turbulence = [Turbulence("beta_gust", 0.003, L=533 * 0.3048)]
    if seed == 6:
        turbulence.append(Turbulence("p_process", 0.3, spectrum="white"))
    data = simulate_flight("navion-sweep30", input="paper", case="I", noise=0.02, seed=seed,
                           duration=30.0, dt=0.02, turbulence_seed=seed, turbulence=turbulence)
    L = Likelihood(LateralModel("navion-sweep30", "III"), FrequencyData.from_flight(data, (0.1, 10.0)))
    white = fit(L, equation_error_start(L))
    P = ProcessNoiseLikelihood(L, ("beta_gust",))
    lower, upper = P.bounds()
    psi0 = P.start(white.values, white_state(L, white.noise_covariance))
    psi, ll, F, converged, iterations = P.fit(psi0, lower, upper)
    P.anderson_depth = 0
    psi_plain, ll_plain, _, converged_plain, iterations_plain = P.fit(psi0, lower, upper, max_iter=400)
    assert converged and converged_plain
    # the same maximum, to what the stopping rule (a decrement below 1e-11 |ln L|) leaves
    # on a flat ridge, where the gains shrink geometrically: far below any test's 2 dlnL
    assert abs(ll - ll_plain) < 1e-3, ll - ll_plain
    bound = np.sqrt(np.diag(np.linalg.inv(F)))
    assert np.max(np.abs(psi - psi_plain) / bound) < 0.05
    assert iterations < iterations_plain, (iterations, iterations_plain)
    _, g, F = P._with_prior(psi)
    assert P._active(psi, g, F, lower, upper)[P.log_indices()].all()
