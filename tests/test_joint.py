"""Several maneuvers in one fit: the joint likelihood of segments sharing their derivatives.

Independent references: each segment's own Likelihood (its log-likelihood, its Fisher
information) for the sums; the simulation's truth for the estimates; two files against
one spliced file for the splitting at time gaps; 1/sqrt(2) for the bound ratio of two
equally informative maneuvers.
"""

import json
import math

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.io import read_flight_data, write_flight_data
from bayeslat.data.record import FlightData, split_at_gaps
from bayeslat.errors import DataError, ModelError
from bayeslat.inference.estimate import estimate
from bayeslat.inference.joint import JointLikelihood, estimate_segments, fit_joint
from bayeslat.inference.likelihood import Likelihood, information
from bayeslat.inference.iterations import quadratic_cost
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight

from conftest import run_cli

AIRPLANE = "navion"


def _maneuvers(aircraft=AIRPLANE, aircraft_b=None):
    """Two maneuvers of the quasi-steady model: a doublet (seed 1) and a 3-2-1-1 (seed 2)."""
    a = simulate_flight(aircraft, input="doublet", case="III", noise=0.05, seed=1)
    b = simulate_flight(aircraft_b or aircraft, input="3211", case="III", noise=0.05, seed=2)
    return a, b


def _likelihood(data, aircraft=AIRPLANE):
    return Likelihood(LateralModel(aircraft, "III"), FrequencyData.from_flight(data))


@pytest.fixture(scope="module")
def two():
    a, b = _maneuvers()
    La, Lb = _likelihood(a), _likelihood(b)
    return a, b, La, Lb, JointLikelihood([La, Lb])


def test_names_are_shared_derivatives_then_prefixed_nuisance(two):
    *_, La, Lb, joint = two
    assert joint.names == (La.model.param_names + tuple(f"s1.{n}" for n in La.nuisance_names)
                           + tuple(f"s2.{n}" for n in Lb.nuisance_names))
    assert joint.n == La.n + len(Lb.nuisance_names)


def test_loglike_and_information_are_the_segments_sums(two):
    *_, La, Lb, joint = two
    rng = np.random.default_rng(7)
    theta = joint.theta0 * (1 + 0.05 * rng.standard_normal(joint.n))
    ta, tb = theta[joint.segment_columns(0)], theta[joint.segment_columns(1)]
    Sa = La.noise_covariance(La.residuals(ta))
    Sb = Lb.noise_covariance(Lb.residuals(tb))
    S = joint.noise_covariance(joint.residuals(theta))
    np.testing.assert_allclose(joint.blocks(S)[0], Sa, rtol=1e-13)
    np.testing.assert_allclose(joint.blocks(S)[1], Sb, rtol=1e-13)
    assert not np.any(S[:5, 5:]) and not np.any(S[5:, :5])
    expected = float(La.per_frequency_loglike(ta, Sa).sum() + Lb.per_frequency_loglike(tb, Sb).sum())
    # the log-likelihood the fit's side-by-side layout gives: cost and ln det of each block
    v, J = joint.residuals_and_jacobian(theta)
    layout = -quadratic_cost(v, np.linalg.inv(S)) - sum(
        m * np.linalg.slogdet(math.pi * Ss)[1] for m, Ss in ((La.data.m, Sa), (Lb.data.m, Sb)))
    assert layout == pytest.approx(expected, rel=1e-11)
    assert float(joint.per_frequency_loglike(theta, S).sum()) == pytest.approx(expected, rel=1e-12)
    # Fisher information: the segments' own, mapped onto the joint vector and summed
    F = np.zeros((joint.n, joint.n))
    for s, (L, th, Ss) in enumerate(((La, ta, Sa), (Lb, tb, Sb))):
        idx = joint.segment_columns(s)
        F[np.ix_(idx, idx)] += L.fisher(th, Ss)
    np.testing.assert_allclose(information(J, np.linalg.inv(S)), F, rtol=1e-10,
                               atol=1e-12 * np.abs(F).max())


@pytest.fixture(scope="module")
def fits(two):
    *_, La, Lb, joint = two
    return (estimate(La, process_noise="off"), estimate(Lb, process_noise="off"),
            fit_joint(joint))


def test_joint_bounds_shrink_as_for_twice_the_data(two, fits):
    *_, joint = two
    ra, rb, rj = fits
    n = joint.n_model
    ratios = [np.median(rj.bounds[:n] / r.bounds[:n]) for r in (ra, rb)]
    print(f"median joint/one-maneuver bound ratio: {ratios[0]:.3f} (doublet), "
          f"{ratios[1]:.3f} (3-2-1-1); 1/sqrt(2) = {1 / math.sqrt(2):.3f}")
    for ratio in ratios:
        assert 0.55 <= ratio <= 0.85


def test_joint_estimates_within_three_bounds_of_the_truth(two, fits):
    *_, joint = two
    rj = fits[2]
    assert rj.converged
    n = joint.n_model
    z = (rj.values[:n] - joint.model.theta0) / rj.bounds[:n]
    assert np.all(np.abs(z) <= 3), dict(zip(joint.names, z))
    assert rj.noise_state is None
    # the fit's log-likelihood is the sum of the segments' at its estimates
    parts = [L.per_frequency_loglike(rj.values[joint.segment_columns(s)], Ss).sum()
             for s, (L, Ss) in enumerate(zip(joint.segments, joint.blocks(rj.noise_covariance)))]
    assert rj.log_likelihood == pytest.approx(float(sum(parts)), rel=1e-12)


def test_segments_at_speeds_ten_percent_apart_share_the_derivatives():
    navion = load_aircraft(AIRPLANE)
    faster = navion.with_values(U=1.1 * navion.U, qbar=1.21 * navion.qbar)
    a, b = _maneuvers(navion, faster)
    La, Lb = _likelihood(a, navion), _likelihood(b, faster)
    joint, result = estimate_segments([La, Lb])
    assert result.converged
    n = joint.n_model
    truth = LateralModel(navion, "III").theta0
    z = (result.values[:n] - truth) / result.bounds[:n]
    assert np.all(np.abs(z) <= 3), dict(zip(joint.names, z))
    # the per-segment scaling matters: the faster maneuver fitted as if at the first speed
    # misses the truth by far more than its bounds
    wrong = estimate(_likelihood(b, navion), process_noise="off")
    z_wrong = (wrong.values[:n] - truth) / wrong.bounds[:n]
    assert np.max(np.abs(z_wrong)) > 10


def test_joint_refuses_segments_with_other_free_parameters(two):
    a, b, La, *_ = two
    other = Likelihood(LateralModel(AIRPLANE, "III", fixed=("Cyp",)), La.data)
    with pytest.raises(ModelError, match="free parameters"):
        JointLikelihood([La, other])


def test_on_a_zoom_grid_the_joint_bounds_carry_each_segments_bin_correlation(two):
    # a maneuver twice on a 0.1 rad/s grid (finer than 2 pi/T = 0.21 rad/s): its score and
    # its sandwich's A and B double, so the shared parameters' corrected covariance halves:
    # the joint bound is the maneuver's own corrected bound / sqrt 2, and above the bound
    # the bins' independence would give
    a, *_ = two
    zoom = Likelihood(LateralModel(AIRPLANE, "III"), FrequencyData.from_flight(a, step=0.1))
    for mode in ("off", "on"):
        one = estimate(zoom, process_noise=mode)
        joint = JointLikelihood([zoom, zoom])
        both = estimate(joint, process_noise=mode)
        n = zoom.n_model
        assert "corrected for the correlation of bins" in both.bound_method
        np.testing.assert_allclose(both.values[:n], one.values[:n], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(both.bounds[:n], one.bounds[:n] / math.sqrt(2), rtol=1e-5)
        assert np.all(both.bounds[:n] > 1.05 * both.crb[:n])


# ----- time gaps: one record split into segments

def _spliced(a: FlightData, b: FlightData, jump: float = 30.08) -> FlightData:
    t = np.concatenate([a.t, b.t + a.t[-1] + jump])
    return FlightData(t=t, outputs=np.concatenate([a.outputs, b.outputs]),
                      inputs=np.concatenate([a.inputs, b.inputs]), metadata=a.metadata,
                      source="spliced")


def test_a_record_with_a_gap_splits_into_its_maneuvers(two):
    a, b, *_ = two
    segments = split_at_gaps(_spliced(a, b))
    assert len(segments) == 2
    for segment, original in zip(segments, (a, b)):
        np.testing.assert_array_equal(segment.outputs, original.outputs)
        np.testing.assert_allclose(segment.t - segment.t[0], original.t - original.t[0],
                                   atol=1e-9)
    with pytest.raises(DataError, match="time gap"):
        FrequencyData.from_flight(_spliced(a, b))


def test_a_short_irregular_step_is_still_refused(tmp_path, two):
    a, *_ = two
    t = a.t.copy()
    t[700:] += 1.5 * (t[1] - t[0])       # one step of 2.5 median steps: not a gap
    bad = FlightData(t=t, outputs=a.outputs, inputs=a.inputs, metadata=a.metadata)
    with pytest.raises(DataError, match="differs from the median step"):
        write_flight_data(bad, tmp_path / "bad.csv")
        read_flight_data(tmp_path / "bad.csv")
    t = a.t.copy()
    t[5:] += 10.0                        # a segment of 5 samples before the gap
    short = FlightData(t=t, outputs=a.outputs, inputs=a.inputs, metadata=a.metadata)
    write_flight_data(short, tmp_path / "short.csv")
    with pytest.raises(DataError, match="segment of rows 1-5"):
        read_flight_data(tmp_path / "short.csv")


def test_spliced_file_gives_the_estimates_of_two_files(tmp_path, capsys, two):
    a, b, *_ = two
    write_flight_data(a, tmp_path / "a.csv")
    write_flight_data(b, tmp_path / "b.csv")
    write_flight_data(_spliced(a, b), tmp_path / "spliced.csv")
    code, _, err_two = run_cli(capsys, "estimate", tmp_path / "a.csv", tmp_path / "b.csv",
                               "-o", tmp_path / "two.json")
    assert code == 0, err_two
    code, _, err = run_cli(capsys, "estimate", tmp_path / "spliced.csv",
                           "-o", tmp_path / "spliced.json")
    assert code == 0, err
    gap_lines = [line for line in err.splitlines() if "time gap" in line]
    assert len(gap_lines) == 1 and "2 segments" in gap_lines[0]
    two_files = json.loads((tmp_path / "two.json").read_text())
    spliced = json.loads((tmp_path / "spliced.json").read_text())
    assert spliced["free_parameters"] == two_files["free_parameters"]
    for name, entry in two_files["parameters"].items():
        other = spliced["parameters"][name]
        assert abs(other["value"] - entry["value"]) <= 1e-3 * entry["bound"], name
        assert other["bound"] == pytest.approx(entry["bound"], rel=1e-4)
    assert [s["n_frequencies"] for s in spliced["segments"]] == \
        [s["n_frequencies"] for s in two_files["segments"]]
    segment = two_files["segments"][0]
    assert segment["source"].endswith("a.csv") and segment["duration_s"] == pytest.approx(30.0)
    assert set(segment["nuisance"]) == {"dx_beta", "dx_p", "dx_r", "dx_phi"}
    assert np.shape(segment["noise_covariance"]) == (5, 5)
    assert two_files["noise_model"]["decision"] == "off"


def test_estimate_selects_the_noise_model_of_a_joint_likelihood(two, fits):
    *_, joint = two
    result = estimate(joint, process_noise="off")
    np.testing.assert_array_equal(result.values, fits[2].values)
    # white-noise maneuvers: the evidence keeps turbulence out, the estimates are the
    # white-noise fit's
    auto = estimate(joint)
    assert auto.noise_model["decision"] == "off" and auto.noise_model["tests"]
    np.testing.assert_array_equal(auto.values, fits[2].values)
    # "on" models the gust in every segment, each with its own intensity
    on = estimate(joint, process_noise="on", candidates=("beta_gust",))
    assert on.noise_model["decision"] == "on" and on.noise_model["tests"][0]["forced"]
    assert set(on.noise_model["segments"]) == {"s1", "s2"}
    assert len(on.noise_state.segments) == 2
    with pytest.raises(ModelError, match="coloured"):
        estimate(joint, coloured=True)
