"""Helpers shared by several test modules.

BLAS runs at one thread in the test session and in the processes it starts (unless the
environment already sets the thread variables), as on the command line
(:func:`bayeslat.cli.single_threaded_blas`): OpenBLAS reads the variables when it loads,
so they are set here, before numpy is imported.

The whole default run (``python -m pytest`` with no paths, no ``-n``) goes to one
pytest-xdist worker per CPU this process may use, at most four, when pytest-xdist is
installed (the test extra installs it), each test file on one worker (``--dist
loadfile``), so that module fixtures are computed once. A run of named files, ``-n 0`` or
``-p no:xdist`` runs in this process as before.
"""

import os

from bayeslat.cli import main, single_threaded_blas

single_threaded_blas()

import numpy as np  # noqa: E402  (after the thread variables)
import pytest  # noqa: E402

#: xdist workers of the whole default run at most: each one collects the whole suite
#: again and holds numpy, scipy, matplotlib and arviz in memory
MAX_WORKERS = 4


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """The whole default run on xdist workers (module docstring); before xdist's own hook,
    which turns ``numprocesses`` into its workers. Never in a worker (xdist calls this
    hook there too, with ``numprocesses`` reset: it would start workers of its own), nor
    in any process a worker starts (they inherit ``PYTEST_XDIST_WORKER``)."""
    if hasattr(config, "workerinput") or "PYTEST_XDIST_WORKER" in os.environ:
        return
    if not (config.pluginmanager.hasplugin("xdist")
            and config.args_source == pytest.Config.ArgsSource.TESTPATHS
            and config.option.numprocesses is None and config.option.dist == "no"
            and not config.option.tx and not config.option.collectonly
            and not config.option.usepdb):
        return
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = min(MAX_WORKERS, cpus or 1)
    if workers >= 2:
        config.option.numprocesses = workers
        config.option.dist = "loadfile"


def run_cli(capsys, *argv):
    """Run ``bayeslat ARGV...`` in-process: (exit code, stdout, stderr)."""
    code = main(list(map(str, argv)))
    out, err = capsys.readouterr()
    return code, out, err


def assert_posterior_matches_bound(fit_result, posterior_result, n_model):
    """|mean - MLE| <= 0.2 bound and sd/bound in [0.8, 1.25] for the model parameters."""
    bound = fit_result.bounds[:n_model]
    shift = (posterior_result.mean[:n_model] - fit_result.values[:n_model]) / bound
    ratio = posterior_result.sd[:n_model] / bound
    assert np.all(np.abs(shift) <= 0.2), shift
    assert np.all((ratio >= 0.8) & (ratio <= 1.25)), ratio
