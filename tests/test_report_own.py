"""bayeslat report: one self-contained HTML page of a fit or a posterior on one's own data."""

import json
import re

import numpy as np
import pytest
from matplotlib.image import imread

from conftest import run_cli
from bayeslat.aircraft import load_aircraft
from bayeslat.cli import main
from bayeslat.data.record import FlightData
from bayeslat.inference.arviz_io import load_netcdf
from bayeslat.model.lateral import LateralModel
from bayeslat.names import INPUT_NAMES, OUTPUT_NAMES
from bayeslat.plots.posterior import corner_plot
from bayeslat.report.numbers import fit_time_history, legible_subset
from bayeslat.sim.simulate import simulate

MANEUVER = ("--aircraft", "navion", "--model", "III", "--band", "0.1", "10")


@pytest.fixture(scope="module")
def maneuver(tmp_path_factory):
    folder = tmp_path_factory.mktemp("own")
    path = folder / "m.csv"
    code = run_cli_plain("simulate", "--aircraft", "navion", "--model", "III", "--input",
                         "3211", "--noise-fraction", "0.02", "--seed", "4", "--duration", "16",
                         "-o", path)
    assert code == 0
    return folder, path


def run_cli_plain(*argv):
    return main([str(a) for a in argv])


def _images(page: str):
    return re.findall(r"<img\s[^>]*src='([^']*)'", page)


def _table_rows(page: str, title: str) -> list[list[str]]:
    table = page.split(f"<h3>{title}</h3>", 1)[1].split("</table>", 1)[0]
    body = table.split("<tbody>", 1)[1]
    return [re.findall(r"<td[^>]*>(.*?)</td>", row) for row in body.split("</tr>") if "<td" in row]


def test_fit_report_is_one_self_contained_page_with_the_fit_json_values(maneuver, capsys):
    folder, data = maneuver
    fit = folder / "fit.json"
    code, out, err = run_cli(capsys, "estimate", data, *MANEUVER, "--process-noise", "off",
                             "-o", fit)
    assert code == 0, err
    doc = json.loads(fit.read_text())
    assert doc["estimation"]["data"] == str(data.resolve())
    out_dir = folder / "report_fit"
    code, _, err = run_cli(capsys, "report", fit, "-o", out_dir)
    assert code == 0, err
    page = (out_dir / "index.html").read_text()
    images = _images(page)
    assert len(images) == 3
    assert all(src.startswith("data:image/png;base64,") for src in images)
    assert len(re.findall(r"src=", page)) == len(images)          # nothing else loaded
    assert "href='http" not in page and "<link" not in page
    for key in ("time_histories", "spectra", "correlation"):
        assert imread(out_dir / f"{key}.png").shape[0] > 300
    rows = _table_rows(page, "Parameter table")
    free = [r for r in rows if r[-1] != "fixed"]
    assert [r[0] for r in free] == doc["free_parameters"]
    for name, value, bound, *_ in free:
        entry = doc["parameters"][name]
        assert float(value) == pytest.approx(entry["value"], rel=1e-4)
        assert float(bound) == pytest.approx(entry["bound"], rel=1e-3)
    # refusals: an existing folder, a missing or foreign file (one line, exit 2)
    code, _, err = run_cli(capsys, "report", fit, "-o", out_dir)
    assert code == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    assert run_cli(capsys, "report", fit, "-o", out_dir, "--force")[0] == 0
    for bad in (folder / "none.json", data):
        code, _, err = run_cli(capsys, "report", bad, "-o", folder / "bad")
        assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (folder / "bad").exists()


def test_time_history_fit_recovers_the_initial_state_and_biases_on_noise_free_data():
    aircraft = load_aircraft("navion")
    t = np.arange(0, 15, 0.02)
    u = np.zeros((t.size, 2))
    u[(t >= 1) & (t < 2), 0], u[(t >= 2) & (t < 3), 0] = 0.03, -0.03
    u[(t >= 5) & (t < 6), 1], u[(t >= 6) & (t < 7), 1] = 0.02, -0.02
    x0 = np.array([0.02, -0.05, 0.03, 0.1])
    bias = np.array([0.004, -0.002, 0.001, 0.01, 0.003])
    y = simulate(aircraft, t, u, case="III", x0=x0) + bias
    columns = {"t": t, **dict(zip(OUTPUT_NAMES, y.T)), **dict(zip(INPUT_NAMES, u.T))}
    flight = FlightData.from_columns(columns)
    fit = fit_time_history(LateralModel(aircraft, "III"), flight)
    np.testing.assert_allclose(fit.x0, x0, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.bias, bias, rtol=1e-6, atol=1e-9)
    assert np.all(fit.rms < 1e-8 * np.std(y, axis=0))


def test_legible_subset_picks_the_least_informed():
    rng = np.random.default_rng(0)
    names = [f"a{i}" for i in range(10)]
    relative_sd = np.array([0.01, 0.5, 0.02, 0.4, 0.03, 0.3, 0.04, 0.2, 0.05, 0.1])
    draws = 1.0 + relative_sd * rng.standard_normal((20000, 10))
    assert legible_subset(names, draws, k=3) == ["a1", "a3", "a5"]
    assert legible_subset(names[:5], draws[:, :5]) == names[:5]


def test_posterior_report_makes_corner_and_trace_of_at_most_eight(maneuver, capsys):
    folder, data = maneuver
    post = folder / "post.nc"
    code, _, err = run_cli(capsys, "sample", data, *MANEUVER, "--process-noise", "off",
                           "--steps", "40", "--walkers", "40", "--seed", "1", "-o", post)
    assert code in (0, 3), err
    idata = load_netcdf(post)
    n_model = int(idata.posterior.attrs["n_model"])
    assert n_model > 8
    assert len(corner_plot(idata).axes) == n_model ** 2     # InferenceData accepted
    for flag, shown in (((), 8), (("--all-parameters",), n_model)):
        out_dir = folder / f"report_post{len(flag)}"
        code, _, err = run_cli(capsys, "report", post, *flag, "-o", out_dir)
        assert code == 0, err
        page = (out_dir / "index.html").read_text()
        assert all(s.startswith("data:image/png;base64,") for s in _images(page))
        assert len(_images(page)) == 4                     # corner, trace, time, spectra
        # the trace figure is 1.6 in per parameter at 100 dpi
        assert imread(out_dir / "trace.png").shape[0] == round(160 * shown)
        assert imread(out_dir / "corner.png").shape[0] == round(100 * (1.6 * shown + 0.6))


def test_posterior_report_shows_the_prior_against_the_posterior(maneuver, capsys):
    folder, data = maneuver
    post = folder / "post_prior.nc"
    code, _, err = run_cli(capsys, "sample", data, *MANEUVER, "--process-noise", "off",
                           "--prior", "Cnr=-0.2,0.05", "--steps", "40", "--walkers", "40",
                           "--seed", "1", "-o", post)
    assert code in (0, 3), err
    idata = load_netcdf(post)
    cnr = np.asarray(idata.posterior["Cnr"]).ravel()
    out_dir = folder / "report_prior"
    code, _, err = run_cli(capsys, "report", post, "-o", out_dir)
    assert code == 0, err
    page = (out_dir / "index.html").read_text()
    assert "Prior against posterior" in page
    table = page[page.index("Prior against posterior"):]
    start = table.index(">Cnr</td>")
    row = table[start:table.index("</tr>", start)]
    assert "-2.0000e-01" in row and "5.000e-02" in row
    # the posterior columns are the draws' own mean and sd
    assert f"{np.mean(cnr):+.4e}" in row and f"{np.std(cnr, ddof=1):.3e}" in row


def test_loop_report_noise_level_is_the_loops_coloured_noise_model(tmp_path, capsys):
    """With turbulence in the loop's noise model, the spectra of the loop report carry
    sqrt(R_i + T Phi(omega) |g_i(omega)|^2), formed here from the model's own disturbance
    transfer and LOOP.json's fitted spectrum (not the white level of the residuals)."""
    from bayeslat.report.numbers import loop_spectra
    from bayeslat.report.source import loop_likelihoods, noise_state_of, read_source

    data = tmp_path / "turbulent.csv"
    assert run_cli_plain("simulate", "--aircraft", "navion", "--model", "III", "--input",
                         "3211", "--noise-fraction", "0.02", "--seed", "2", "--duration",
                         "30", "--turbulence", "beta_gust:0.004:160", "-o", data) == 0
    loop = tmp_path / "loop.json"
    code, _, _ = run_cli(capsys, "diagnose", data, *MANEUVER, "-o", loop)
    assert code in (0, 3)
    doc = json.loads(loop.read_text())
    assert doc["noise_model"]["decision"] == "on"
    source = read_source(loop)
    for spectra, (key, L) in zip(loop_spectra(source), loop_likelihoods(source).items()):
        fitted = doc["noise_model"][key]
        R = np.array([fitted["measurement_noise"][o] for o in OUTPUT_NAMES])
        gust = fitted["disturbances"]["beta_gust"]
        omega, T = L.data.omega, L.data.duration
        phi = gust["sigma2"] * 2 * gust["tau_s"] / (1 + (omega * gust["tau_s"]) ** 2)
        theta = np.array([doc[key]["parameters"][n]["value"] for n in L.names])
        th, dx = L._split(theta)
        g = L.model.response_and_disturbances(th, omega, L.data.U, dx, ("beta_gust",),
                                              duration=T)[3].reshape(omega.size, 5)
        expected = np.sqrt(R + T * phi[:, None] * np.abs(g) ** 2)
        np.testing.assert_allclose(spectra.noise_level, expected, rtol=1e-9)
        assert spectra.noise_level[:, 0].max() > 2 * spectra.noise_level[:, 0].min()
        # POSTERIOR.nc keeps the noise model as JSON text: the same state from it
        text = json.dumps({"decision": "on", **fitted})
        state, again = noise_state_of({"decision": "on", **fitted}), noise_state_of(text)
        assert state.channels == again.channels == ("beta_gust",)
        np.testing.assert_array_equal(state.R, again.R)
