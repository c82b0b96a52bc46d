"""The estimation experiments of the paper: recovery, bounds, Tables 1-3.

Truth comes from the time-domain simulator (Duhamel integrals), estimates from the
frequency-domain model: two independent implementations meet here.
"""

import math

import numpy as np
import pytest

from bayeslat.paper import experiments as paper
from bayeslat.aircraft import load_aircraft
from bayeslat.model.equivalent import AILERON_DERIVATIVES, aileron_offsets
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, simulate_flight

SETTINGS = paper.StudySettings()


@pytest.fixture(scope="module")
def table1_fits():
    return paper.table1(SETTINGS, noises=(0.0,))


def test_case_I_noise_free_recovers_every_truth(table1_fits):
    truth = paper.truth(SETTINGS)
    fit_I = next(f for f in table1_fits if f.case == "I")
    assert fit_I.result.converged
    for name, value in fit_I.estimates().items():
        if truth[name] == 0:
            assert abs(value) <= 1e-6, name
        else:
            assert abs(value - truth[name]) <= 1e-4 * abs(truth[name]), name


def test_cases_II_and_III_are_one_model_reparametrised(table1_fits):
    est = {f.case: f.estimates() for f in table1_fits}
    offsets = aileron_offsets(SETTINGS.aircraft)
    for name in est["II"]:
        if name in AILERON_DERIVATIVES:
            assert est["II"][name] + offsets[name] == pytest.approx(est["III"][name], abs=1e-7)
        else:
            assert est["II"][name] == pytest.approx(est["III"][name], abs=1e-7), name
    # the offsets are the Eq. 18 terms; Cyda's is pinned by the paper's Table 2
    assert offsets["Cyda"] == pytest.approx(-0.1209, abs=5e-4)


def test_table1_findings_on_our_reconstruction(table1_fits):
    """Each of the paper's findings, checked; the outcome on our reconstruction is asserted."""
    outcome = {f["finding"]: f["holds"] for f in paper.findings(table1_fits, SETTINGS)}
    assert outcome["case I unbiased"]
    for name in ("Clr", "Cnr", "Cnp"):
        assert outcome[f"cases II/III bias {name} (in the paper's direction)"], name
    # Not reproduced: the Cnda sign flip and the aileron estimates sitting at the
    # equivalents. test_aileron_sidewash_lag_drives_the_aileron_biases shows why.
    assert not outcome["case III flips the sign of Cnda"]
    assert not outcome["case III Cyda nearer the equivalent than the steady value"]


def test_aileron_sidewash_lag_drives_the_aileron_biases():
    """Without the Eq. 2 lag the case II aileron estimates ARE the equivalent derivatives."""
    decomposition = paper.bias_decomposition(SETTINGS, case="II")
    offsets = aileron_offsets(SETTINGS.aircraft)
    eq = paper.equivalents(SETTINGS)
    truth = decomposition["truth"]
    for label in ("sidewash lag from beta (Eq. 1) only", "aileron downwash lag (Eq. 3) only"):
        for name in ("Cyda", "Cnda"):
            as_eq = decomposition[label][name] + offsets[name]
            assert abs(as_eq - eq[name]) < 0.01, (label, name, as_eq, eq[name])
    lag2 = decomposition["aileron sidewash lag (Eq. 2) only"]
    # the Eq. 2 lag alone produces most of the Cyp, Cnp and Cyda bias of all lags together
    for name in ("Cyp", "Cnp", "Cyda"):
        full_shift = decomposition["all lags"][name] - truth[name]
        assert abs(lag2[name] - truth[name]) > 0.7 * abs(full_shift), name


def test_table3_case_I_changes_least_between_input_forms():
    changes = paper.table3(SETTINGS, forms=("paper", "3211"), noise=0.05, seeds=(1,))
    for name in ("Cyb", "Cydr", "Cnb", "Clr", "Cnr", "Clp", "Cnp", "Clda", "Cnda"):
        assert changes["I"][name] < changes["II"][name], name
        assert changes["I"][name] < changes["III"][name], name


def _monte_carlo(n_seeds):
    ac = load_aircraft(SETTINGS.aircraft)
    clean = simulate_flight(ac, input="paper", case="I", duration=60.0, dt=0.02)
    model = LateralModel(ac, "I")
    truth = model.theta0
    est, crb = [], []
    for seed in range(n_seeds):
        data = paper.simulate_truth(SETTINGS, noise=0.05, seed=1000 + seed, clean=clean)
        L = Likelihood(model, FrequencyData.from_flight(data, SETTINGS.band))
        r = fit(L, L.theta0)
        est.append(r.model_values)
        crb.append(r.crb[:r.n_model])
    est, crb = np.array(est), np.mean(crb, axis=0)
    return (np.std(est, axis=0, ddof=1) / crb, (np.mean(est, axis=0) - truth) / crb)


def test_monte_carlo_scatter_matches_the_bounds_fast():
    # 30 seeds: the sample sd scatters by 1/sqrt(58) = 13 %, the mean by 0.18 bound;
    # the limits are ~3 sigma of that scatter, so the test fails on a real mismatch.
    ratio, bias = _monte_carlo(30)
    assert np.all(np.abs(ratio - 1) < 0.40), ratio
    assert np.all(np.abs(bias) < 0.6), bias


@pytest.mark.slow
def test_monte_carlo_scatter_matches_the_bounds_full():
    ratio, bias = _monte_carlo(200)
    assert np.all(np.abs(ratio - 1) <= 0.15), ratio
    assert np.all(np.abs(bias) <= 0.2), bias


def test_rudder_held_at_zero_warns_and_names_the_rudder_derivatives():
    ac = load_aircraft("navion")
    data = simulate_flight(ac, input="doublet", case="III", duration=30.0)
    u = data.inputs.copy()
    u[:, 0] = 0.0
    from bayeslat.sim.simulate import simulate
    z = add_noise(simulate(ac, data.t, u, case="III"), 0.02, 5)
    from dataclasses import replace
    data = replace(data, inputs=u, outputs=z)
    L = Likelihood(LateralModel(ac, "III"), FrequencyData.from_flight(data, (0.2, 10.0)))
    r = fit(L, equation_error_start(L))
    for name in ("Cydr", "Cldr", "Cndr"):
        assert any(w.startswith(name + ":") and "no information" in w for w in r.warnings), r.warnings
        assert math.isnan(r.bound(name))
    assert np.all(np.isfinite(r.values))


def test_exact_responses_as_the_model_and_what_the_approximation_costs():
    cost = paper.approximation_cost(paper.StudySettings(duration=60.0))
    truth = cost["truth"]
    exact_err = max(abs(cost["exact forms"][n] - truth[n]) for n in cost["exact forms"])
    fitted_err = {n: abs(cost["fitted forms"][n] - truth[n]) for n in cost["fitted forms"]}
    assert exact_err < 2e-3          # the exact-response model recovers the truth
    # the printed forms cost a visible bias (largest in the side-force derivatives)
    assert max(fitted_err.values()) > 10 * exact_err
