"""The command line: exit codes, one-line errors, no clobbering (docs/formats.md)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import run_cli
from bayeslat.data.csv import read_csv


run = run_cli


def test_simulate_writes_valid_data_and_refuses_to_clobber(tmp_path, capsys):
    path = tmp_path / "m.csv"
    code, _, err = run(capsys, "simulate", "--aircraft", "navion", "--input", "3211",
                       "--case", "III", "--noise", "0.05", "--seed", "3", "-o", path)
    assert code == 0, err
    data = read_csv(path)
    assert data.t.size == 1501 and data.metadata["seed"] == 3
    before = path.read_bytes()
    code, _, err = run(capsys, "simulate", "--aircraft", "navion", "--case", "III", "-o", path)
    assert code == 2 and "exists" in err and "--force" in err
    assert len(err.strip().splitlines()) == 1
    assert path.read_bytes() == before
    code, _, _ = run(capsys, "simulate", "--aircraft", "navion", "--case", "III",
                     "--input", "doublet", "-o", path, "--force")
    assert code == 0 and path.read_bytes() != before


def _good_csv(tmp_path, capsys):
    path = tmp_path / "good.csv"
    assert run(capsys, "simulate", "--aircraft", "navion", "--case", "III",
               "--duration", "10", "-o", path)[0] == 0
    return path


def _corrupt(path, kind):
    lines = path.read_text().splitlines()
    header_at = next(i for i, l in enumerate(lines) if not l.startswith("#"))
    header = lines[header_at].split(",")
    rows = [l.split(",") for l in lines[header_at + 1:]]
    col = header.index("beta")
    if kind == "missing column":
        header = [h for h in header if h != "p"]
        rows = [[v for h, v in zip(lines[header_at].split(","), r) if h != "p"] for r in rows]
    elif kind == "NaN":
        rows[5][col] = "nan"
    elif kind == "non-monotonic time":
        rows[7][0], rows[8][0] = rows[8][0], rows[7][0]
    elif kind == "degrees":
        rows = [r[:col] + [str(float(r[col]) * 57.3 + 5.0)] + r[col + 1:] for r in rows]
    elif kind == "empty":
        path.write_text("")
        return
    path.write_text("\n".join(lines[:header_at] + [",".join(header)] + [",".join(r) for r in rows]) + "\n")


@pytest.mark.parametrize("kind, words", [
    ("missing column", ["'p'"]), ("NaN", ["'beta'", "row"]), ("non-monotonic time", ["'t'"]),
    ("degrees", ["'beta'", "degrees"]), ("empty", ["empty"])])
def test_bad_files_exit_2_with_one_line(tmp_path, capsys, kind, words):
    path = _good_csv(tmp_path, capsys)
    _corrupt(path, kind)
    out = tmp_path / "fit.json"
    code, _, err = run(capsys, "estimate", path, "--aircraft", "navion", "--model", "III",
                       "-o", out)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path.name) in lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    assert not out.exists()


def test_usage_errors_exit_2_without_traceback(capsys):
    code, _, err = run(capsys, "simulate", "--noise", "5", "-o", "x.csv")
    assert code == 2 and "fraction" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "simulate", "--aircraft", "no-such-plane", "--case", "III",
                       "-o", "/tmp/never-written.csv")
    assert code == 2 and "no-such-plane" in err


def test_list_and_help_from_a_real_process():
    out = subprocess.run([sys.executable, "-m", "bayeslat.cli", "list", "aircraft"],
                         capture_output=True, text=True, check=True).stdout
    assert "navion-sweep30" in out and "navion " in out
    out = subprocess.run([sys.executable, "-m", "bayeslat.cli", "list", "inputs"],
                         capture_output=True, text=True, check=True).stdout
    for form in ("paper", "doublet", "3211", "multisine"):
        assert form in out
    proc = subprocess.run([sys.executable, "-m", "bayeslat.cli", "simulate", "--help"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "--noise" in proc.stdout


def test_estimate_recovers_simulated_truth(tmp_path, capsys):
    path = tmp_path / "clean.csv"
    assert run(capsys, "simulate", "--aircraft", "navion", "--case", "III", "--input", "3211",
               "--dt", "0.01", "-o", path)[0] == 0
    out = tmp_path / "fit.json"
    code, _, err = run(capsys, "estimate", path, "--aircraft", "navion", "--model", "III",
                       "--band", "0.2", "10", "-o", out)
    assert code == 0, err
    fit = json.loads(out.read_text())
    assert fit["converged"] and fit["model"] == "III"
    from bayeslat.aircraft import load_aircraft
    truth = load_aircraft("navion").derivatives
    for name in ("Clp", "Cnr", "Cnb", "Clda", "Cndr"):
        assert fit["parameters"][name]["value"] == pytest.approx(truth[name], rel=2e-3), name


def test_diagnose_writes_loop_json_and_figure(tmp_path, capsys):
    data = tmp_path / "d.csv"
    assert run(capsys, "simulate", "--aircraft", "navion", "--case", "III", "--input", "3211",
               "--noise", "0.05", "--seed", "2", "-o", data)[0] == 0
    out, fig = tmp_path / "loop.json", tmp_path / "loop.png"
    code, _, err = run(capsys, "diagnose", data, "--aircraft", "navion", "--model", "III",
                       "-o", out, "--figure", fig)
    assert code == 0, err
    doc = json.loads(out.read_text())
    for key in ("before", "candidates", "added", "after", "verdict", "unexplained"):
        assert key in doc
    # no effect in these data: nothing may be accepted
    assert doc["added"] == [] and doc["verdict"] == "no significant residual structure"
    assert fig.stat().st_size > 1000
    assert run(capsys, "diagnose", data, "--aircraft", "navion", "-o", out)[0] == 2
