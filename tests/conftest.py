"""Helpers shared by several test modules.

BLAS runs at one thread in the test session and in the processes it starts (unless the
environment already sets the thread variables), as on the command line
(:func:`bayeslat.cli.single_threaded_blas`): OpenBLAS reads the variables when it loads,
so they are set here, before numpy is imported.
"""

from bayeslat.cli import main, single_threaded_blas

single_threaded_blas()

import numpy as np  # noqa: E402  (after the thread variables)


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
