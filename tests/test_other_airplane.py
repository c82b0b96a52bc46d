"""The whole chain on an airplane the package does not ship: a made-up business jet
(case III data, 180 m/s), with a Dryden sideslip gust in the data. Its file is written
here; the loop is given only the data file, which names it."""

import json

import numpy as np
import pytest
from conftest import run_cli

JET = """
[meta]
name = "testjet"
description = "a made-up business jet in cruise (derivatives typical of the class)"

[flight]
U = {value = 180.0, unit = "m/s", source = "test"}
qbar = {value = 9500.0, unit = "Pa", source = "test"}

[mass]
mass = {value = 9000.0, unit = "kg", source = "test"}
Ix = {value = 45000.0, unit = "kg*m^2", source = "test"}
Iz = {value = 110000.0, unit = "kg*m^2", source = "test"}
Ixz = {value = 3000.0, unit = "kg*m^2", source = "test"}

[wing]
S = {value = 30.0, unit = "m^2", source = "test"}
b = {value = 16.0, unit = "m", source = "test"}
cbar = {value = 2.1, unit = "m", source = "test"}

[derivatives]
""" + "\n".join(f'{n} = {{value = {v}, source = "test"}}' for n, v in (
    ("Cyb", -0.75), ("Cyp", 0.0), ("Cyr", 0.35), ("Cydr", 0.15), ("Cyda", 0.0),
    ("Clb", -0.10), ("Clp", -0.45), ("Clr", 0.12), ("Cldr", 0.012), ("Clda", 0.09),
    ("Cnb", 0.13), ("Cnp", -0.03), ("Cnr", -0.20), ("Cndr", -0.075), ("Cnda", -0.004))) + "\n"


@pytest.fixture(scope="module")
def maneuver(tmp_path_factory):
    folder = tmp_path_factory.mktemp("jet")
    (folder / "jet.toml").write_text(JET)
    path = folder / "clean.csv"
    from bayeslat.cli import main

    assert main(["simulate", "--aircraft", str(folder / "jet.toml"), "--input", "3211",
                 "--model", "III", "--noise-fraction", "0.03", "--seed", "2", "--duration",
                 "40", "--turbulence", "beta_gust:0.002:300", "-o", str(path)]) == 0
    return folder, path


def _late_p(path, late, samples: int):
    """The file with its p column recorded ``samples`` samples late."""
    lines = path.read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    columns = lines[first].split(",")
    rows = np.array([[float(x) for x in line.split(",")] for line in lines[first + 1:]])
    j = columns.index("p")
    rows[samples:, j] = rows[:-samples, j].copy()
    late.write_text("\n".join(lines[:first + 1] + [",".join(f"{x:.12g}" for x in row)
                                                    for row in rows]) + "\n")


def test_loop_on_an_unshipped_airplane_adds_nothing_to_clean_data(maneuver, capsys):
    folder, path = maneuver
    out = folder / "clean_loop.json"
    code, _, err = run_cli(capsys, "diagnose", path, "--model", "III", "-o", out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["added"] == [] and doc["noise_model"]["decision"] == "on"


def test_loop_on_an_unshipped_airplane_finds_a_late_rate_gyro(maneuver, capsys):
    folder, path = maneuver
    late = folder / "late_p.csv"
    _late_p(path, late, 3)                                   # 3 samples of 0.02 s
    out = folder / "late_loop.json"
    code, _, err = run_cli(capsys, "diagnose", late, "--model", "III", "-o", out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert [a["effect"] for a in doc["added"]] == ["sensor_delay:p"]
    found = doc["added"][0]["parameters"]
    assert abs(found["tau_s"] - 0.06) <= 3 * found["crb"]
