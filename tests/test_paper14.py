"""The tail downwash calibrated to Table 2, and the inverse study of Table 1's lags.

Calibration: against the paper's Table 2 arithmetic written out from the airplane file's
raw numbers. Inverse study: its objective at the physical scales against the misfit of
the Table 1 study's own estimates (another path to the data and the fits), its scales
against closed forms, and its --fast run.
"""

import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from bayeslat.aero.indicial import unsteady_forms
from bayeslat.aero.indicial_exact import (calibrate_downwash_gradient, downwash_gradient_datcom,
                                          steady_values, with_downwash)
from bayeslat.aircraft import load_aircraft
from bayeslat.cli import main
from bayeslat.errors import ModelError
from bayeslat.model.equivalent import equivalent_derivatives
from bayeslat.paper import inverse, published
from bayeslat.paper.studies import kit

AC = "navion-sweep30"


def _raw(name=AC):
    text = resources.files("bayeslat.aircraft").joinpath(f"{name}.toml").read_text()
    doc = tomllib.loads(text)
    return {k: v["value"] for section in ("wing", "htail", "vtail") for k, v in doc[section].items()}


def _table2_gradient():
    """(deps/dalpha)_l from Table 2: 0.2440 = 0.2590 - (z_v/b) 0.1209 - k9 a_t deps alpha_delta."""
    f = _raw()
    k9 = (f["S_t"] / f["S"]) * (f["ybar_t"] / f["b"])
    fin = (f["z_v"] / f["b"]) * published.TABLE2["Cyda"]["true"] * -1
    clda = published.TABLE1_TRUE["Clda"]
    return (clda - fin - published.TABLE2["Clda"]["true"]) / (k9 * f["a_t"] * f["alpha_delta"])


# ----------------------------------------------------------------------- calibration
def test_downwash_calibration_reproduces_table2():
    ac = load_aircraft(AC)
    assert "calibrated to the paper's Table 2" in ac.values["deps_dalpha_l"].source
    # the closed form from the paper's numbers and the file's geometry
    assert ac.deps_dalpha_l == pytest.approx(_table2_gradient(), abs=1e-4)
    assert calibrate_downwash_gradient(ac) == pytest.approx(ac.deps_dalpha_l, abs=1e-5)
    # the model built on the stored value gives Table 2's C''lda (offsets read off the model)
    assert equivalent_derivatives(ac)["Clda"] == pytest.approx(published.TABLE2["Clda"]["true"],
                                                               abs=5e-5)


def test_downwash_option_switches_the_value():
    ac = load_aircraft(AC)
    datcom, table2 = with_downwash(ac, "datcom"), with_downwash(ac, "table2")
    assert steady_values(datcom)["deps_dalpha"] == pytest.approx(downwash_gradient_datcom(ac))
    assert steady_values(table2)["deps_dalpha"] == pytest.approx(ac.deps_dalpha_l, abs=1e-5)
    # the model's C''lda moves by k9 a_t alpha_delta times the change of the gradient
    f = _raw()
    k9 = (f["S_t"] / f["S"]) * (f["ybar_t"] / f["b"])
    shift = k9 * f["a_t"] * f["alpha_delta"] * (downwash_gradient_datcom(ac) - ac.deps_dalpha_l)
    e_d, e_t = equivalent_derivatives(datcom), equivalent_derivatives(table2)
    assert e_t["Clda"] - e_d["Clda"] == pytest.approx(shift, rel=1e-6)
    assert e_t["Cyda"] == pytest.approx(e_d["Cyda"]) and e_t["Cnda"] == pytest.approx(e_d["Cnda"])
    assert unsteady_forms(datcom).downwash_aileron.ss == pytest.approx(downwash_gradient_datcom(ac))
    with pytest.raises(ModelError, match="downwash source"):
        with_downwash(ac, "nosuch")


# --------------------------------------------------------------------------- inverse
def test_lag_scales_act_as_their_closed_forms():
    forms = unsteady_forms(AC)
    assert inverse.lag_forms(forms) == forms
    delay = inverse.effective_delay(forms.sidewash_aileron)
    # the lag integral of ss (1 - I g(k t)) is I/k times that of g: time divides, lagging multiplies
    assert inverse.effective_delay(inverse.lag_forms(forms, time=2.0).sidewash_aileron) == \
        pytest.approx(delay / 2, rel=1e-6)
    assert inverse.effective_delay(inverse.lag_forms(forms, lagging=0.25).sidewash_aileron) == \
        pytest.approx(delay / 4, rel=1e-6)
    t = np.linspace(0.01, 3.0, 50)
    f1, g1 = forms.sidewash_beta, inverse.lag_forms(forms, beta_transient=3.0).sidewash_beta
    np.testing.assert_allclose(g1(t) - g1.ss, 3.0 * (f1(t) - f1.ss), rtol=1e-12, atol=1e-15)
    f3, g3 = forms.downwash_aileron, inverse.lag_forms(forms, time=4.0).downwash_aileron
    np.testing.assert_allclose(g3(t / 4), f3(t), rtol=1e-12)


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("inverse") / "table1_inverse"
    assert main(["study", "table1_inverse", "--fast", "-o", str(folder)]) == 0
    return folder


def _table1_misfit(s):
    """The misfit of the Table 1 study's own 0 % estimates (its cases II and III fits)."""
    total = 0.0
    for case, seed in (("II", published.TABLE1_CASE2), ("III", published.TABLE1_CASE3)):
        est = kit.case_fit(s, case, 0.0, kit.NOISE_SEED).estimates()
        total += sum(((est[n] - v) / b) ** 2 for n, (v, b) in seed.items())
    return total


def test_objective_at_physical_scales_is_the_table1_studys_misfit(fast_run):
    s = kit.settings(True)
    expected = _table1_misfit(s)
    assert inverse.objective(s, inverse.PHYSICAL) == pytest.approx(expected, rel=1e-6)
    doc = json.loads((fast_run / "result.json").read_text())
    assert doc["misfit_physical"] == pytest.approx(expected, rel=1e-6)


def test_fast_study_writes_its_result(fast_run):
    doc = json.loads((fast_run / "result.json").read_text())
    assert doc["status"] == "ok" and doc["fast"]
    assert set(doc["scales"]) == set(inverse.SCALE_NAMES)
    assert all(math.isfinite(v) for v in doc["scales"].values())
    assert 0 <= doc["misfit_fitted"] <= doc["misfit_physical"]
    assert doc["evaluations"] <= 10
    assert isinstance(doc["verdict"], str) and doc["verdict"]
    assert set(doc["table3_agreement"]) == {"physical", "fitted"}
    assert {t["key"] for t in doc["tables"]} >= {"scales", "fit", "table3_check"}
    assert (fast_run / "figures" / "misfit.png").is_file()


@pytest.mark.parametrize("target", [(2.5, 3.7, 0.6), (5.0, 2.2, 1.4)])
def test_fit_scales_finds_the_least_squares_minimum(target):
    """On residuals linear in (log time, beta_transient, lagging) the minimum is closed-form
    (with lagging above 1: the least squares with lagging held at its bound 1)."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(28, 3)) * [8.0, 3.0, 5.0]
    c = rng.normal(size=28) * 0.5                        # the part no scale explains
    x_star = np.array([math.log(target[0]), target[1], target[2]])
    pairs = [(case, n) for case in inverse.SEED for n in inverse.NAMES]

    def evaluate(scales):
        z = A @ (np.array([math.log(scales[0]), scales[1], scales[2]]) - x_star) + c
        out = {case: {} for case in inverse.SEED}
        for (case, n), zi in zip(pairs, z):
            value, bound = inverse.SEED[case][n]
            out[case][n] = value + bound * zi
        return out

    # closed form: x* + argmin |A dx + c|^2; if its lagging is above 1, the minimum over
    # (log time, beta) with lagging held at 1
    dx, *_ = np.linalg.lstsq(A, -c, rcond=None)
    if x_star[2] + dx[2] > 1.0:
        rhs = -(c + A[:, 2] * (1.0 - x_star[2]))
        sub, *_ = np.linalg.lstsq(A[:, :2], rhs, rcond=None)
        dx = np.array([sub[0], sub[1], 1.0 - x_star[2]])
    expected = (math.exp(x_star[0] + dx[0]), x_star[1] + dx[1], x_star[2] + dx[2])
    r = A @ dx + c
    grid = {"time": (1.0, 2.0, 4.0, 8.0), "beta_transient": (1.0, 3.0, 6.0)}
    found = inverse.fit_scales(None, grid, 40, evaluate=evaluate)
    assert found["scales"] == pytest.approx(expected, rel=1e-4, abs=1e-5)
    assert found["misfit"] == pytest.approx(float(r @ r), rel=1e-6)
    assert len(found["history"]) <= 40
    # the budget is a hard limit on the refinement; the grid is always evaluated in full
    assert len(inverse.fit_scales(None, grid, 14, evaluate=evaluate)["history"]) == 14
    assert len(inverse.fit_scales(None, grid, 5, evaluate=evaluate)["history"]) == 12
