"""The command line as people expect it: --version, defaults in --help, one name per
concept (old spellings still accepted), the parameter table of ``estimate``, exit status 3
when the output was written but the fit or the chain did not converge, one line of advice
for a short chain, and refusals (exit 2) that say what to do."""

import argparse
import dataclasses
import json
import math
import sys
import tomllib
from importlib import resources
from importlib.metadata import version
from pathlib import Path

import arviz as az
import emcee
import numpy as np
import pytest

import bayeslat
from conftest import run_cli
from bayeslat.cli_parser import build_parser
from bayeslat.data.csv import read_csv
from bayeslat.data.io import write_flight_data
from bayeslat.inference import estimate as estimate_module
from bayeslat.inference.summary import HIGH_CORRELATION
from bayeslat.sim.simulate import simulate_flight

ROOT = Path(__file__).resolve().parents[1]


def _sub_parsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.choices and "simulate" in a.choices)
    return parser, sub.choices


# --- version and help ------------------------------------------------------------------

def test_version_is_the_package_version(capsys):
    code, out, _ = run_cli(capsys, "--version")
    assert code == 0
    assert out.strip() == f"bayeslat {version('bayeslat')}"
    assert version("bayeslat") == bayeslat.__version__
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "bayeslat.__version__"}


def test_every_option_shows_its_default_and_every_help_the_exit_statuses():
    parser, commands = _sub_parsers()
    for name, sub in [("bayeslat", parser)] + list(commands.items()):
        formatter = sub._get_formatter()
        for action in sub._actions:
            if (not action.option_strings or action.help == argparse.SUPPRESS
                    or action.required or action.nargs == 0):
                continue                      # positionals, hidden aliases, -o, flags
            text = formatter._get_help_string(action)
            assert "default" in text, (name, action.option_strings, text)
        help_text = " ".join(sub.format_help().split())
        assert "3 the output was written but the fit or the chain did not converge" in help_text


def test_list_and_bench_have_help_texts(capsys):
    for command in ("list", "bench"):
        code, out, _ = run_cli(capsys, command, "--help")
        assert code == 0
        description = out.split("\n\n")[1]
        assert len(description.split()) > 10, out
    code, out, _ = run_cli(capsys, "list", "--help")
    assert "what to list" in out


def test_simulate_help_names_model_and_noise_fraction_only(capsys):
    code, out, _ = run_cli(capsys, "simulate", "--help")
    assert code == 0
    assert "--model" in out and "--noise-fraction" in out
    assert "--case" not in out
    assert "--noise " not in out and "--noise\n" not in out


def test_old_spellings_of_simulate_still_work(tmp_path, capsys):
    new, old = tmp_path / "new.csv", tmp_path / "old.csv"
    code, _, err = run_cli(capsys, "simulate", "--aircraft", "navion", "--model", "II",
                           "--noise-fraction", "0.05", "--seed", "4", "--duration", "10",
                           "-o", new)
    assert code == 0, err
    code, _, err = run_cli(capsys, "simulate", "--aircraft", "navion", "--case", "II",
                           "--noise", "0.05", "--seed", "4", "--duration", "10", "-o", old)
    assert code == 0, err
    a, b = read_csv(new), read_csv(old)
    assert a.metadata["case"] == b.metadata["case"] == "II"
    assert a.metadata["noise"] == b.metadata["noise"] == 0.05
    np.testing.assert_array_equal(a.outputs, b.outputs)
    # and the noise really is the fraction asked for (not 0): the two noise-free
    # outputs differ from these
    clean = simulate_flight("navion", case="II", duration=10.0)
    assert not np.allclose(a.outputs, clean.outputs)


def test_bad_arguments_exit_2(tmp_path, capsys):
    code, _, err = run_cli(capsys, "simulate", "--model", "IV", "-o", tmp_path / "x.csv")
    assert code == 2 and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(capsys, "simulate", "--noise-fraction", "1.5", "-o",
                           tmp_path / "x.csv")
    assert code == 2 and "fraction" in err
    assert not (tmp_path / "x.csv").exists()


# --- the parameter table ----------------------------------------------------------------

@pytest.fixture(scope="module")
def rudder_quiet(tmp_path_factory):
    """A 3211 on the aileron only: the rudder derivatives get no information."""
    path = tmp_path_factory.mktemp("quiet") / "no_rudder.csv"
    data = simulate_flight("navion", input="3211", case="III", noise=0.05, seed=1,
                           amplitude_dr=0.0)
    write_flight_data(data, path)
    return path


@pytest.fixture()
def captured_fit(monkeypatch):
    """Keep the FitResult the CLI makes (``estimate`` wrapped); ``converged`` optionally
    forced False."""
    box = {"force_unconverged": False}
    real = estimate_module.estimate

    def wrapped(*args, **kwargs):
        result = real(*args, **kwargs)
        if box["force_unconverged"]:
            result = dataclasses.replace(result, converged=False)
        box["result"] = result
        return result

    monkeypatch.setattr(estimate_module, "estimate", wrapped)
    return box


def _parse_table(text: str) -> tuple[dict, str]:
    lines = text.rstrip("\n").splitlines()
    assert lines[0].split() == ["parameter", "value", "bound", "bound", "%", "crb", "flags"]
    rows = {}
    for line in lines[1:-1]:
        cells = line.split(None, 5)
        flags = cells[5] if len(cells) > 5 else ""
        number = (lambda c: None if c == "-" else float(c))
        rows[cells[0]] = {"value": float(cells[1]), "bound": number(cells[2]),
                          "percent": number(cells[3]), "crb": number(cells[4]),
                          "flags": [f for f in flags.split("; ") if f]}
    return rows, lines[-1]


def test_estimate_prints_the_table_of_fit_json(rudder_quiet, tmp_path, capsys, captured_fit):
    out = tmp_path / "fit.json"
    code, stdout, err = run_cli(capsys, "estimate", rudder_quiet, "--aircraft", "navion",
                                "--model", "III", "-o", out)
    assert code == 0, err
    assert stdout == captured_fit["result"].summary() + "\n"     # one text, two ways
    fit = json.loads(out.read_text())
    rows, last = _parse_table(stdout)
    assert fit["bound_method"] in last
    free = fit["free_parameters"]
    fixed = [n for n, p in fit["parameters"].items() if p["fixed"]]
    assert list(rows) == free + fixed
    corr_names = fit["correlation"]["parameters"]
    corr = np.array([[np.nan if c is None else c for c in row]
                     for row in fit["correlation"]["matrix"]])
    no_information = 0
    for name in free:
        p, row = fit["parameters"][name], rows[name]
        assert row["value"] == pytest.approx(p["value"], rel=6e-5, abs=1e-300)
        if p["bound"] is None:
            no_information += 1
            assert math.isnan(row["bound"]) and math.isnan(row["crb"])
            assert "no information" in row["flags"]
        else:
            assert row["bound"] == pytest.approx(p["bound"], rel=6e-4)
            assert row["crb"] == pytest.approx(p["crb"], rel=6e-4)
            assert row["percent"] == pytest.approx(100 * p["bound"] / abs(p["value"]),
                                                   rel=1e-3, abs=0.051)
            assert "no information" not in row["flags"]
        if name in corr_names:
            i = corr_names.index(name)
            expected = {corr_names[j]: corr[i, j] for j in range(len(corr_names))
                        if j != i and abs(corr[i, j]) > HIGH_CORRELATION}
            printed = {f.split()[1]: float(f.split()[0].removeprefix("r="))
                       for f in row["flags"] if f.startswith("r=")}
            printed_model = {k: v for k, v in printed.items() if k in corr_names}
            assert set(printed_model) == set(expected), name
            for partner, r in printed_model.items():
                assert r == pytest.approx(expected[partner], abs=6e-4)
    for name in fixed:
        assert rows[name]["flags"] == ["fixed"] and rows[name]["bound"] is None
    # the rudder never moved: its three moment and force derivatives have no bound
    assert no_information == 3
    assert {n for n in free if "no information" in rows[n]["flags"]} == {"Cydr", "Cldr", "Cndr"}
    assert any(f.startswith("r=") for r in rows.values() for f in r["flags"])


def test_table_flags_an_estimate_on_its_box(rudder_quiet, tmp_path, capsys, captured_fit):
    assert run_cli(capsys, "estimate", rudder_quiet, "--aircraft", "navion", "--model",
                   "III", "-o", tmp_path / "fit.json")[0] == 0
    result = captured_fit["result"]
    lo, hi = (np.array(a, float) for a in result.limits)
    i = result.names.index("Clp")
    values = result.values.copy()
    values[i] = lo[i]                                    # pressed onto its lower limit
    j = result.names.index("Cnr")
    values[j] = hi[j]
    rows, _ = _parse_table(dataclasses.replace(result, values=values,
                                               fixed={"Cyp": 0.0}).summary())
    assert "at lower limit" in rows["Clp"]["flags"] and rows["Clp"]["value"] == lo[i]
    assert "at upper limit" in rows["Cnr"]["flags"] and rows["Cnr"]["value"] == hi[j]
    assert not any("limit" in f for n, r in rows.items() if n not in ("Clp", "Cnr")
                   for f in r["flags"])
    assert rows["Cyp"]["flags"] == ["fixed"]


# --- exit status 3 ----------------------------------------------------------------------

def test_estimate_not_converged_writes_and_exits_3(rudder_quiet, tmp_path, capsys,
                                                    captured_fit):
    captured_fit["force_unconverged"] = True
    out = tmp_path / "fit.json"
    code, stdout, err = run_cli(capsys, "estimate", rudder_quiet, "--aircraft", "navion",
                                "-o", out)
    assert code == 3, err
    assert json.loads(out.read_text())["converged"] is False
    assert "NOT converged" in err and stdout.startswith("parameter")


def test_diagnose_with_an_unconverged_fit_exits_3(tmp_path, capsys, monkeypatch):
    from bayeslat.loop import loop

    data = tmp_path / "d.csv"
    assert run_cli(capsys, "simulate", "--aircraft", "navion", "--model", "III", "--input",
                   "3211", "--noise-fraction", "0.05", "--seed", "2", "-o", data)[0] == 0
    real = loop.diagnose

    def unconverged_after(*args, **kwargs):
        res = real(*args, **kwargs)
        after = dataclasses.replace(res.after, result=dataclasses.replace(
            res.after.result, converged=False))
        return dataclasses.replace(res, after=after)

    monkeypatch.setattr(loop, "diagnose", unconverged_after)
    out = tmp_path / "loop.json"
    code, _, err = run_cli(capsys, "diagnose", data, "--aircraft", "navion", "--model",
                           "III", "-o", out)
    assert code == 3, err
    assert json.loads(out.read_text())["after"]["converged"] is False
    monkeypatch.setattr(loop, "diagnose", real)
    code, _, err = run_cli(capsys, "diagnose", data, "--aircraft", "navion", "--model",
                           "III", "-o", tmp_path / "loop2.json")
    assert code == 0, err


def test_short_chain_gives_one_line_of_advice_and_exit_3(tmp_path, capsys):
    data = tmp_path / "s.csv"
    assert run_cli(capsys, "simulate", "--aircraft", "navion", "--model", "III", "--input",
                   "3211", "--noise-fraction", "0.05", "--seed", "1", "--duration", "15",
                   "-o", data)[0] == 0
    out = tmp_path / "post.nc"
    steps = 200
    # DE moves (tau of tens of steps): 160 kept steps are too few, where the default
    # moves' tau of ~3 steps would make them enough
    code, _, err = run_cli(capsys, "sample", data, "--aircraft", "navion", "--model", "III",
                           "--steps", steps, "--thin", 1, "--moves", "de",
                           "-o", out)   # the whole chain kept
    assert code == 3, err
    assert out.exists()
    advice = [line for line in err.splitlines() if "rerun with --steps >=" in line]
    assert len(advice) == 1, err
    # no per-parameter lines left: each parameter's name appears in no other warning
    idata = az.from_netcdf(out)
    assert idata.posterior.attrs["moves"] == "de"
    names = list(idata.posterior.data_vars)
    for line in err.splitlines():
        if line.startswith("warning:") and line not in advice:
            assert not any(line.startswith(f"warning: {n}:") for n in names), line
    # the advice from the stored chain, recomputed with emcee and arviz directly:
    # 50 autocorrelation times of the slowest parameter, and bulk ESS grown to 400
    chain = np.stack([idata.posterior[n].transpose("draw", "chain").values for n in names],
                     axis=-1)
    kept = chain.shape[0]
    assert kept == steps - steps // 5
    tau = emcee.autocorr.integrated_time(chain, tol=0)
    ess = np.array([float(az.ess(idata, var_names=[n], method="bulk")[n]) for n in names])
    needed = max(math.ceil(50 * tau.max()),
                 math.ceil(kept * 400 / ess.min()) if ess.min() < 400 else 0)
    advised = int(advice[0].rsplit(" ", 1)[1])
    # the fewest steps whose default burn-in (a fifth of them) leaves that many kept
    assert advised - advised // 5 >= needed > (advised - 1) - (advised - 1) // 5
    assert advised > steps


def test_progress_bar_by_default_only_on_a_terminal(monkeypatch):
    from bayeslat import cli

    class Terminal:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

    args = build_parser().parse_args(["sample", "d.csv", "-o", "p.nc"])
    assert args.progress is None
    for tty in (True, False):
        monkeypatch.setattr(sys, "stderr", Terminal(tty))
        assert cli._progress(args.progress) is tty
    for flag, wanted in (("--progress", True), ("--no-progress", False)):
        args = build_parser().parse_args(["sample", "d.csv", flag, "-o", "p.nc"])
        assert cli._progress(args.progress) is wanted


# --- refusals ---------------------------------------------------------------------------

def test_study_notebooks_without_its_extra_exits_2_with_the_install_command(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "nbclient", None)      # as if not installed
    folder = tmp_path / "nb"
    code, _, err = run_cli(capsys, "study", "notebooks", "-o", folder)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "nbclient" in lines[0]
    assert "pip install 'bayeslat[notebooks]'" in lines[0]
    assert not folder.exists()


def _navion_toml() -> str:
    return (resources.files("bayeslat.aircraft") / "navion.toml").read_text(encoding="utf-8")


def test_simulate_refuses_an_airplane_file_without_derivatives(tmp_path, capsys):
    doc = tomllib.loads(_navion_toml())
    assert "derivatives" in doc
    kept, skipping = [], False
    for line in _navion_toml().splitlines():
        if line.startswith("["):
            skipping = line.strip() == "[derivatives]"
        if not skipping:
            kept.append(line)
    plane = tmp_path / "no_derivatives.toml"
    plane.write_text("\n".join(kept) + "\n")
    assert "derivatives" not in tomllib.loads(plane.read_text())
    out = tmp_path / "x.csv"
    code, _, err = run_cli(capsys, "simulate", "--aircraft", plane, "-o", out)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(plane) in lines[0] and "[derivatives]" in lines[0]
    assert not out.exists()
    whole = tmp_path / "navion_copy.toml"
    whole.write_text(_navion_toml())
    code, _, err = run_cli(capsys, "simulate", "--aircraft", whole, "--duration", "10",
                           "-o", out)
    assert code == 0, err


def test_a_simulated_file_names_its_airplane_file_so_estimate_finds_it(tmp_path, capsys):
    """simulate --aircraft PATH writes the airplane file's path relative to the data
    file's folder (not its name, which no built-in airplane has), so estimate of the
    written file needs no --aircraft."""
    (tmp_path / "planes").mkdir()
    (tmp_path / "data").mkdir()
    plane = tmp_path / "planes" / "mine.toml"
    plane.write_text(_navion_toml().replace('name = "navion"', 'name = "my-own-plane"'))
    data = tmp_path / "data" / "m.csv"
    code, _, err = run_cli(capsys, "simulate", "--aircraft", plane, "--duration", "10",
                           "--noise-fraction", "0.02", "-o", data)
    assert code == 0, err
    assert "# aircraft: ../planes/mine.toml" in data.read_text()
    out = tmp_path / "fit.json"
    code, _, err = run_cli(capsys, "estimate", data, "--model", "III", "-o", out)
    assert code == 0, err
    assert json.loads(out.read_text())["aircraft"] == "my-own-plane"
