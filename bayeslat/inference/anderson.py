"""Anderson acceleration of a linearly convergent fixed-point iteration x -> G(x).

Type II with a history of depth m: from the last iterates x_i and their images G(x_i),
with residuals f_i = G(x_i) - x_i (weighted, so that the components are comparable),

    x+ = G(x_k) - dG gamma,   gamma = argmin || f_k - dF gamma ||,

dF and dG the differences of successive f and G. On a linear map with depth at least the
dimension it terminates like GMRES; on the linearly convergent iterations of the fits
here (Fisher scoring with the expected information, the output-error fit's alternation
of theta and the noise covariance) it takes a fraction of their steps to the same fixed
point. The callers safeguard it: an extrapolated point that does worse than the plain
step by their measure is refused and the history restarts.
"""

from __future__ import annotations

import numpy as np

#: iterates the extrapolation uses (beyond the current one)
ANDERSON_DEPTH = 5


class Anderson:
    """Anderson acceleration of a fixed-point iteration x -> G(x) (module docstring)."""

    def __init__(self, depth: int = ANDERSON_DEPTH):
        self.depth = depth
        self._x: list[np.ndarray] = []
        self._g: list[np.ndarray] = []

    def reset(self) -> None:
        self._x.clear()
        self._g.clear()

    def extrapolate(self, x: np.ndarray, gx: np.ndarray, weight: np.ndarray
                    ) -> np.ndarray | None:
        """Record the pair (x, G(x)) and return the extrapolated next iterate (None while
        the history holds a single pair); ``weight`` scales the residuals G(x) - x."""
        self._x.append(np.array(x, float))
        self._g.append(np.array(gx, float))
        if len(self._x) > self.depth + 1:
            del self._x[0], self._g[0]
        if len(self._x) < 2:
            return None
        X, G = np.array(self._x), np.array(self._g)
        R = (G - X) * weight
        gamma = np.linalg.lstsq(np.diff(R, axis=0).T, R[-1], rcond=None)[0]
        return G[-1] - np.diff(G, axis=0).T @ gamma
