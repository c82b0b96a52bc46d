"""The loop on turbulent data: the null model carries the residual colour.

Data: the paper's maneuver on navion-sweep30 from the time-domain simulator, a first-order
Dryden lateral gust (0.003 rad rms, 533 ft) in the aerodynamic sideslip and the vane, 2 %
white noise, model III. Without a missing effect the loop must accept nothing (its
false-alarm rate held under coloured residuals, not only white ones); a sideslip vane
12 ft ahead of the c.g. must be found with its position within 3 bounds; a structural
mode outside the catalogue must still end "unexplained". ``pytest -m slow -s`` prints the
100-seed false-alarm count.
"""

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.record import FlightData
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, foh_discretise, simulate_flight
from bayeslat.sim.turbulence import Turbulence

AC = "navion-sweep30"
GUST = (Turbulence("beta_gust", 0.003, L=533 * 0.3048),)
VANE_X = 12 * 0.3048


def turbulent_record(seed: int, vane_x: float = 0.0, mode_in_p: float | None = None,
                     **input_kw) -> FlightData:
    """The turbulent maneuver; ``vane_x`` m: the vane that far ahead (beta + x r / U);
    ``mode_in_p`` rad/s: a lightly damped (zeta 0.03) mode of that frequency in the
    roll-rate gyro, p + 2 zeta wn s/(s^2 + 2 zeta wn s + wn^2) p."""
    d = simulate_flight(AC, case="III", noise=0.0, seed=seed, turbulence=GUST,
                        turbulence_seed=seed, **input_kw)
    z = d.outputs.copy()
    z[:, 0] += vane_x * z[:, 2] / load_aircraft(AC).U
    if mode_in_p is not None:
        wn, zeta = mode_in_p, 0.03
        A = np.array([[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]])
        phi, g0, g1 = foh_discretise(A, np.array([[0.0], [1.0]]), d.dt)
        q = np.zeros((d.t.size, 2))
        p = z[:, 1].copy()
        for n in range(1, d.t.size):
            q[n] = phi @ q[n - 1] + g0[:, 0] * p[n - 1] + g1[:, 0] * p[n]
        z[:, 1] += 2 * zeta * wn * q[:, 1]
    return FlightData(t=d.t, outputs=add_noise(z, 0.02, seed), inputs=d.inputs,
                      metadata=d.metadata, source=f"turbulent seed {seed}")


def _loop(record, band=(0.1, 10.0), **settings):
    return diagnose(LateralModel(AC, "III"), FrequencyData.from_flight(record, band),
                    LoopSettings(**settings))


def _false_alarms(seeds):
    return [(s, r.added) for s in seeds if (r := _loop(turbulent_record(s))).added]


def test_turbulence_without_a_missing_effect_accepts_nothing():
    # CI size: at most 1 of 14 seeds. At the loop's 1 % per step that fails with
    # probability 0.008; a loop fooled into a 20 % (30 %) false-alarm rate passes with
    # probability 0.20 (0.05), as often as "at most 2 of 20" lets it (0.21, 0.04)
    alarms = _false_alarms(range(100, 114))
    assert len(alarms) <= 1, alarms


@pytest.mark.slow
def test_turbulence_without_a_missing_effect_accepts_nothing_full():
    alarms = _false_alarms(range(200, 300))
    print(f"false alarms under turbulence: {len(alarms)} of 100 seeds {alarms}")
    assert len(alarms) <= 5, alarms


def test_the_white_noise_loop_is_what_turbulence_fools():
    # the same record with turbulence left out of the noise model: the white-noise null
    # sees structure everywhere, which is why the loop carries the noise model
    record = turbulent_record(100)
    white = _loop(record, process_noise="off")
    coloured = _loop(record)
    assert white.analysis_before.structured
    assert coloured.noise_model["decision"] == "on"
    assert "beta_gust" in coloured.noise_model["before"]["disturbances"]
    assert not coloured.analysis_before.structured
    doc = coloured.to_json()
    assert doc["noise_model"]["decision"] == "on"
    assert all("gust" not in a["effect"] for a in doc["added"])


@pytest.mark.parametrize("seed", [0, 1])
def test_a_vane_ahead_of_the_cg_is_found_under_turbulence(seed):
    result = _loop(turbulent_record(seed, vane_x=VANE_X))
    assert "vane_position:beta" in result.added, result.history
    x, bound = result.effect_estimate("vane_position:beta")["x_m"]
    assert abs(x - VANE_X) <= 3 * bound, (x, bound)


def test_a_structural_mode_stays_unexplained_under_turbulence():
    wn = 13.5
    record = turbulent_record(3, mode_in_p=wn, input="multisine", band=(0.4, 20.0))
    result = _loop(record, band=(0.1, 20.0))
    assert result.added == (), result.history
    assert result.verdict == "unexplained structure remains"
    assert "p" in {u["output"] for u in result.unexplained}
