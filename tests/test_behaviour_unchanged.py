"""Behaviour equality: the Twin Otter and Table 1 fits as stored in tests/reference/fits.json.

The stored values were computed by an earlier version of the package
(tests/reference/make_reference_fits.py). A change that moves them on purpose regenerates
the file in the same commit and says why.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).parent / "reference"
sys.path.insert(0, str(REFERENCE))
from reference_problems import problems  # noqa: E402

STORED = json.loads((REFERENCE / "fits.json").read_text())
PROBLEMS = problems()


def _problem(name):
    if name not in PROBLEMS:
        pytest.skip(f"{name}: its data are not available here")
    return STORED[name], PROBLEMS[name]


@pytest.mark.parametrize("name", sorted(STORED))
def test_loglike_and_gradient_at_stored_parameters(name):
    ref, (L, _) = _problem(name)
    assert list(L.names) == ref["names"]
    theta = np.array(ref["theta"])
    S = np.array(ref["S_real"]) + 1j * np.array(ref["S_imag"])
    ll = float(L.per_frequency_loglike(theta, S).sum())
    assert ll == pytest.approx(ref["log_likelihood"], rel=1e-10)
    v, J = L.residuals_and_jacobian(theta)
    grad = 2 * np.real(np.einsum("kip,ij,kj->p", J.conj(), np.linalg.inv(S), v))
    stored = np.array(ref["gradient"])
    # the gradient vanishes at the optimum: compare on the scale of its terms
    scale = np.abs(2 * np.real(np.einsum("kip,ij,kj->kp", J.conj(), np.linalg.inv(S), v))).sum(0)
    np.testing.assert_array_less(np.abs(grad - stored), 1e-10 * scale + 1e-300)


@pytest.mark.parametrize("name", sorted(STORED))
def test_refit_reaches_stored_estimates(name):
    ref, (_, run_fit) = _problem(name)
    result = run_fit()
    crb = np.array([np.nan if c is None else c for c in ref["crb"]])
    theta = np.array(ref["theta"])
    finite = np.isfinite(crb)
    assert np.all(np.abs(result.values - theta)[finite] <= 1e-4 * crb[finite])
    np.testing.assert_allclose(result.crb[finite], crb[finite], rtol=1e-6)
