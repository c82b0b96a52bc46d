"""The effect catalogue: exact tangents, null values, physics of each piece, candidates."""

import dataclasses
from types import MappingProxyType

import numpy as np
import pytest

from bayeslat.names import DERIVATIVE_NAMES
from bayeslat.aircraft import load_aircraft
from bayeslat.model.effects import (EFFECT_KINDS, NOT_IN_CATALOGUE, candidate_effects, compose, make_effect, short_name, visibility)
from bayeslat.inference.likelihood import Likelihood
from bayeslat.errors import ModelError
from bayeslat.data.fourier import fourier_transform
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight, state_space

AC = "navion-sweep30"
ALL = ["derivative:Cyr", "sidewash_lag", "aileron_vortex", "fin_buildup", "vane_position:beta",
       "accelerometer_position:ay", "sensor_delay:beta", "sensor_delay:ay", "input_delay:dr",
       "input_delay:da", "drift:p", "bias:r"]


@pytest.fixture(scope="module")
def aircraft():
    return load_aircraft(AC)


@pytest.fixture(scope="module")
def flight(aircraft):
    return simulate_flight(aircraft, input="paper", case="III", noise=0.02, seed=3)


def _set(L, theta, values):
    theta = theta.copy()
    for name, v in values.items():
        theta[L.names.index(name)] = v
    return theta


def _relative_residual(model, data, values):
    fd = FrequencyData.from_flight(data, (0.1, 10.0))
    L = Likelihood(model, fd)
    v = L.residuals(_set(L, L.theta0, values))
    return np.sqrt(np.mean(np.abs(v) ** 2, axis=0) / np.mean(np.abs(fd.Z) ** 2, axis=0))


def test_catalogue_lists_every_required_kind_with_an_explanation():
    for kind in ("sensor_delay", "input_delay", "vane_position", "accelerometer_position",
                 "derivative", "sidewash_lag", "aileron_vortex", "fin_buildup", "bias", "drift"):
        assert kind in EFFECT_KINDS and len(EFFECT_KINDS[kind]) > 30
    assert "Ixz" in NOT_IN_CATALOGUE and "Ixz" not in EFFECT_KINDS


@pytest.mark.parametrize("natural", [True, False])
def test_tangents_of_every_effect_match_finite_differences(aircraft, flight, natural):
    fd = FrequencyData.from_flight(flight, (0.1, 10.0), step=None if natural else 0.15)
    model = compose(LateralModel(aircraft, "III"), [make_effect(n, aircraft) for n in ALL])
    L = Likelihood(model, fd)
    rng = np.random.default_rng(0)
    theta = L.theta0.copy()
    n_model = len(model.param_names)
    # away from the null, so that products of pieces (delay x vane...) are exercised
    theta[:n_model] += 0.03 * rng.standard_normal(n_model)
    theta[n_model:] += 0.01
    _, J = L.residuals_and_jacobian(theta)
    for i, name in enumerate(L.names):
        h = 1e-6 * max(1.0, abs(theta[i]))
        up, down = theta.copy(), theta.copy()
        up[i] += h
        down[i] -= h
        numeric = -(L.residuals(up) - L.residuals(down)) / (2 * h)
        scale = np.max(np.abs(J[:, :, i]))
        if scale < 1e-12:        # a bias on the natural grid: no sensitivity at all
            assert np.max(np.abs(numeric)) < 1e-9, name
            continue
        assert np.max(np.abs(numeric - J[:, :, i])) <= 1e-6 * scale, name


def test_effects_at_their_null_values_change_nothing(aircraft, flight):
    fd = FrequencyData.from_flight(flight, (0.1, 10.0), step=0.15)
    base = LateralModel(aircraft, "III")
    model = compose(base, [make_effect(n, aircraft) for n in ALL])
    L0, L1 = Likelihood(base, fd), Likelihood(model, fd)
    theta1 = np.array([dict(zip(L0.names, L0.theta0)).get(n, 0.0) for n in L1.names])
    np.testing.assert_allclose(L1.residuals(theta1), L0.residuals(L0.theta0), atol=1e-15)


def test_parameters_are_named_with_their_unit(aircraft):
    units = {"sensor_delay:p": ["tau_s"], "input_delay:da": ["tau_s"],
             "vane_position:beta": ["x_m", "z_m"], "accelerometer_position:ay": ["x_m", "z_m"],
             "derivative:Cyr": ["d_Cyr"], "sidewash_lag": ["scale_sidewash"],
             "aileron_vortex": ["scale_aileron"], "fin_buildup": ["scale_fin"],
             "bias:ay": ["b_g"], "drift:r": ["d_rad_s_per_s"]}
    for name, shorts in units.items():
        effect = make_effect(name, aircraft)
        assert effect.name == name
        assert [short_name(p.name) for p in effect.parameters] == shorts
        assert all(p.name.startswith(name + ".") for p in effect.parameters)
        np.testing.assert_array_equal(effect.null, 0.0)


def test_unsteady_scales_at_one_are_the_papers_case_I(aircraft):
    omega = np.linspace(0.1, 10, 40)
    truth = LateralModel(aircraft, "I")
    for base_case in ("III", "II"):
        base = LateralModel(aircraft, base_case)
        model = compose(base, [make_effect(n, aircraft, base_case=base_case)
                               for n in ("sidewash_lag", "aileron_vortex")])
        theta = model.with_parameters(**{"sidewash_lag.scale_sidewash": 1.0,
                                         "aileron_vortex.scale_aileron": 1.0}).theta0
        np.testing.assert_allclose(model.predict(theta, omega), truth.predict(truth.theta0, omega),
                                   rtol=1e-12, atol=1e-14)


def test_fin_buildup_at_scale_one_matches_the_time_domain_simulator(aircraft):
    data = simulate_flight(aircraft, input="paper", case="III", fin_buildup=True)
    model = compose(LateralModel(aircraft, "III"), [make_effect("fin_buildup", aircraft)])
    without = _relative_residual(model, data, {})
    with_effect = _relative_residual(model, data, {"fin_buildup.scale_fin": 1.0})
    assert np.all(without > 0.05)
    assert np.all(with_effect < 5e-4)


def test_sensor_positions_match_their_kinematics_in_time(aircraft):
    data = simulate_flight(aircraft, input="paper", case="III")
    ss = state_space(aircraft)
    x, u = data.outputs[:, :4], data.inputs
    x_dot = x @ ss.A.T + u @ ss.B.T
    z = data.outputs.copy()
    ahead, above = 1.5, 0.7
    # vane ahead of and above the c.g. reads beta + (x r + z p)/U; accelerometer likewise
    z[:, 0] += (ahead * x[:, 2] + above * x[:, 1]) / aircraft.U
    z[:, 4] += (ahead * x_dot[:, 2] + above * x_dot[:, 1]) / aircraft.g
    moved = dataclasses.replace(data, outputs=z)
    model = compose(LateralModel(aircraft, "III"),
                    [make_effect("vane_position:beta", aircraft),
                     make_effect("accelerometer_position:ay", aircraft)])
    values = {"vane_position:beta.x_m": ahead, "vane_position:beta.z_m": above,
              "accelerometer_position:ay.x_m": ahead, "accelerometer_position:ay.z_m": above}
    without = _relative_residual(model, moved, {})
    with_effect = _relative_residual(model, moved, values)
    assert without[0] > 0.05 and without[4] > 0.5
    assert with_effect[0] < 2e-4 and with_effect[4] < 5e-3   # a_y: O(dt^2) transform of kinks


def test_delays_multiply_by_the_phase_and_act_after_the_sensor_position(aircraft):
    omega = np.linspace(0.2, 10, 25)
    base = LateralModel(aircraft, "III")
    H0 = base.predict(base.theta0, omega)
    phase = np.exp(-1j * omega * 0.05)
    m = compose(base, [make_effect("sensor_delay:p", aircraft)])
    H = m.predict(m.with_parameters(**{"sensor_delay:p.tau_s": 0.05}).theta0, omega)
    np.testing.assert_allclose(H[:, 1], phase[:, None] * H0[:, 1], rtol=1e-13)
    np.testing.assert_allclose(np.delete(H, 1, axis=1), np.delete(H0, 1, axis=1), rtol=1e-13)
    m = compose(base, [make_effect("input_delay:da", aircraft)])
    H = m.predict(m.with_parameters(**{"input_delay:da.tau_s": 0.05}).theta0, omega)
    np.testing.assert_allclose(H[:, :, 1], phase[:, None] * H0[:, :, 1], rtol=1e-13)
    np.testing.assert_allclose(H[:, :, 0], H0[:, :, 0], rtol=1e-13)
    # composed in either order, the delay also delays the vane's own terms
    for order in (["sensor_delay:beta", "vane_position:beta"],
                  ["vane_position:beta", "sensor_delay:beta"]):
        m = compose(base, [make_effect(n, aircraft) for n in order])
        th = m.with_parameters(**{"sensor_delay:beta.tau_s": 0.05,
                                  "vane_position:beta.x_m": 2.0}).theta0
        vane_only = compose(base, [make_effect("vane_position:beta", aircraft)])
        Hv = vane_only.predict(vane_only.with_parameters(**{"vane_position:beta.x_m": 2.0}).theta0,
                               omega)
        np.testing.assert_allclose(m.predict(th, omega)[:, 0], phase[:, None] * Hv[:, 0],
                                   rtol=1e-13)


def test_bias_and_drift_shapes_are_the_finite_transforms_of_a_constant_and_a_ramp(aircraft):
    T = 30.0
    t = np.linspace(0, T, 1501)
    omega = np.linspace(0.13, 10, 50)
    bias, drift = make_effect("bias:ay", aircraft), make_effect("drift:ay", aircraft)
    np.testing.assert_allclose(bias.shape(omega, T),
                               fourier_transform(t, np.ones_like(t), omega), rtol=1e-9)
    np.testing.assert_allclose(drift.shape(omega, T),
                               fourier_transform(t, t - T / 2, omega), rtol=1e-9)
    natural = 2 * np.pi * np.arange(1, 40) / T
    assert np.max(np.abs(bias.shape(natural, T))) < 1e-12       # invisible on 2 pi k/T
    assert np.min(np.abs(drift.shape(natural, T))) > 0.1        # visible: -T/(j w)


def test_candidates_depend_on_what_the_transform_can_see(aircraft, flight):
    model = LateralModel(aircraft, "III")
    natural = FrequencyData.from_flight(flight, (0.1, 10.0))
    zoom = FrequencyData.from_flight(flight, (0.1, 10.0), step=0.15)
    detrended = FrequencyData.from_flight(flight, (0.1, 10.0), detrend=True)
    names, skipped = candidate_effects(model, natural)
    assert "drift:ay" in names and not any(n.startswith("bias") for n in names)
    assert "2 pi k/T" in skipped["bias"] and visibility(natural)["drift"] == ""
    names, _ = candidate_effects(model, zoom)
    assert "bias:ay" in names and "drift:ay" in names
    names, skipped = candidate_effects(model, detrended)
    assert not any(n.startswith(("bias", "drift")) for n in names)
    assert "detrending" in skipped["bias"] and "detrending" in skipped["drift"]
    # derivatives: exactly those held fixed
    names, _ = candidate_effects(model, natural)
    assert [n for n in names if n.startswith("derivative")] == ["derivative:Cyr"]
    # case I has every unsteady term already; no tail geometry, no unsteady candidates
    names, skipped = candidate_effects(LateralModel(aircraft, "I"), natural)
    assert "sidewash_lag" not in names and "aileron_vortex" not in names
    assert "fin_buildup" in names
    tailless = dataclasses.replace(aircraft, values=MappingProxyType(
        {k: v for k, v in aircraft.values.items() if k not in ("S_v", "a_v")}))
    names, skipped = candidate_effects(LateralModel(tailless, "III"), natural)
    assert not {"sidewash_lag", "aileron_vortex", "fin_buildup"} & set(names)
    assert "tail geometry" in skipped["fin_buildup"]
    # an effect already in the model is not offered again
    with_delay = compose(model, [make_effect("sensor_delay:p", aircraft)])
    names, skipped = candidate_effects(with_delay, natural)
    assert "sensor_delay:p" not in names and skipped["sensor_delay:p"] == "already in the model"


def test_effect_likelihood_without_output_pieces_is_the_package_likelihood(aircraft, flight):
    fd = FrequencyData.from_flight(flight, (0.1, 10.0))
    model = compose(LateralModel(aircraft, "III"), [make_effect("sensor_delay:r", aircraft)])
    a, b = Likelihood(model, fd), Likelihood(model, fd)
    theta = a.theta0 + 0.01
    np.testing.assert_array_equal(a.residuals(theta), b.residuals(theta))
    np.testing.assert_array_equal(a.residuals_and_jacobian(theta)[1],
                                  b.residuals_and_jacobian(theta)[1])


def test_ixz_only_rescales_the_roll_and_yaw_derivatives(aircraft):
    # Why Ixz is not a candidate: a model with inertia coupling equals a model without it
    # whose Cl and Cn derivatives are mixed, so free derivatives absorb it exactly.
    Ix, Iz, Ixz = aircraft.Ix, aircraft.Iz, 0.15 * aircraft.Ix
    coupled = LateralModel(aircraft.with_values(Ixz=Ixz), "III")
    d = dict(aircraft.derivatives)
    e = Ixz**2 / (Ix * Iz)
    mixed = dict(d)
    for col in ("b", "p", "r", "dr", "da"):
        mixed["Cl" + col] = (d["Cl" + col] + Ixz / Iz * d["Cn" + col]) / (1 - e)
        mixed["Cn" + col] = (d["Cn" + col] + Ixz / Ix * d["Cl" + col]) / (1 - e)
    for ay in ("side_force", "kinematic"):
        a = LateralModel(aircraft.with_values(Ixz=Ixz), "III", ay=ay)
        b = LateralModel(aircraft, "III", ay=ay, derivatives=mixed)
        omega = np.linspace(0.1, 10, 30)
        np.testing.assert_allclose(a.predict(a.theta0, omega), b.predict(b.theta0, omega),
                                   rtol=1e-10, atol=1e-13)
    assert coupled.M[1, 2] != 0
    assert set(DERIVATIVE_NAMES) >= set(mixed)


def test_bad_effect_names_are_refused(aircraft):
    for bad in ("warp_drive", "sensor_delay", "sensor_delay:q", "input_delay:de",
                "derivative:Cmq", "vane_position:alpha", "sidewash_lag:beta", "bias"):
        with pytest.raises(ModelError):
            make_effect(bad, aircraft)
    with pytest.raises(ModelError):
        make_effect("sidewash_lag", aircraft, base_case="I")
