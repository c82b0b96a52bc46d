"""Start-up of ``bayeslat estimate``: no plotting, sampling or netCDF stack on CSV or .mat input,
and none of the modules whose import the estimate's path was rid of.

Each run is a fresh interpreter that runs the command line and then lists the modules it
imported (sys.modules at exit).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from bayeslat.data.record import median
from bayeslat.datasets.twin_otter import data_folder

HEAVY = ("matplotlib", "arviz", "emcee", "xarray", "h5py", "dask")
#: modules replaced on the estimate's path: scipy.io by bayeslat.data.matfile, numpy.ma (which
#: np.median imports) by bayeslat.data.record.median, secrets by os.urandom
REPLACED = ("scipy.io", "numpy.ma", "secrets")
#: imported only to read an airplane file, which a SIDPAC fdata record does not need
MAT_ONLY = ("tomllib",)
_PROBE = (
    "import runpy, sys, json\n"
    "sys.argv = ['bayeslat'] + sys.argv[1:]\n"
    "try:\n"
    "    runpy.run_module('bayeslat.cli', run_name='__main__')\n"
    "except SystemExit as exit:\n"
    "    code = exit.code\n"
    "print(json.dumps({'code': code, 'modules': sorted(sys.modules)}))\n"
)


def _imported(args) -> tuple[int, set[str]]:
    """Exit code and the modules imported: every dotted name and every top-level package."""
    proc = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True,
                          text=True, timeout=600)
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    modules = set(report["modules"])
    return report["code"], modules | {name.split(".")[0] for name in modules}


def test_estimate_on_csv_imports_no_heavy_stack(tmp_path):
    csv = tmp_path / "run.csv"
    code, _ = _imported(["simulate", "--aircraft", "navion-sweep30", "--model", "III",
                         "--duration", "20", "--seed", "1", "-o", str(csv)])
    assert code in (0, None)
    code, modules = _imported(["estimate", str(csv), "--model", "III",
                               "-o", str(tmp_path / "fit.json")])
    assert code in (0, 3, None)
    assert (tmp_path / "fit.json").is_file()
    assert not modules & set(HEAVY + REPLACED), sorted(modules & set(HEAVY + REPLACED))


def test_estimate_on_twin_otter_mat_imports_no_heavy_stack(tmp_path):
    mat = data_folder() / "totter_f1_017_data.mat"
    if not mat.is_file():
        pytest.skip(f"{mat} not available")
    code, modules = _imported(["estimate", str(mat), "--model", "III",
                               "-o", str(tmp_path / "fit.json")])
    assert code in (0, 3, None)
    assert (tmp_path / "fit.json").is_file()
    unwanted = set(HEAVY + REPLACED + MAT_ONLY)
    assert not modules & unwanted, sorted(modules & unwanted)


def test_median_without_numpy_ma_is_numpys():
    """np.median (the reference) on odd and even lengths, ties, and values of mixed scale."""
    rng = np.random.default_rng(11)
    for n in range(1, 41):
        for _ in range(20):
            values = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6)
            if rng.random() < 0.3:
                values = np.round(values, 1)
            assert median(values) == np.median(values), values
