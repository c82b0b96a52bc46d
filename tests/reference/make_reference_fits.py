"""Write tests/reference/fits.json: the fits the behaviour-equality test checks against.

Run once before a change that should not move any number, and again (committing the new
file, with the reason in the commit message) only when a change moves them on purpose:

    python tests/reference/make_reference_fits.py

Stored per fit: the likelihood's parameter names, the estimate, its Cramer-Rao bounds,
the noise covariance S, and at the estimate with S fixed the log-likelihood and its
gradient 2 Re sum_k J_k^H S^-1 v_k.
"""

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from reference_problems import problems  # noqa: E402


def main() -> None:
    out = {}
    for name, (likelihood, run_fit) in problems().items():
        result = run_fit()
        theta = np.asarray(result.values, float)
        S = np.asarray(result.noise_covariance)
        v, J = likelihood.residuals_and_jacobian(theta)
        Sinv = np.linalg.inv(S)
        grad = 2 * np.real(np.einsum("kip,ij,kj->p", J.conj(), Sinv, v))
        ll = float(likelihood.per_frequency_loglike(theta, S).sum())
        out[name] = {
            "names": list(result.names), "theta": theta.tolist(),
            "crb": [float(x) if math.isfinite(x) else None for x in result.crb],
            "S_real": np.real(S).tolist(), "S_imag": np.imag(S).tolist(),
            "log_likelihood": ll, "gradient": grad.tolist(),
        }
        print(name, "ll", ll, "n", len(theta))
    (HERE / "fits.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
