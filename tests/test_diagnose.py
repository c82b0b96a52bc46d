"""The diagnosis loop: residual analysis, tracing an undeclared effect, before/after.

Data with an effect the estimation model does not declare come from the time-domain
simulator (delays on a 10x finer grid, so that the delayed input is exact; sensor
positions from the simulated states and their derivatives; the unsteady terms with
scaled indicial functions; bias and drift added to the channel), effect size and target
drawn from each test's seed. The loop is given only the data and the base model.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from bayeslat.datasets.twin_otter import data_folder
from bayeslat.aircraft import load_aircraft
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.loop.replay import simulate_model, time_histories
from bayeslat.model.pieces import ScaledIndicial
from bayeslat.loop.report import LoopResult
from bayeslat.loop.residual_tests import (band_limited_time_series, band_scan, coherence_scan,
                                          whiteness_test)
from bayeslat.paper.twin_otter import twin_otter_loop
from bayeslat.model.effects import compose, make_effect
from bayeslat.data.record import FlightData
from bayeslat.errors import DataError
from bayeslat.aero.forms import steady_value
from bayeslat.data.fourier import fourier_transform
from bayeslat.aero.indicial import unsteady_forms
from bayeslat.sim.inputs import make_input
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.names import INPUT_NAMES, OUTPUT_NAMES
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, foh_discretise, simulate, simulate_flight, state_space

AC = "navion-sweep30"
T, DT, NOISE = 30.0, 0.02, 0.05
FINE = 10
t = DT * np.arange(int(round(T / DT)) + 1)
t_fine = (DT / FINE) * np.arange((t.size - 1) * FINE + 1)
DATA = data_folder()


def _flight(z, u, source="test"):
    return FlightData(t=t, outputs=z, inputs=u, metadata={"aircraft": AC}, source=source)


def run_loop(data, model, band=(0.1, 10.0), step=None, *, time_domain=True, validate=None):
    """The loop on a record with the default settings (time-domain replay if asked)."""
    if isinstance(model, str):
        model = LateralModel(model, "III")
    fdata = FrequencyData.from_flight(data, band, step=step)
    return diagnose(model, fdata, LoopSettings(), flight=data if time_domain else None,
                    validate=validate)


def _forms(sidewash: float, aileron: float | None):
    """Indicial functions with the sidewash lag scaled, and the aileron terms scaled
    (``aileron=None``: steady aileron terms only, which a case III fit absorbs)."""
    f = unsteady_forms(AC)
    keep = None if aileron is None else 0.0

    def scaled(form, scale):
        return ScaledIndicial(form, steady_value(form) if keep is None else keep, scale)

    return dataclasses.replace(
        f, sidewash_beta=ScaledIndicial(f.sidewash_beta, steady_value(f.sidewash_beta), sidewash),
        sidewash_aileron=scaled(f.sidewash_aileron, 0.0 if aileron is None else aileron),
        downwash_aileron=scaled(f.downwash_aileron, 0.0 if aileron is None else aileron))


def effect_data(kind: str, seed: int):
    """(data, base model, effect name, {parameter prefix: true value}, grid kwargs of loop)."""
    rng = np.random.default_rng(seed)
    ac = load_aircraft(AC)
    u = make_input("paper", t)
    base = LateralModel(ac, "III")
    kw = {}
    z = None
    if kind in ("sensor_delay", "input_delay"):
        tau = round(rng.uniform(0.03, 0.08) / (DT / FINE)) * (DT / FINE)
        late = make_input("paper", t_fine, start=1.0 + tau)
        if kind == "sensor_delay":
            target = OUTPUT_NAMES[rng.integers(5)]
            z = simulate(ac, t, u)
            z[:, OUTPUT_NAMES.index(target)] = simulate(ac, t_fine, late)[::FINE, OUTPUT_NAMES.index(target)]
        else:
            target = INPUT_NAMES[rng.integers(2)]
            actual = make_input("paper", t_fine)
            j = INPUT_NAMES.index(target)
            actual[:, j] = late[:, j]
            z = simulate(ac, t_fine, actual)[::FINE]
        truth = {"tau_s": tau}
    elif kind in ("vane_position", "accelerometer_position"):
        target = "beta" if kind == "vane_position" else "ay"
        ahead, above = rng.uniform(1.0, 3.0), rng.uniform(0.3, 1.0)
        z = simulate(ac, t, u)
        ss = state_space(ac)
        rates = z[:, :4] @ ss.A.T + u @ ss.B.T if kind != "vane_position" else z[:, :4]
        gain = ac.U if kind == "vane_position" else ac.g
        z[:, OUTPUT_NAMES.index(target)] += (ahead * rates[:, 2] + above * rates[:, 1]) / gain
        truth = {"x_m": ahead, "z_m": above}
    elif kind == "derivative":
        target = ("Cyp", "Cnp", "Clr")[rng.integers(3)]
        held = ac.derivatives[target] * rng.uniform(0.0, 0.5)
        base = LateralModel(ac, "III", fixed=tuple(ac.fixed) + (target,),
                            derivatives={**ac.derivatives, target: held})
        z = simulate(ac, t, u)
        truth = {f"d_{target}": ac.derivatives[target] - held}
    elif kind in ("sidewash_lag", "aileron_vortex"):
        target, scale = None, rng.uniform(0.7, 1.5)
        forms = _forms(scale, None) if kind == "sidewash_lag" else _forms(0.0, scale)
        z = simulate(ac, t, u, case="I", forms=forms)
        truth = {"scale": scale}
    elif kind == "fin_buildup":
        target, scale = None, rng.uniform(0.5, 1.5)
        f = unsteady_forms(AC)
        f = dataclasses.replace(f, fin_buildup=dataclasses.replace(f.fin_buildup,
                                                                   y=f.fin_buildup.y * scale))
        z = simulate(ac, t, u, case="III", forms=f, fin_buildup=True)
        truth = {"scale": scale}
    elif kind in ("drift", "bias"):
        target = OUTPUT_NAMES[rng.integers(5)]
        z = simulate(ac, t, u)
        i = OUTPUT_NAMES.index(target)
        rms = math.sqrt(np.mean(z[:, i] ** 2))
        sign = rng.choice([-1.0, 1.0])
        z = add_noise(z, NOISE, rng)
        if kind == "drift":
            size = sign * rng.uniform(0.3, 0.6) * rms / T
            z[:, i] += size * (t - T / 2)
            truth = {"d_": size}
        else:
            size = sign * rng.uniform(0.2, 0.5) * rms
            z[:, i] += size
            truth = {"b_": size}
            # a bias is invisible on 2 pi k/T: use the half-way grid (2 k + 1) pi/T
            kw = {"band": (3 * math.pi / T, 10.0), "step": 2 * math.pi / T}
        return _flight(z, u), base, f"{kind}:{target}", truth, kw
    z = add_noise(z, NOISE, rng)
    name = kind if target is None else f"{kind}:{target}"
    return _flight(z, u), base, name, truth, kw


def _check_found(result: LoopResult, name: str, truth: dict):
    assert result.added == (name,), result.history
    assert result.verdict == "explained"
    estimate = result.effect_estimate(name)
    for prefix, value in truth.items():
        (key,) = [k for k in estimate if k.startswith(prefix)]
        est, crb = estimate[key]
        assert abs(est - value) <= 3 * crb, (key, est, value, crb)
    i = OUTPUT_NAMES.index(name.split(":")[1]) if ":" in name and not name.startswith(
        ("input_delay", "derivative")) else None
    before, after = result.analysis_before.rms, result.analysis_after.rms
    assert result.after.log_likelihood > result.before.log_likelihood
    if i is not None:
        assert after[i] < before[i]
        assert result.time_rms_after[i] < result.time_rms_before[i]
    else:
        assert np.all(after <= before * 1.001) and np.any(after < 0.9 * before)
        assert np.mean(result.time_rms_after / result.time_rms_before) < 1


KINDS = [("sensor_delay", 1), ("sensor_delay", 2), ("input_delay", 0), ("input_delay", 2),
         ("vane_position", 0), ("accelerometer_position", 0), ("derivative", 1),
         ("sidewash_lag", 2), ("aileron_vortex", 1), ("fin_buildup", 2), ("drift", 4),
         ("bias", 1)]


@pytest.mark.parametrize("kind,seed", KINDS)
def test_loop_names_the_undeclared_effect_and_estimates_it(kind, seed):
    data, base, name, truth, kw = effect_data(kind, seed)
    result = run_loop(data, base, **kw)
    _check_found(result, name, truth)
    doc = result.to_json()
    assert doc["added"][0]["effect"] == name
    assert [c for c in doc["candidates"] if c["effect"] == name and c["accepted"]]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["sensor_delay", "input_delay", "vane_position",
                                  "accelerometer_position", "derivative", "sidewash_lag",
                                  "aileron_vortex", "fin_buildup", "drift", "bias"])
def test_loop_finds_each_kind_over_seeds(kind):
    found = 0
    seeds = range(10, 20)
    for seed in seeds:
        data, base, name, truth, kw = effect_data(kind, seed)
        result = run_loop(data, base, time_domain=False, **kw)
        if result.added and result.added[0] == name:
            est = result.effect_estimate(name)
            found += all(abs(est[k][0] - v) <= 3 * est[k][1]
                         for p, v in truth.items() for k in est if k.startswith(p))
        elif result.added and name in result.alternatives.get(result.added[0], []):
            found += 1      # an alias the data cannot tell apart, and the loop says so
    assert found >= 9, found


def _false_alarms(seeds):
    accepted = []
    for seed in seeds:
        data = simulate_flight(AC, input="paper", case="III", noise=NOISE, seed=seed)
        result = run_loop(data, AC, time_domain=False)
        if result.added:
            accepted.append((seed, result.added))
    return accepted


def test_no_false_alarms_without_a_missing_effect():
    seeds = range(100, 120)
    accepted = _false_alarms(seeds)
    assert len(accepted) <= 1, accepted          # nothing accepted in >= 95 % of 20 seeds


@pytest.mark.slow
def test_no_false_alarms_without_a_missing_effect_full():
    seeds = range(200, 300)
    accepted = _false_alarms(seeds)
    assert len(accepted) <= 5, accepted


def _structural_mode_data(seed, wn=13.5, zeta=0.03, gain=1.0):
    """A lightly damped mode in the roll-rate gyro: p + gain * 2 zeta wn s/(s^2 + 2 zeta wn s
    + wn^2) p, flown with multisines up to 20 rad/s (so the mode is excited)."""
    rng = np.random.default_rng(seed)
    ac = load_aircraft(AC)
    u = make_input("multisine", t, band=(0.4, 20.0))
    z = simulate(ac, t, u)
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    phi, g0, g1 = foh_discretise(A, np.array([[0.0], [1.0]]), DT)
    q = np.zeros((t.size, 2))
    p = z[:, 1]
    for n in range(1, t.size):
        q[n] = phi @ q[n - 1] + g0[:, 0] * p[n - 1] + g1[:, 0] * p[n]
    z[:, 1] += gain * 2 * zeta * wn * q[:, 1]
    return _flight(add_noise(z, NOISE, rng), u)


@pytest.mark.parametrize("seed", [0, 1])
def test_effect_outside_the_catalogue_is_reported_not_explained_away(seed):
    wn = 13.5
    result = run_loop(_structural_mode_data(seed, wn), AC, band=(0.1, 20.0), time_domain=False)
    assert result.added == ()
    assert result.verdict == "unexplained structure remains"
    outputs = {u["output"] for u in result.unexplained}
    assert outputs == {"p"}
    bands = [u["omega_rad_s"] for u in result.unexplained]
    assert any(lo <= wn <= hi and hi - lo < 10 for lo, hi in bands), bands
    assert result.to_json()["verdict"] == "unexplained structure remains"


def test_case_I_data_from_the_case_III_model_finds_the_unsteady_terms():
    ac = load_aircraft(AC)
    data = simulate_flight(ac, input="paper", case="I", noise=NOISE, seed=5)
    result = run_loop(data, LateralModel(ac, "III"), time_domain=False)
    assert set(result.added) & {"sidewash_lag", "aileron_vortex"}
    assert set(result.added) <= {"sidewash_lag", "aileron_vortex", "fin_buildup"}
    shifts = result.parameter_shifts()
    moved = 0
    for name, s in shifts.items():
        if not name.startswith("C"):
            continue
        truth = ac.derivatives[name]
        err_before, err_after = abs(s["before"] - truth), abs(s["after"] - truth)
        if err_before > 3 * s["crb_before"]:          # biased before: must move toward truth
            assert err_after < 0.5 * err_before, name
            moved += 1
        assert err_after < 4 * s["crb_after"] + 0.01 * abs(truth), name
    assert moved >= 8
    for name in result.added:
        (scale,) = result.effect_estimate(name).values()
        assert abs(scale[0] - 1.0) < 0.15


def test_loop_json_follows_the_documented_format_and_is_strict_json():
    data, base, name, truth, kw = effect_data("sensor_delay", 1)
    second = simulate_flight(AC, input="doublet", case="III", noise=NOISE, seed=9)
    # the second maneuver carries the same sensor delay
    tau = truth["tau_s"]
    i = OUTPUT_NAMES.index(name.split(":")[1])
    z = second.outputs.copy()
    z[:, i] = np.interp(second.t - tau, second.t, z[:, i], left=0.0)
    second = dataclasses.replace(second, outputs=z)
    result = run_loop(data, base, validate=second)
    doc = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert set(doc) >= {"before", "candidates", "added", "after", "validation", "verdict",
                        "unexplained"}
    for key in ("before", "after"):
        assert set(doc[key]) >= {"model", "log_likelihood", "residual_rms", "parameters"}
        assert set(doc[key]["residual_rms"]) == set(OUTPUT_NAMES)
    assert doc["after"]["model"] == f"III + {name}"
    assert doc["added"] == [{"effect": name, "parameters": {"tau_s": pytest.approx(
        result.effect_estimate(name)["tau_s"][0]), "crb": pytest.approx(
        result.effect_estimate(name)["tau_s"][1])}, "description": doc["added"][0]["description"]}]
    for c in doc["candidates"]:
        assert set(c) >= {"effect", "statistic", "p_value", "delta_log_likelihood", "accepted"}
    assert doc["verdict"] in ("explained", "unexplained structure remains",
                              "no significant residual structure")
    v = doc["validation"]
    assert v["after"]["residual_rms"][name.split(":")[1]] < v["before"]["residual_rms"][name.split(":")[1]]
    assert set(v["before"]) >= {"residual_rms", "relative_error", "residual_rms_time"}
    shifts = doc["after"]["parameter_shifts"]
    assert set(shifts["Clp"]) >= {"before", "after", "shift", "crb_before", "crb_after"}
    for key in ("before", "after"):
        fit = doc[key]["time_fit"]
        assert set(fit["x0"]) == {"beta", "p", "r", "phi"} and set(fit["bias"]) == set(OUTPUT_NAMES)
    assert all("t_s" in u for u in doc["unexplained"])


def test_whiteness_band_and_coherence_statistics_are_calibrated():
    rng = np.random.default_rng(1)
    m = 60
    omega = np.linspace(0.2, 12, m)
    p_white, flagged = [], 0
    for _ in range(300):
        v = (rng.standard_normal((m, 5)) + 1j * rng.standard_normal((m, 5))) / math.sqrt(2)
        p_white.append(whiteness_test(v[:, 0])["p_value"])
        bands, _ = band_scan(omega, v, 0.01)
        flagged += bool(bands)
    p_white = np.array(p_white)
    assert 0.02 < np.mean(p_white < 0.05) < 0.09
    assert flagged <= 6                               # family-wise 1 %
    # a bump in one output's band is found where it is
    v = (rng.standard_normal((m, 5)) + 1j * rng.standard_normal((m, 5))) / math.sqrt(2)
    bump = (omega > 6) & (omega < 7.5)
    v[bump, 3] *= 5
    bands, _ = band_scan(omega, v, 0.01)
    assert [b.output for b in bands] == ["phi"]
    assert bands[0].omega[0] >= 5.5 and bands[0].omega[1] <= 8.0
    # correlated residuals fail the whiteness test
    smooth = np.convolve(v[:, 0], np.ones(4), "same")
    assert whiteness_test(smooth)["p_value"] < 1e-6
    # residuals proportional to a regressor in a window are coherent with it
    r = rng.standard_normal(m) + 1j * rng.standard_normal(m)
    v[:, 2] += 2 * np.where(omega < 3, r, 0)
    coh = coherence_scan(omega, v, {"dr": r})
    assert coh["r"]["dr"]["p_value"] < 1e-4 and coh["r"]["dr"]["omega_rad_s"][1] < 3.5
    assert coh["beta"]["dr"]["p_value"] > 1e-4


def test_time_domain_model_matches_the_frequency_domain_one():
    ac = load_aircraft(AC)
    data = simulate_flight(ac, input="paper", case="III")
    effects = [make_effect(n, ac) for n in ("sensor_delay:r", "input_delay:da",
                                             "vane_position:beta", "accelerometer_position:ay",
                                             "derivative:Cyr", "aileron_vortex")]
    model = compose(LateralModel(ac, "III"), effects).with_parameters(**{
        "sensor_delay:r.tau_s": 0.04, "input_delay:da.tau_s": 0.06, "vane_position:beta.x_m": 2.0,
        "vane_position:beta.z_m": 0.5, "accelerometer_position:ay.x_m": 1.5,
        "derivative:Cyr.d_Cyr": 0.2, "aileron_vortex.scale_aileron": 0.8})
    y = simulate_model(model, data)
    fd = FrequencyData.from_flight(dataclasses.replace(data, outputs=y), (0.1, 10.0))
    L = Likelihood(model, fd)
    v = L.residuals(L.theta0)
    rel = np.sqrt(np.mean(np.abs(v) ** 2, axis=0) / np.mean(np.abs(fd.Z) ** 2, axis=0))
    assert np.all(rel < 5e-3), rel
    for name, value in (("fin_buildup", 1.2), ("sidewash_lag", 0.8)):
        effect = make_effect(name, ac)
        model = compose(LateralModel(ac, "III"), [effect]).with_parameters(
            **{effect.parameters[0].name: value})
        fd = FrequencyData.from_flight(
            dataclasses.replace(data, outputs=simulate_model(model, data)), (0.1, 10.0))
        L = Likelihood(model, fd)
        v = L.residuals(L.theta0)
        assert np.all(np.sqrt(np.mean(np.abs(v) ** 2, axis=0) /
                              np.mean(np.abs(fd.Z) ** 2, axis=0)) < 1e-3), name
    # band-limited inverse transform round trip
    x = band_limited_time_series(fd, fd.Z, data.t)
    back = fourier_transform(data.t, x, fd.omega)
    np.testing.assert_allclose(back, fd.Z, atol=1e-3 * np.max(np.abs(fd.Z)))


def test_loop_settings_restrict_the_search_and_are_reported():
    data, base, name, truth, kw = effect_data("sensor_delay", 1)
    offered = (name, "input_delay:da", "vane_position:beta")
    said = []
    settings = LoopSettings(candidates=list(offered), alpha=0.05, n_refit=1, max_effects=1,
                            progress=said.append)
    assert settings.candidates == offered                       # lists are frozen as tuples
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.alpha = 0.01
    result = diagnose(base, FrequencyData.from_flight(data, (0.1, 10.0)), settings)
    assert {c.effect for c in result.candidates} == set(offered)
    assert {c.step for c in result.candidates} == {1}           # max_effects = 1
    assert sum(c.refit for c in result.candidates) == 1         # n_refit = 1
    assert result.added == (name,)
    assert result.time_rms_before is None and result.time_rms_after is None
    assert result.settings["alpha"] == 0.05 and result.settings["n_refit"] == 1
    assert result.settings["candidates"] == list(offered)
    assert said[0].startswith("base model III") and said[1] == result.history[0]


def test_loop_refuses_a_flight_record_that_is_not_the_transformed_one():
    data, base, _, _, _ = effect_data("sensor_delay", 1)
    shorter = dataclasses.replace(data, t=data.t[:-50], outputs=data.outputs[:-50],
                                  inputs=data.inputs[:-50])
    with pytest.raises(DataError, match="transformed from"):
        diagnose(base, FrequencyData.from_flight(data), flight=shorter)


def test_residual_analysis_of_a_good_fit_is_clean():
    data = simulate_flight(AC, input="paper", case="III", noise=NOISE, seed=7)
    result = run_loop(data, AC, time_domain=False)
    assert result.verdict == "no significant residual structure"
    assert result.unexplained == ()
    a = result.analysis_after
    np.testing.assert_allclose(a.rms, np.sqrt(a.noise_variance), rtol=1e-6)
    assert np.all(np.abs(np.log(a.robust_variance / a.noise_variance)) < 0.6)


def test_figures_of_the_loop():
    import matplotlib
    from matplotlib.figure import Figure

    from bayeslat.plots.diagnose import residual_spectra_figure, time_history_figure

    matplotlib.use("Agg")
    data, base, name, truth, kw = effect_data("sensor_delay", 4)
    result = run_loop(data, base, time_domain=False)
    fig = residual_spectra_figure(result)
    assert isinstance(fig, Figure) and len(fig.axes) == 5
    fig = time_history_figure(time_histories(result, data), title="test")
    assert isinstance(fig, Figure) and len(fig.axes) == 5


@pytest.mark.skipif(not (DATA / "totter_f1_017_data.mat").exists(), reason="Twin Otter data not found")
def test_twin_otter_loop_reports_before_and_after():
    result = twin_otter_loop(DATA)
    doc = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert doc["before"]["model"] == "III"
    assert doc["after"]["log_likelihood"] >= doc["before"]["log_likelihood"]
    assert not any(a["effect"].startswith(("bias", "drift")) for a in doc["added"])
    assert "bias" in doc["not_offered"] and "sidewash_lag" in doc["not_offered"]
    for key in ("before", "after"):
        assert set(doc["validation"][key]["relative_error"]) == set(OUTPUT_NAMES)
        assert all(0 < e < 0.5 for e in doc["validation"][key]["relative_error"].values())
        # replayed with initial state and biases fitted, the time-domain error is a
        # fraction of each output's RMS (from trim, unfitted, phi's was over 100 %)
        assert all(0 < e < 0.2 for e in doc[key]["time_fit"]["relative_error"].values())
    assert all(doc["after"]["time_fit"]["relative_error"][o]
               <= doc["before"]["time_fit"]["relative_error"][o] for o in OUTPUT_NAMES)


@pytest.mark.skipif(not (DATA / "totter_f1_017_data.mat").exists(), reason="Twin Otter data not found")
def test_diagnose_of_a_mat_file_compares_maximised_likelihoods(tmp_path, capsys):
    """Adding parameters to a fit maximised over the same noise model cannot lose
    likelihood: every candidate of the loop on the Twin Otter's .mat (its defaults) gains
    (delta ln L >= 0, up to the fit's tolerance). Under SIDPAC's weighting (the .mat
    default of estimate) the same candidates lose up to hundreds (it is not the noise
    covariance that maximises the likelihood it is used in), which is why the loop takes
    the diagonal form with process noise for every file type."""
    from conftest import run_cli

    mat = DATA / "totter_f1_017_data.mat"
    docs = {}
    for name, extra in (("default", ()), ("sidpac", ("--noise", "sidpac"))):
        out = tmp_path / f"{name}.json"
        code, _, _ = run_cli(capsys, "diagnose", mat, "--model", "III", *extra, "-o", out)
        assert code == 0
        docs[name] = json.loads(out.read_text())
    assert docs["default"]["estimation"]["noise_form"] == "diagonal"
    assert docs["default"]["estimation"]["process_noise"] == "auto"
    gains = [c["delta_log_likelihood"] for c in docs["default"]["candidates"]
             if c.get("delta_log_likelihood") is not None]
    assert gains and min(gains) >= -1e-6, min(gains)
    assert docs["sidpac"]["estimation"]["noise_form"] == "sidpac"      # --noise honoured
    assert min(c["delta_log_likelihood"] for c in docs["sidpac"]["candidates"]
               if c.get("delta_log_likelihood") is not None) < -1.0
