"""Helpers shared by several test modules.

BLAS runs at one thread in the test session and in the processes it starts (unless the
environment already sets the thread variables). The package's linear algebra is on small
matrices, where a second OpenBLAS thread costs more in synchronisation than it gains, and
when the cores are busy a BLAS call waits for its descheduled partner thread: a diagnosis
loop then runs many times slower than at one thread. OpenBLAS reads the variables when it
loads, so they are set here, before numpy is imported.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402  (after the thread variables)

from bayeslat.cli import main  # noqa: E402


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
