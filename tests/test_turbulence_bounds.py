"""Honest bounds under turbulence: Monte Carlo with the independent time-domain simulator.

The data: the paper's maneuver, case III airplane, a first-order Dryden lateral gust of
0.003 rad rms sideslip and 533 ft scale length entering the aerodynamic sideslip (and
seen by the vane), plus 2 % sensor noise; model III. The scatter of the estimates over
noise and gust seeds is compared with the recommended bound the fit reports.
"""

import numpy as np
import pytest

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.estimate import estimate
from bayeslat.inference.likelihood import Likelihood
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight
from bayeslat.sim.turbulence import Turbulence

AC = "navion-sweep30"
GUST = Turbulence("beta_gust", 0.003, L=533 * 0.3048)


def _record(seed, turbulence=(GUST,)):
    return simulate_flight(AC, input="paper", case="III", noise=0.02, seed=seed, duration=30.0,
                           dt=0.02, turbulence=list(turbulence), turbulence_seed=seed)


def _monte_carlo(seeds, **options):
    model = LateralModel(AC, "III")
    est, bound = [], []
    for seed in seeds:
        L = Likelihood(model, FrequencyData.from_flight(_record(seed), (0.1, 10.0)))
        r = estimate(L, **options)
        assert r.noise_model["decision"] == "on"
        est.append(r.values[:L.n_model])
        bound.append(r.bounds[:L.n_model])
    est, bound = np.array(est), np.mean(bound, axis=0)
    return np.std(est, axis=0, ddof=1) / bound, (np.mean(est, axis=0) - model.theta0) / bound


def test_turbulence_bounds_match_the_scatter_ci():
    """30 seeds, the gust channel modelled: sd/bound in [0.7, 1.4] for every derivative."""
    ratio, bias = _monte_carlo(range(30), process_noise="on", candidates=("beta_gust",))
    assert np.all((ratio >= 0.7) & (ratio <= 1.4)), ratio
    assert np.all(np.abs(bias) <= 0.6), bias


@pytest.mark.slow
def test_turbulence_bounds_match_the_scatter_full():
    """100 seeds, the noise model chosen by evidence: sd/bound in [0.8, 1.2], |bias| <= 0.5."""
    ratio, bias = _monte_carlo(range(100), process_noise="auto")
    assert np.all((ratio >= 0.8) & (ratio <= 1.2)), ratio
    assert np.all(np.abs(bias) <= 0.5), bias


def test_a_roll_equation_disturbance_is_found_as_such():
    """Process noise on the roll equation only (white angular acceleration): the evidence
    picks the roll channel and the estimates stay within their bounds."""
    model = LateralModel(AC, "III")
    roll = Turbulence("p_process", 0.3, spectrum="white")
    for seed in (0, 1, 2):
        L = Likelihood(model, FrequencyData.from_flight(_record(seed, (roll,)), (0.1, 10.0)))
        r = estimate(L, process_noise="auto")
        accepted = [t["disturbance"] for t in r.noise_model["tests"] if t["accepted"]]
        assert accepted[:1] == ["p_process"], r.noise_model["tests"]
        k = L.n_model
        assert np.all(np.abs(r.values[:k] - model.theta0) <= 4 * r.bounds[:k])
