"""The README's Table 1 excerpt against the published numbers and a recomputation.

README.md shows four derivatives of Table 1 (Lambda = 30 deg, 0 % noise): the true value,
our case I, II and III estimates, and the paper's case II and III estimates. The true and
the paper's columns must be the published ones (bayeslat.paper.published); ours are
recomputed here exactly as the table1 study does at 0 % noise (the case I maneuver
simulated in the time domain, then each case fitted) and must round to the printed
four decimals.
"""

import re
from pathlib import Path

import pytest

from bayeslat.paper import experiments as paper
from bayeslat.paper.published import TABLE1_CASE2, TABLE1_CASE3, TABLE1_TRUE

README = Path(__file__).resolve().parents[1] / "README.md"
COLUMNS = ("parameter", "true", "ours I", "ours II", "paper II", "ours III", "paper III")


def readme_table1():
    text = README.read_text()
    start = text.index("A part of Table 1")
    lines = text[start:].splitlines()
    header = next(i for i, l in enumerate(lines) if l.startswith("| parameter"))
    assert tuple(c.strip() for c in lines[header].strip("|").split("|")) == COLUMNS
    rows = {}
    for line in lines[header + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert all(re.fullmatch(r"[+-]?\d+\.\d{4}", c) for c in cells[1:]), line
        rows[cells[0]] = dict(zip(COLUMNS[1:], map(float, cells[1:])))
    return rows


@pytest.fixture(scope="module")
def table():
    rows = readme_table1()
    assert set(rows) == {"Clr", "Cnr", "Cnp", "Cnda"}
    return rows


def test_true_and_paper_columns_are_the_published_values(table):
    for name, row in table.items():
        assert row["true"] == pytest.approx(TABLE1_TRUE[name], abs=5e-5), name
        assert row["paper II"] == pytest.approx(TABLE1_CASE2[name][0], abs=5e-5), name
        assert row["paper III"] == pytest.approx(TABLE1_CASE3[name][0], abs=5e-5), name


def test_our_columns_are_what_the_study_computes(table):
    settings = paper.StudySettings()
    clean = paper.simulate_truth(settings)
    for case in ("I", "II", "III"):
        result = paper.estimate_case(clean, case, settings)
        assert result.converged, case
        for name, row in table.items():
            printed = row[f"ours {case}"]
            ours = result.value(name)
            # printed to four decimals: within half a unit of the last digit
            assert abs(ours - printed) <= 5e-5 + 1e-9, (case, name, ours, printed)
