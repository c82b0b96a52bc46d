"""The loop on several maneuvers: one run on their joint likelihood.

Independent references: the score statistic summed from each maneuver's own
sensitivities and noise (a second implementation of the side-by-side layout); each
maneuver's own refit of the effect found, combined by inverse-variance weighting, against
the joint estimate; the simulation's truth; the chi-square of equal values in closed
form; false alarms on maneuvers without a missing effect, white and turbulent.
"""

import json
import math

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.record import FlightData
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.loop.maneuvers import consistency, diagnose_maneuvers
from bayeslat.loop.segments import segment_state
from bayeslat.loop.selection import Selection, null_sensitivities, score_test
from bayeslat.model.effects import make_effect
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.inputs import make_input
from bayeslat.sim.simulate import add_noise, simulate, simulate_flight
from bayeslat.sim.turbulence import Turbulence

AC = "navion-sweep30"
VANE = ("vane_position", "sensor_delay")


def _vane_maneuver(form, seed, ahead, above=0.5):
    """A maneuver whose sideslip vane sits ``ahead`` m ahead of and ``above`` m above the
    c.g. (undeclared), 5 % noise: (model, frequency data, record)."""
    ac = load_aircraft(AC)
    t = 0.02 * np.arange(1501)
    u = make_input(form, t)
    z = simulate(ac, t, u)
    z[:, 0] += (ahead * z[:, 2] + above * z[:, 1]) / ac.U
    z = add_noise(z, 0.05, np.random.default_rng(seed))
    flight = FlightData(t=t, outputs=z, inputs=u, metadata={"aircraft": AC},
                        source=f"{form}-{seed}")
    return LateralModel(ac, "III"), FrequencyData.from_flight(flight, (0.1, 10.0)), flight


def test_consistency_of_two_estimates_is_their_difference_in_sigma():
    out = consistency([(12.3, 0.5), (11.4, 0.5)], alpha=0.01)
    assert out["sigma"] == pytest.approx(0.9 / np.hypot(0.5, 0.5), rel=1e-12)   # 1.27 sigma
    assert out["weighted_mean"][0] == pytest.approx(11.85)
    assert out["weighted_mean"][1] == pytest.approx(0.5 / np.sqrt(2))
    assert out["p_value"] == pytest.approx(2 * (1 - 0.5 * (1 + math.erf(out["sigma"] / math.sqrt(2)))))
    assert out["consistent"]
    assert not consistency([(12.3, 0.2), (11.4, 0.2)], alpha=0.01)["consistent"]
    three = consistency([(1.0, 1.0), (2.0, 1.0), (3.0, 2.0)], alpha=0.01)
    mean = (1 + 2 + 3 / 4) / 2.25
    assert three["chi2"] == pytest.approx((1 - mean) ** 2 + (2 - mean) ** 2 + (3 - mean) ** 2 / 4)
    assert three["dof"] == 2


def test_the_joint_score_is_the_sum_of_each_maneuvers_own():
    (ma, da, _), (mb, db, _) = _vane_maneuver("paper", 1, 2.0), _vane_maneuver("3211", 2, 2.0)
    sel = Selection(ma, da, "diagonal", 0.01, others=((mb, db),))
    state, _ = sel.with_noise_model("off")
    vane = make_effect("vane_position:beta", AC)
    lm, p, note = score_test(state, vane)
    assert not note
    # second implementation: each maneuver's own residuals, sensitivities and noise at its
    # part of the joint fit, g and F summed onto the joint vector by name
    L_joint = null_sensitivities(state, vane)[0]
    names = list(L_joint.names)
    g, F = np.zeros(len(names)), np.zeros((len(names),) * 2)
    for s, label in enumerate(L_joint.labels):
        own = segment_state(state, s)
        L, v, J, _ = null_sensitivities(own, vane)
        W = np.linalg.solve(own.spectra, J)
        idx = [names.index(f"{label}.{n}" if n in L.nuisance_names else n) for n in L.names]
        g[idx] += 2 * np.real(np.einsum("kip,ki->p", W.conj(), v))
        F[np.ix_(idx, idx)] += 2 * np.real(np.einsum("kip,kiq->pq", J.conj(), W))
    n_real = 2 * (da.m + db.m) * 5
    expected = float(g @ np.linalg.solve(F, g)) * (1 - len(names) / n_real)
    assert lm == pytest.approx(expected, rel=1e-6)
    assert p < 1e-6                       # the vane is there: the score sees it at once


@pytest.fixture(scope="module")
def both_with_vane():
    return diagnose_maneuvers([_vane_maneuver("paper", 1, 2.0),
                               _vane_maneuver("3211", 2, 2.0)], LoopSettings(kinds=VANE))


def test_the_joint_loop_finds_the_vane_with_the_information_of_both(both_with_vane):
    result, report = both_with_vane
    assert result.added == ("vane_position:beta",)
    joint = result.effect_estimate("vane_position:beta")
    for key, truth in (("x_m", 2.0), ("z_m", 0.5)):
        value, bound = joint[key]
        assert abs(value - truth) <= 3 * bound, (key, value, bound)
        entry = report["effects"]["vane_position:beta"]["parameters"][key]
        alone = entry["estimates"]
        print(key, "joint", value, bound, "each alone", alone)
        # more information than either maneuver alone
        assert all(bound < 0.9 * b for _, b in alone)
        # the joint estimate is the inverse-variance mean of the two maneuvers' own fits
        mean, sd = entry["weighted_mean"]
        assert abs(value - mean) <= 0.25 * bound
        assert sd == pytest.approx(bound, rel=0.1)
    assert report["effects"]["vane_position:beta"]["consistent"]
    doc = result.to_json()
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc
    assert set(doc["after"]["residual_rms"]) == {"s1", "s2"}
    assert [s["label"] for s in doc["settings"]["segments"]] == ["s1", "s2"]
    assert result.verdict == "explained"


def test_a_vane_on_one_maneuver_only_is_not_made_shared():
    # one maneuver with the vane 2 m ahead, one without: a shared vane position fits one
    # or the other (its joint likelihood has a mode near each, each maneuver's residual
    # variance profiled out), never both, and is not accepted; the structure it leaves
    # is reported where it is, in the first maneuver only
    result, _ = diagnose_maneuvers([_vane_maneuver("paper", 1, 2.0),
                                    _vane_maneuver("3211", 3, 0.0, 0.0)],
                                   LoopSettings(kinds=VANE))
    assert result.added == ()
    assert result.verdict == "unexplained structure remains"
    assert {u["segment"] for u in result.unexplained} == {"s1"}
    assert {u["output"] for u in result.unexplained} == {"beta"}
    assert "s1: beta" in result.verdict_line()


GUST = (Turbulence("beta_gust", 0.003, L=533 * 0.3048),)


def _pair(seed, turbulent):
    records = [simulate_flight(AC, case="III", noise=0.02 if turbulent else 0.03,
                               seed=seed + i, input=form,
                               turbulence=GUST if turbulent else (),
                               turbulence_seed=seed + i)
               for i, form in enumerate(("paper", "3211"))]
    return ([LateralModel(AC, "III")] * 2,
            [FrequencyData.from_flight(r, (0.1, 10.0)) for r in records], records)


def _alarms(seeds, turbulent):
    out = []
    for seed in seeds:
        models, fdata, records = _pair(seed, turbulent)
        result = diagnose(models, fdata, LoopSettings(), flight=records)
        assert result.noise_model["decision"] == ("on" if turbulent else "off")
        if result.added:
            out.append((seed, result.added))
    return out


def test_two_maneuvers_without_a_missing_effect_accept_nothing():
    assert _alarms([5], turbulent=False) == []
    assert _alarms([100], turbulent=True) == []


@pytest.mark.slow
def test_two_maneuvers_without_a_missing_effect_accept_nothing_full():
    white = _alarms(range(300, 320, 2), turbulent=False)
    rough = _alarms(range(400, 420, 2), turbulent=True)
    print(f"false alarms on pairs: white {white}, turbulent {rough} (10 pairs each)")
    assert len(white) <= 1 and len(rough) <= 1, (white, rough)


def test_diagnose_command_fits_several_maneuvers_jointly(tmp_path, capsys):
    from conftest import run_cli

    from bayeslat.data.io import write_flight_data

    for name, (form, seed) in (("a", ("paper", 1)), ("b", ("3211", 2))):
        write_flight_data(_vane_maneuver(form, seed, 2.0)[2], tmp_path / f"{name}.csv")
    code, _, err = run_cli(capsys, "diagnose", tmp_path / "a.csv", tmp_path / "b.csv",
                           "-o", tmp_path / "loop.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "loop.json").read_text())
    assert [m["label"] for m in doc["segments"]] == ["s1", "s2"]
    assert doc["segments"][1]["source"].endswith("b.csv")
    assert "vane_position:beta" in [a["effect"] for a in doc["added"]]
    x = next(a for a in doc["added"] if a["effect"] == "vane_position:beta")["parameters"]
    assert abs(x["x_m"] - 2.0) <= 3 * x["crb"]["x_m"]
    effects = doc["consistency"]["effects"]
    assert effects and all(e["consistent"] for e in effects.values()), effects
    assert set(doc["after"]["time_fit"]) == {"s1", "s2"}
    assert "fitted jointly" in err and "consistent across maneuvers" in err
    # the Python API with a list runs the same joint loop
    import bayeslat

    diagnosis = bayeslat.diagnose([tmp_path / "a.csv", tmp_path / "b.csv"])
    api = json.loads(json.dumps(diagnosis.to_json()))
    assert api["after"] == doc["after"] and api["consistency"] == doc["consistency"]
    fig = diagnosis.plot()                  # a column of residual spectra per maneuver
    assert len(fig.axes) == 10 and fig.axes[1].get_title() == "maneuver s2"
    # the report of a joint LOOP.json: a residual row per maneuver and output
    code, _, err = run_cli(capsys, "report", tmp_path / "loop.json", "-o", tmp_path / "report")
    assert code == 0, err
    html = (tmp_path / "report" / "index.html").read_text()
    assert "<td class='text'>s1 beta</td>" in html and "<td class='text'>s2 ay</td>" in html
    # ... and each maneuver's time histories and spectra, rebuilt from its own data file:
    # the residual in the report is Z - Y of that maneuver with its own nuisance values
    folder = tmp_path / "report"
    assert {p.name for p in folder.glob("*.png")} >= {
        "time_histories_s1.png", "time_histories_s2.png", "spectra_s1_before.png",
        "spectra_s2_after.png"}
    from bayeslat.inference.likelihood import Likelihood
    from bayeslat.report.numbers import loop_spectra
    from bayeslat.report.source import read_source

    source = read_source(tmp_path / "loop.json")
    spectra = {s.label.split(":")[0]: s for s in loop_spectra(source)}
    label, flight, likelihood = source.segments[1]
    assert label == "s2" and str(flight.source).endswith("b.csv")
    after = doc["after"]["parameters"]
    model = likelihood.model.with_pieces(*spectra_effects(likelihood, doc))
    model = model.with_parameters(**{n: after[n]["value"] for n in model.param_names})
    theta = np.concatenate([model.theta0, [after[f"s2.{n}"]["value"]
                                           for n in likelihood.nuisance_names]])
    own = Likelihood(model, likelihood.data, boundary=likelihood.boundary)
    np.testing.assert_allclose(spectra["s2 after"].residual, own.residuals(theta),
                               rtol=1e-9, atol=1e-12)
    assert not np.allclose(spectra["s1 after"].residual[:5], own.residuals(theta)[:5])
    # DATA names one file; a loop of several maneuvers rebuilds each from its own
    code, _, err = run_cli(capsys, "report", tmp_path / "loop.json", tmp_path / "a.csv",
                           "-o", tmp_path / "report2")
    assert code == 2 and "2 maneuvers" in err and len(err.strip().splitlines()) == 1


def spectra_effects(likelihood, doc):
    from bayeslat.model.effects import make_effect

    base = likelihood.model
    return [make_effect(a["effect"], base.aircraft, base_case=base.case, forms=base.forms)
            for a in doc["added"]]
