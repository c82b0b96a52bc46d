"""The studies and their reports: every study in --fast mode, the paper report.

One ``bayeslat study paper --fast`` run (all studies, CI smoke size, about a minute on two
cores) is shared by the checks below: each study's tables and figures exist, tables hold
finite numbers, index.html references only files that exist and states the agreement for
every result of the paper.
"""

import base64
import json
import math
import os
import shutil
import subprocess
import sys
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import pytest

from bayeslat.paper import runner as studies
from bayeslat.cli import main
from bayeslat.errors import BayeslatError, OutputExistsError

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ("Fig. 2", "Fig. 3", "Fig. 4", "Fig. 6", "Table 1", "Table 2", "Table 3", "Fig. 7")
PAPER_STUDIES = [n for n in studies.STUDIES if n not in ("paper", "notebooks")]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report") / "paper"
    assert main(["study", "paper", "--fast", "-o", str(folder)]) == 0
    return folder


class _References(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if (tag, key) in (("img", "src"), ("a", "href"), ("link", "href"),
                              ("script", "src")) and value and not value.startswith("#"):
                self.refs.append(value)


def _numbers(table):
    return [v for row in table["rows"] for v in row
            if isinstance(v, (int, float)) and not isinstance(v, bool)]


@pytest.mark.parametrize("name", PAPER_STUDIES)
def test_every_study_writes_its_tables_and_figures(report, name):
    folder = report / name
    doc = json.loads((folder / "result.json").read_text())
    assert doc["name"] == name
    assert doc["status"] in ("ok", "not available"), doc.get("error")
    if doc["status"] == "not available":
        assert doc["reason"]
        return
    assert doc["tables"] or doc["figures"]
    for table in doc["tables"]:
        assert (folder / table["csv"]).is_file(), table["csv"]
        numbers = _numbers(table)
        assert numbers, f"{name}/{table['key']}: no numbers"
        assert all(math.isfinite(x) for x in numbers), f"{name}/{table['key']}"
        assert all(len(row) == len(table["columns"]) for row in table["rows"])
    for fig in doc["figures"]:
        path = folder / fig["path"]
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", fig["path"]
    assert doc["wall_time_s"] > 0


def test_fast_report_chains_converge(report):
    """The fast chains are long enough: no posterior finding reads 'not established'."""
    summary = json.loads((report / "summary.json").read_text())
    converged = [row[table["columns"].index("converged")] for doc in summary["studies"]
                 for table in doc["tables"] if table["key"] == "convergence"
                 for row in table["rows"]]
    assert len(converged) == 9                   # posteriors: cases I-III; input_forms: x 2
    assert all(c is True for c in converged)
    unsettled = [(doc["name"], f["finding"]) for doc in summary["studies"]
                 for f in doc["findings"] if f.get("established") is False]
    assert not unsettled


def test_paper_plan_runs_every_study_once():
    planned = [name for unit in studies._PAPER_PLAN for name in unit]
    assert sorted(planned) == sorted(PAPER_STUDIES)


def test_paper_report_references_only_files_that_exist(report):
    text = (report / "index.html").read_text(encoding="utf-8")
    parser = _References()
    parser.feed(text)
    assert parser.refs, "the report references no files"
    images = [r for r in parser.refs if r.startswith("data:image/png;base64,")]
    assert len(images) >= 15, "the figures are not inline"
    for ref in images:
        assert base64.b64decode(ref.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for ref in set(parser.refs) - set(images):
        assert "://" not in ref, f"not self-contained: {ref}"
        assert (report / ref).is_file(), ref
    assert (report / "report.md").is_file()
    for ref in [line.split("](")[1].split(")")[0] for line in
                (report / "report.md").read_text().splitlines() if "](" in line]:
        assert (report / ref).is_file(), ref


def test_paper_report_states_agreement_for_every_paper_result(report):
    summary = json.loads((report / "summary.json").read_text())
    stated = {row["result"]: row["verdict"] for row in summary["agreement"]}
    for result in RESULTS:
        assert stated.get(result) in ("agrees", "partly agrees", "differs"), result
    assert summary["run"]["wall_time_s"] > 0 and summary["run"]["fast"]
    assert all(s.get("status") != "failed" for s in summary["studies"])
    text = (report / "index.html").read_text(encoding="utf-8")
    for needle in ("Agreement with the paper", "Wall time", "Versions", "numpy"):
        assert needle in text


def test_refuses_to_overwrite_without_force(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    with pytest.raises(OutputExistsError):
        studies.run_study("responses", folder, fast=True)
    assert main(["study", "responses", "--fast", "-o", str(folder)]) == 2
    assert (folder / "keep.txt").read_text() == "mine"
    studies.run_study("responses", folder, fast=True, force=True)
    assert not (folder / "keep.txt").exists() and (folder / "index.html").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporaries


def test_interrupted_run_leaves_no_folder(tmp_path):
    def writer(tmp):
        (tmp / "half.txt").write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        studies.write_folder(tmp_path / "report", writer)
    assert list(tmp_path.iterdir()) == []


def test_unknown_study(tmp_path):
    with pytest.raises(BayeslatError, match="unknown study"):
        studies.run_study("nosuch", tmp_path / "x")
    with pytest.raises(BayeslatError, match="unknown study"):
        studies.study_module("nosuch")
    assert not (tmp_path / "x").exists()


def test_every_study_is_a_package_module_with_a_script():
    for name in studies.STUDIES:
        if name == "paper":
            continue
        assert callable(studies.study_module(name).run), name
        assert (ROOT / "studies" / f"{name}.py").is_file(), name


def test_package_data_covers_every_file_besides_the_modules():
    """A non-editable install ships the .py files and the package-data globs only: every
    other file in the package (aircraft, Twin Otter data) must match a glob."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert config["packages"]["find"] == {"include": ["bayeslat*"]}   # notebooks/ included
    shipped = {path for package, patterns in config["package-data"].items()
               for pattern in patterns
               for path in (ROOT / package.replace(".", "/")).glob(pattern)}
    needed = [p for p in (ROOT / "bayeslat").rglob("*")
              if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".py", ".pyc")]
    assert len(needed) >= 6
    assert [p for p in needed if p not in shipped] == []


def test_a_study_runs_from_the_package_alone(tmp_path):
    """The package copied away from the checkout, run from an unrelated folder: the study,
    the Twin Otter data and the notebooks are found inside the package."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "bayeslat", site / "bayeslat",
                    ignore=shutil.ignore_patterns("__pycache__"))
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "BAYESLAT_DATA"}
    env.update(PYTHONPATH=str(site), MPLBACKEND="Agg")
    code = ("import sys\n"
            "from importlib.resources import files\n"
            "from bayeslat.cli import main\n"
            "from bayeslat.datasets.twin_otter import data_folder\n"
            "print(data_folder())\n"
            "print(files('bayeslat.paper') / 'notebooks')\n"
            "sys.exit(main(['study', 'responses', '--fast', '-o', 'r']))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    data, notebooks = (Path(line) for line in out.stdout.splitlines()[:2])
    assert data.is_relative_to(site) and (data / "reference.json").is_file()
    assert notebooks.is_relative_to(site)
    assert sorted(p.name for p in notebooks.glob("*.py")) == [
        "closing_the_loop.py", "reproducing_the_paper.py", "your_own_flight_data.py"]
    assert (work / "r" / "index.html").is_file()


def test_study_script_runs_from_the_command_line(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "studies" / "responses.py"), "-o",
                          str(tmp_path / "r"), "--fast"], capture_output=True, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg"}, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "Fig. 6:" in out.stdout
    assert (tmp_path / "r" / "index.html").is_file()


def test_list_studies_names_every_study(capsys):
    assert main(["list", "studies"]) == 0
    listed = capsys.readouterr().out
    for name in studies.STUDIES:
        assert name in listed


def test_notebooks_skip_cleanly_without_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "nbclient", None)      # import nbclient -> ImportError
    folder = studies.run_study("notebooks", tmp_path / "nb", fast=True)
    doc = json.loads((folder / "summary.json").read_text())["studies"][0]
    assert doc["status"] == "not available" and "notebooks extra" in doc["reason"]
    assert (folder / "index.html").is_file()


@pytest.mark.slow
def test_notebooks_execute_to_html(tmp_path):
    pytest.importorskip("nbclient")
    pytest.importorskip("jupytext")
    folder = studies.run_study("notebooks", tmp_path / "nb", fast=True)
    doc = json.loads((folder / "summary.json").read_text())["studies"][0]
    assert doc["status"] == "ok", doc.get("error")
    assert len(doc["links"]) == 3
    for link in doc["links"]:
        assert (folder / link["path"]).stat().st_size > 10000


def test_interrupted_paper_run_resumes_from_what_finished(tmp_path, monkeypatch):
    """Ctrl-C in the second study: no report; --resume reruns only what did not finish."""
    monkeypatch.setattr(studies, "_PAPER_PLAN", (("responses", "tail_weight"),))
    monkeypatch.setattr(studies, "STUDIES", {k: v for k, v in studies.STUDIES.items()
                                             if k in ("paper", "responses", "tail_weight")})
    ran, interrupt = [], [True]
    real = studies._run_one

    def run_one(name, folder, fast):
        ran.append(name)
        if name == "tail_weight" and interrupt:
            interrupt.pop()
            raise KeyboardInterrupt
        return real(name, folder, fast)

    monkeypatch.setattr(studies, "_run_one", run_one)
    out = tmp_path / "paper"
    with pytest.raises(KeyboardInterrupt):
        studies.run_study("paper", out, fast=True)
    assert not out.exists()                                   # no half report
    assert (studies.partial_folder(out) / "responses" / "result.json").is_file()
    studies.run_study("paper", out, fast=True, resume=True)
    assert ran == ["responses", "tail_weight", "tail_weight"]  # responses reused
    assert (out / "index.html").is_file() and not studies.partial_folder(out).exists()
    # without --resume a stale partial run is discarded: everything runs again
    ran.clear()
    studies.partial_folder(out).mkdir()
    studies.run_study("paper", out, fast=True, force=True)
    assert ran == ["responses", "tail_weight"]
