"""The API on result objects, and posterior files of sensible size.

``bayeslat.estimate`` / ``Fit.sample`` / ``bayeslat.diagnose`` against the command line they
mirror (the same loading, the same numbers), their ``summary()`` and ``plot()``; the
posterior plots on InferenceData read back from a file; ``bayeslat sample`` storing the
per-frequency log-likelihood only with ``--pointwise`` (LOO needs it), thinning by the
autocorrelation time by default and removing its checkpoint unless ``--keep-checkpoint``.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

import bayeslat
from bayeslat.api import Diagnosis, Fit, Sample
from bayeslat.errors import DataError
from bayeslat.inference.arviz_io import load_netcdf, loo
from bayeslat.plots.posterior import corner_plot, trace_figure
from conftest import assert_posterior_matches_bound, run_cli

WALKERS, STEPS = 40, 600


@pytest.fixture(scope="module")
def maneuver(tmp_path_factory):
    path = tmp_path_factory.mktemp("api") / "m.csv"
    flight = bayeslat.simulate_flight("navion-sweep30", input="3211", case="III", noise=0.05,
                                      seed=1, duration=20.0)
    bayeslat.write_flight_data(flight, path)
    return path


@pytest.fixture(scope="module")
def fitted(maneuver):
    return bayeslat.estimate(maneuver, aircraft="navion-sweep30", process_noise="off")


@pytest.fixture(scope="module")
def draws(fitted):
    # DE moves: their autocorrelation time of tens of steps makes the automatic thinning
    # keep one step in several (the default moves' tau of ~3 steps keeps every step)
    return fitted.sample(walkers=WALKERS, steps=STEPS, seed=4, moves="de")


def test_estimate_is_the_command_lines(fitted, maneuver, tmp_path, capsys):
    assert isinstance(fitted, Fit) and isinstance(bayeslat.Fit, type)
    out = tmp_path / "fit.json"
    code, table, err = run_cli(capsys, "estimate", maneuver, "--aircraft", "navion-sweep30",
                               "--process-noise", "off", "-o", out)
    assert code in (0, 3), err
    doc = json.loads(out.read_text())
    # the command line also records how it read the data (for bayeslat report)
    assert doc.pop("estimation")["model"] == "III"
    assert doc == json.loads(json.dumps(fitted.to_json()))
    assert table.strip() == fitted.summary().strip()
    assert fitted.names == tuple(doc["free_parameters"])


def test_fit_plots_show_what_the_fit_holds(fitted):
    spectra = fitted.spectra()
    np.testing.assert_allclose(spectra.measured - spectra.model, spectra.residual)
    fig = fitted.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 5
    line = fig.axes[2].get_lines()[1]                   # r: the model's |Y|
    np.testing.assert_allclose(line.get_ydata(), np.abs(spectra.model[:, 2]))
    time = fitted.plot("time")
    histories = fitted.time_histories()
    assert len(time.axes) == 5 and histories.measured.shape == histories.model.shape
    # the model at the estimates reproduces the measured record up to the noise
    err = np.linalg.norm(histories.measured - histories.model, axis=0)
    assert np.all(err < 0.3 * np.linalg.norm(histories.measured, axis=0))
    with pytest.raises(bayeslat.BayeslatError, match="kind"):
        fitted.plot("bode")


def test_sample_gives_draws_with_idata_summary_and_corner(draws, fitted):
    assert isinstance(draws, Sample) and draws.fit is fitted
    post = draws.idata.posterior
    assert set(post.data_vars) == set(fitted.names)
    thin = post.attrs["thin"]
    assert thin == max(1, math.floor(float(np.min(post.attrs["autocorr_time"])) / 2)) > 1
    assert post.sizes["draw"] == (STEPS - STEPS // 5) // thin
    assert "thin_rule" in post.attrs and hasattr(draws.idata, "log_likelihood")
    assert "Cnr" in draws.summary()
    assert isinstance(draws.corner(names=["Clp", "Cnr"]), Figure)
    assert isinstance(draws.plot(names=["Clp"]), Figure)


def test_default_sampler_is_the_independence_proposal_from_api_and_command_line(
        fitted, maneuver, tmp_path, capsys):
    """Without moves or steps: the independence moves, 1000 steps, a fifth burnt, the same
    chain from Fit.sample and bayeslat sample; the draws reproduce the MLE and its bounds
    (the posterior of a 5 % noise record is near-Gaussian)."""
    api = fitted.sample(walkers=WALKERS, seed=4, pointwise=False)
    out = tmp_path / "default.nc"
    code, _, err = run_cli(capsys, "sample", maneuver, "--aircraft", "navion-sweep30",
                           "--process-noise", "off", "--walkers", WALKERS, "--seed", 4,
                           "-o", out)
    assert code == 0, err
    post = load_netcdf(out).posterior
    settings = api.result.settings
    assert post.attrs["moves"] == settings["moves"] == "independence"
    assert post.attrs["steps"] == settings["steps"] == 1000
    assert post.attrs["burn"] == settings["burn"] == 200
    for i, name in enumerate(api.names):
        np.testing.assert_array_equal(post[name].transpose("draw", "chain").values,
                                      api.result.chain[..., i])
    assert api.converged and api.result.acceptance_fraction.mean() > 0.45
    assert_posterior_matches_bound(fitted.result, api.result, fitted.likelihood.n_model)


def test_posterior_plots_take_inference_data_read_back(draws, tmp_path):
    path = draws.save(tmp_path / "POSTERIOR.nc")
    idata = load_netcdf(path)
    names = ["Cyb", "Clp", "Cnr"]
    a = corner_plot(idata, names=names)
    b = corner_plot(draws, names=names)
    assert len(a.axes) == len(b.axes) == 9
    # the same draws: the diagonal histograms agree
    np.testing.assert_allclose(a.axes[0].patches[0].get_path().vertices,
                               b.axes[0].patches[0].get_path().vertices)
    default = corner_plot(idata)                          # the model parameters only
    assert len(default.axes) == len(draws.fit.likelihood.model.param_names) ** 2
    assert len(trace_figure(idata, names=names).axes) == 6


def test_diagnose_is_the_command_lines(maneuver, tmp_path, capsys):
    diagnosis = bayeslat.diagnose(maneuver, aircraft="navion-sweep30", process_noise="off")
    assert isinstance(diagnosis, Diagnosis)
    out = tmp_path / "loop.json"
    code, _, err = run_cli(capsys, "diagnose", maneuver, "--aircraft", "navion-sweep30",
                           "--process-noise", "off", "-o", out)
    assert code in (0, 3), err
    doc = json.loads(out.read_text())
    assert doc["verdict"] == diagnosis.verdict == diagnosis.to_json()["verdict"]
    assert doc["after"] == json.loads(json.dumps(diagnosis.to_json()["after"]))
    text = diagnosis.summary()
    assert text.startswith(f"verdict: {diagnosis.verdict}") and "Cnr" in text
    assert len(diagnosis.plot().axes) == 5 and len(diagnosis.plot("time").axes) == 5


def test_the_api_is_lazy():
    code = ("import sys, bayeslat; bayeslat.estimate; bayeslat.Fit; "
            "print(sorted(m for m in ('emcee', 'arviz', 'matplotlib', 'corner') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    assert {"estimate", "diagnose", "Fit", "Sample", "Diagnosis"} <= set(bayeslat.__all__)


def _sample(capsys, maneuver, out, *extra):
    return run_cli(capsys, "sample", maneuver, "--aircraft", "navion-sweep30",
                   "--process-noise", "off", "--walkers", WALKERS, "--steps", STEPS,
                   "--seed", 4, "--moves", "de", "-o", out, *extra)      # de: thinned


def test_sample_files_pointwise_on_request_thinned_checkpoint_removed(maneuver, tmp_path,
                                                                     capsys):
    small, full = tmp_path / "small.nc", tmp_path / "full.nc"
    code, _, err = _sample(capsys, maneuver, small)
    assert code in (0, 3), err
    assert not small.with_suffix(".chain.h5").exists()
    code, _, err = _sample(capsys, maneuver, full, "--pointwise", "--keep-checkpoint")
    assert code in (0, 3), err
    assert full.with_suffix(".chain.h5").exists()

    a, b = load_netcdf(small), load_netcdf(full)
    assert not hasattr(a, "log_likelihood") and hasattr(b, "log_likelihood")
    with pytest.raises(DataError, match="--pointwise"):
        loo(a)
    result = loo(b)
    assert np.isfinite(result["elpd_loo"]) and result["pareto_k"].size == b.log_likelihood.sizes[
        "frequency"]
    # the same thinned draws either way
    for name in a.posterior.data_vars:
        np.testing.assert_array_equal(a.posterior[name].values, b.posterior[name].values)
    attrs = a.posterior.attrs
    n, walkers, draws = len(attrs["parameters"]), attrs["walkers"], a.posterior.sizes["draw"]
    assert attrs["thin"] > 1 and attrs["pointwise_log_likelihood"] == 0
    # sensible size: the draws, the log posterior and the observed spectra in float64,
    # plus at most 200 kB of netCDF structure and attributes
    m = b.log_likelihood.sizes["frequency"]
    payload = 8 * (walkers * draws * (n + 2) + m * 7 * 2 + m)
    assert small.stat().st_size < payload + 200_000
    assert full.stat().st_size < payload + 8 * walkers * draws * m + 200_000
    with xr.open_dataset(full, group="log_likelihood", engine="h5netcdf") as ds:
        assert ds["Z"].dtype == np.float64
