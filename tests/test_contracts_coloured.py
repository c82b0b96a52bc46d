"""Coloured-residual bounds (``fit(coloured=True)``, ``bayeslat estimate --coloured``).

The honest yardstick is the Monte Carlo scatter of the estimates. White output noise on
a zoom grid three times finer than 2 pi / T gives Fourier values correlated across
neighbouring frequencies (residuals coloured along the grid): the white Cramer-Rao
bounds are then optimistic by about sqrt(3), and the Morelli-Klein correction, which
sums the residual autocorrelation over neighbouring frequencies, must come closer to
the scatter. On the natural grid of the same record the residuals are white and both
bounds agree with the scatter.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from bayeslat.cli import main
from bayeslat.data.csv import write_csv
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, simulate_flight

AIRCRAFT = "navion-sweep30"
T = 20.0
BAND = (0.3, 6.0)
SEEDS = 20


@pytest.fixture(scope="module")
def clean():
    return simulate_flight(AIRCRAFT, input="3211", case="III", duration=T, dt=0.02)


def monte_carlo(clean, step):
    model = LateralModel(AIRCRAFT, "III")
    estimates, white, coloured = [], [], []
    for seed in range(SEEDS):
        data = replace(clean, outputs=add_noise(clean.outputs, 0.05, seed))
        L = Likelihood(model, FrequencyData.from_flight(data, BAND, step=step))
        r = fit(L, L.theta0, coloured=True)
        assert r.converged
        n = L.n_model
        estimates.append(r.values[:n])
        white.append(r.crb[:n])
        coloured.append(r.crb_coloured[:n])
    sd = np.std(estimates, axis=0, ddof=1)
    return sd / np.mean(white, axis=0), sd / np.mean(coloured, axis=0)


def test_coloured_bounds_follow_the_scatter_on_a_zoom_grid(clean):
    white, coloured = monte_carlo(clean, step=2 * math.pi / T / 3)
    # the data really are coloured: the white bounds miss the scatter by ~sqrt(3)
    assert 1.45 < np.mean(white) < 2.2, white
    # the coloured bounds come much closer (mean |log(sd / bound)| over the parameters)
    assert np.mean(np.abs(np.log(coloured))) < 0.5 * np.mean(np.abs(np.log(white))), (
        white, coloured)
    # 20 seeds: each sample sd scatters by ~16 %, their mean over 14 parameters by ~5 %;
    # the correction, estimated from the same 55 residuals, is ~7 % short on average
    assert abs(np.mean(coloured) - 1) < 0.2, coloured


def test_on_the_natural_grid_coloured_and_white_bounds_agree(clean):
    model = LateralModel(AIRCRAFT, "III")
    data = replace(clean, outputs=add_noise(clean.outputs, 0.05, 0))
    L = Likelihood(model, FrequencyData.from_flight(data, BAND))
    r = fit(L, L.theta0, coloured=True)
    n = L.n_model
    ratio = r.crb_coloured[:n] / r.crb[:n]
    assert np.all((ratio > 0.6) & (ratio < 1.4)), ratio
    # without the option there are no coloured bounds
    assert fit(L, r.values).crb_coloured is None


def test_cli_estimate_coloured_writes_the_coloured_bounds(tmp_path, capsys, clean):
    data = replace(clean, outputs=add_noise(clean.outputs, 0.05, 3))
    path = write_csv(data, tmp_path / "m.csv")
    step = 2 * math.pi / T / 3
    args = ["estimate", str(path), "--aircraft", AIRCRAFT, "--model", "III",
            "--band", str(BAND[0]), str(BAND[1]), "--step", repr(step)]
    assert main(args + ["--coloured", "-o", str(tmp_path / "c.json")]) == 0, capsys.readouterr()
    assert main(args + ["-o", str(tmp_path / "w.json")]) == 0, capsys.readouterr()
    with_option = json.loads((tmp_path / "c.json").read_text())["parameters"]
    without = json.loads((tmp_path / "w.json").read_text())["parameters"]
    # the same fit in process, from the data as the file gives them back
    L = Likelihood(LateralModel(AIRCRAFT, "III"),
                   FrequencyData.from_flight(data, BAND, step=step))
    r = fit(L, equation_error_start(L), coloured=True)
    free = [n for n in with_option if not with_option[n]["fixed"]]
    assert free == list(r.names)
    for i, name in enumerate(r.names):
        assert with_option[name]["crb_coloured"] == pytest.approx(r.crb_coloured[i], rel=1e-6)
        assert with_option[name]["crb"] == pytest.approx(without[name]["crb"], rel=1e-12)
        assert "crb_coloured" not in without[name]
    # on this zoom grid the coloured bounds are the larger ones (see the Monte Carlo above)
    n = L.n_model
    assert np.mean(r.crb_coloured[:n] / r.crb[:n]) > 1.3
