"""Posteriors on the paper's experiment: cases I, II, III on case I data."""

import dataclasses

import numpy as np
import pytest

from bayeslat.paper import experiments as paper
from bayeslat.inference.arviz_io import to_inference_data
from bayeslat.inference.compare import compare_models, crosscheck, overlaps, posterior_shifts
from bayeslat.model.equivalent import aileron_offsets

SETTINGS = paper.StudySettings(duration=60.0)
NAMED = ("Clr", "Cnr", "Cnp", "Cnda", "Cyda")


@pytest.fixture(scope="module")
def runs():
    return paper.posterior_cases(SETTINGS, noise=0.05, seed=3, steps=2000, burn=400)


def _check_against_mle(mle, post):
    rows = {r["parameter"]: r for r in crosscheck(mle, post)}
    for name in mle.names:
        r = rows[name]
        assert abs(r["shift_crb"]) <= 0.2, r
        assert 0.8 <= r["sd_crb"] <= 1.25, r


def test_case_I_posterior_agrees_with_mle_and_bounds(runs):
    # Fast run: 1600 kept steps of 72 walkers are >= 25 autocorrelation times, which keeps
    # the Monte Carlo error of each posterior mean below ~0.03 CRB and of each sd below
    # ~3 %: the 0.2 CRB and [0.8, 1.25] limits still test. The run is (rightly) reported
    # as shorter than 50 autocorrelation times; the slow test below meets that.
    mle, post = runs["I"]
    assert np.all(post.n_over_tau > 25), post.n_over_tau
    _check_against_mle(mle, post)


@pytest.mark.slow
def test_case_I_posterior_agrees_with_mle_and_bounds_converged():
    run = paper.posterior_cases(SETTINGS, noise=0.05, seed=4, cases=("I",), steps=8000,
                                burn=1500)
    mle, post = run["I"]
    assert post.converged, post.warnings
    _check_against_mle(mle, post)


def test_posterior_shifts_exclude_truth_only_without_the_unsteady_terms(runs):
    truth = paper.truth(SETTINGS)
    eq = paper.equivalents(SETTINGS)
    offsets = aileron_offsets(SETTINGS.aircraft)
    per_case = {"III": eq, "II": {n: eq[n] - offsets[n] for n in eq}}
    rows = posterior_shifts({c: runs[c][1] for c in ("I", "II", "III")}, truth, per_case)
    z = {(r["parameter"], r["case"]): r["z_truth"] for r in rows}
    for name in NAMED:
        assert abs(z[name, "I"]) < 3, (name, z[name, "I"])
        for case in ("II", "III"):
            assert abs(z[name, case]) > 3, (name, case, z[name, case])


def _every(result, k):
    """The posterior's kept draws thinned to every ``k``-th step."""
    return dataclasses.replace(result, chain=result.chain[::k], log_prob=result.log_prob[::k],
                               accepted=result.accepted[::k])


def test_loo_ranks_case_I_first(runs):
    # LOO on every 8th kept step: the autocorrelation times are ~55 steps, so 200 steps of
    # 72 walkers keep ~7 draws per tau (nearly all the effective samples) and the
    # pointwise log-likelihood, recomputed at every draw, costs 8x less. Case I's elpd
    # lead (1225 +/- 55 over II and III) is the same to 0.5 at every 1st, 4th, 8th, 16th.
    table = compare_models({c: to_inference_data(_every(runs[c][1], 8))
                            for c in ("I", "II", "III")})
    assert table[0]["model"] == "I", table


def test_case_II_and_III_posteriors_are_one_model(runs):
    offsets = aileron_offsets(SETTINGS.aircraft)
    m2, m3 = runs["II"][1], runs["III"][1]
    for name in ("Clp", "Cnb", "Cnr"):
        i = m2.names.index(name)
        assert abs(m2.mean[i] - m3.mean[m3.names.index(name)]) < 0.2 * m2.sd[i]
    i = m2.names.index("Cyda")
    assert abs(m2.mean[i] + offsets["Cyda"] - m3.mean[m3.names.index("Cyda")]) < 0.2 * m2.sd[i]


def test_input_form_overlap_case_I_overlaps_cases_II_III_move(runs):
    # 450 kept steps of 72 walkers, ~8 autocorrelation times (tau ~55 steps): ~600
    # effective draws, so this posterior's means carry ~0.04 sd of Monte Carlo error (the
    # 1600 steps of `runs` ~0.02), while the closest comparison below, Cnb's overlaps
    # 0.97 (I) against 0.92 (II, III), is a shift between the input forms of 0.5 against
    # 0.8 sd (two equal Gaussians d sd apart overlap exp(-d^2/8)): 0.3 sd apart
    other = paper.posterior_cases(SETTINGS, noise=0.05, seed=3, input="3211",
                                  steps=600, burn=150)
    ov = {c: overlaps(runs[c][1], other[c][1]) for c in ("I", "II", "III")}
    for name in ("Clr", "Cnr", "Clp", "Cnb"):
        assert ov["I"][name] > ov["II"][name] and ov["I"][name] > ov["III"][name], (name, ov)
    assert np.mean([ov["I"][n] for n in ("Clr", "Cnr", "Clp", "Cnb")]) > 0.5
