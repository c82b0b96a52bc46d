"""Equivalent candidates reported as one group, and declared sensors that resolve them.

The data come from the time-domain simulator with a sideslip vane ahead of and above the
c.g. (the states of the simulation, as tests/test_diagnose.py's ``effect_data`` builds
them). With every side-force derivative free, a vane at (x, z) and an accelerometer at
(-x, -z) are exact reparametrisations of each other: with beta' = beta + (x r + z p)/U
as the state, the side-force equation of beta' takes the rates' derivatives into its free
Cy coefficients, the moment equations take -(x r + z p)/U times Cl_beta, Cn_beta into
their rate derivatives only, and the side-force a_y, (U/g)(beta' - ...) - (x r' + z p')/g,
reads as an accelerometer at (-x, -z). So the two refits reach the same likelihood, the
accelerometer's position is minus the vane's, and the beta and control derivatives of
the moment equations are the same in both.
"""

import json
import tomllib
from importlib import resources

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft, parse_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.record import FlightData
from bayeslat.errors import AircraftError
from bayeslat.loop.groups import EQUIVALENT_ANGLE, effect_tangent, largest_angle
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.loop.selection import Selection
from bayeslat.model.effects import make_effect, with_declared_sensors
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.inputs import make_input
from bayeslat.sim.simulate import add_noise, simulate

AC = "navion-sweep30"
T, DT, NOISE = 30.0, 0.02, 0.05
t = DT * np.arange(int(round(T / DT)) + 1)
AHEAD, ABOVE = 2.0, 0.6          # m, the vane's true position
VANE, ACCEL = "vane_position:beta", "accelerometer_position:ay"
UNCHANGED = ("Clb", "Cldr", "Clda", "Cnb", "Cndr", "Cnda")


def vane_data(seed=3, ahead=AHEAD, above=ABOVE):
    """A `paper` maneuver whose beta comes from a vane ``ahead`` m ahead, ``above`` m above."""
    ac = load_aircraft(AC)
    u = make_input("paper", t)
    z = simulate(ac, t, u)
    z[:, 0] += (ahead * z[:, 2] + above * z[:, 1]) / ac.U
    z = add_noise(z, NOISE, np.random.default_rng(seed))
    flight = FlightData(t=t, outputs=z, inputs=u, metadata={"aircraft": AC}, source="vane")
    return FrequencyData.from_flight(flight, (0.1, 10.0))


def declared_airplane(sensors: str):
    """navion-sweep30 with a ``[sensors]`` table."""
    text = (resources.files("bayeslat.aircraft") / f"{AC}.toml").read_text()
    return parse_aircraft(tomllib.loads(text + "\n[sensors]\n" + sensors), "declared.toml")


def test_vane_and_accelerometer_are_equivalent_exactly_when_every_side_force_derivative_is_free():
    data = vane_data()
    for fixed, equivalent in (((), True), (None, False)):    # None: the file's (Cyr held)
        model = LateralModel(AC, "III", fixed=fixed)
        state, sel = Selection(model, data, "diagonal", 0.01).with_noise_model("off")
        vane, accel = (effect_tangent(state, make_effect(n, AC))
                       for n in (VANE, ACCEL))
        angle = largest_angle(vane, accel)
        assert (angle < EQUIVALENT_ANGLE) == equivalent, (fixed, angle)
        if not equivalent:
            assert angle > 0.1


def test_the_equivalent_pair_is_one_group_with_what_each_member_does_to_the_derivatives():
    result = diagnose(LateralModel(AC, "III", fixed=()), vane_data(), LoopSettings())
    doc = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert result.added == (VANE,)                 # the first member in catalogue order
    assert result.verdict == "explained"
    (added,) = doc["added"]
    assert added["effect"] == VANE and set(added["parameters"]) == {"x_m", "z_m", "crb"}
    vane, accel = added["group"]
    assert (vane["effect"], accel["effect"]) == (VANE, ACCEL)
    for k, truth in (("x_m", AHEAD), ("z_m", ABOVE)):
        value, bound = vane["parameters"][k]
        assert abs(value - truth) <= 3 * bound, (k, value, bound)
        assert accel["parameters"][k][0] == pytest.approx(-value, rel=1e-5)
    assert accel["lr_statistic"] == pytest.approx(vane["lr_statistic"], rel=1e-6)
    dv, da = vane["derivative_changes"], accel["derivative_changes"]
    assert set(dv) == set(da) and len(dv) == 15                 # every derivative is free
    for name in UNCHANGED:
        assert da[name]["change"] == pytest.approx(dv[name]["change"], abs=1e-7), name
    # the rate and side-force derivatives are where the two readings of the data differ
    for name in ("Cyp", "Cyda", "Clr", "Cnr"):
        assert abs(da[name]["in_bounds"] - dv[name]["in_bounds"]) > 10, name
    for text in ("vane_x", "accelerometer_x", "[sensors]"):
        assert text in added["separate_by"] and text in result.verdict_note
    (rec,) = [c for c in doc["candidates"] if c["effect"] == VANE and c["accepted"]]
    assert rec["equivalent_to"] == [ACCEL]
    assert "equivalent group" in result.history[0]
    assert doc["declared"] == []


def test_a_near_alias_is_competing_not_equivalent():
    # Cyr held (the airplane file's choice): the accelerometer is no exact reparametrisation
    # of the vane; with a small vane offset its refit comes within the noise of the vane's
    result = diagnose(LateralModel(AC, "III"), vane_data(ahead=0.5, above=0.15),
                      LoopSettings())
    doc = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert result.added == (VANE,) and result.verdict_note is None
    (added,) = doc["added"]
    assert "group" not in added
    lr = {c["effect"]: c for c in doc["candidates"] if c.get("lr_statistic") is not None}
    (accel,) = [c for c in added["competing"] if c["effect"] == ACCEL]
    assert abs(lr[VANE]["lr_statistic"] - lr[ACCEL]["lr_statistic"]) < lr[VANE]["threshold"]
    assert accel["lr_statistic"] == lr[ACCEL]["lr_statistic"] and accel["passes"]
    assert abs(accel["vuong_z"]) < 2.58
    assert len(accel["derivative_changes"]) == 14 and "Cyr" not in accel["derivative_changes"]
    assert result.alternatives == {VANE: [ACCEL]}


def test_declaring_the_vane_resolves_the_group_and_is_reported_against_what_was_found():
    # 0.6 m above, declared in feet; the accelerometer is not declared
    ac = declared_airplane(f'vane_x = {{value = {AHEAD}, sd = 0.1, unit = "m"}}\n'
                           f'vane_z = {{value = {ABOVE / 0.3048!r}, sd = 0.1, unit = "ft"}}\n')
    result = diagnose(LateralModel(ac, "III", fixed=()), vane_data(), LoopSettings())
    doc = json.loads(json.dumps(result.to_json(), allow_nan=False))
    assert doc["before"]["model"] == f"III + {VANE}"
    (accel,) = [c for c in doc["candidates"] if c["effect"] == ACCEL]
    assert not accel["identifiable"] and "absorbed" in accel["note"]
    assert result.added == () and result.verdict_note is None
    assert VANE in doc["not_offered"]
    declared = {d["name"]: d for d in doc["declared"]}
    assert set(declared) == {"vane_x", "vane_z"}
    assert declared["vane_z"]["value"] == pytest.approx(ABOVE)
    assert declared["vane_z"]["sd"] == pytest.approx(0.03048)
    for d in declared.values():
        assert d["effect"] == VANE and not d["fixed"]
        assert abs(d["found"] - d["value"]) <= 3 * d["bound"], d
        assert d["difference_in_sd"] == pytest.approx(
            (d["found"] - d["value"]) / np.hypot(d["bound"], d["sd"]))


def test_a_declared_exact_value_is_held_and_an_undeclared_coordinate_is_free():
    ac = declared_airplane('vane_x = {value = 13.0, sd = 0, unit = "m"}\n'
                           'delay_p = {value = 20, sd = 5, unit = "ms"}\n')
    model, declared = with_declared_sensors(LateralModel(ac, "III"))
    params = {p.name: p for p in model.parameter_set.parameters}
    assert params[f"{VANE}.x_m"].value == 13.0 and not params[f"{VANE}.x_m"].free
    assert params[f"{VANE}.z_m"].value == 0.0 and params[f"{VANE}.z_m"].free
    assert params["sensor_delay:p.tau_s"].value == pytest.approx(0.02)
    assert params["sensor_delay:p.tau_s"].free
    assert [(d["name"], d["sd"]) for d in declared] == [("vane_x", 0.0),
                                                        ("delay_p", pytest.approx(0.005))]
    plain, none = with_declared_sensors(LateralModel(AC, "III"))
    assert none == () and plain.param_names == LateralModel(AC, "III").param_names


@pytest.mark.parametrize("line,match", [
    ('vane_x = {value = 2.0, unit = "m"}', "sd"),
    ('vane_x = {value = 2.0, sd = -1, unit = "m"}', "sd"),
    ('vane_x = {value = 2.0, sd = 0.1, unit = "s"}', "length"),
    ('vane_y = {value = 2.0, sd = 0.1, unit = "m"}', "unknown key"),
])
def test_bad_sensor_declarations_are_refused(line, match):
    with pytest.raises(AircraftError, match=match):
        declared_airplane(line + "\n")
