"""Fisher scoring of the process-noise likelihoods, with safeguarded Anderson acceleration.

Fisher scoring steps with the expected information F instead of the Hessian. Where the
two differ (model error in measured data, a time constant on a flat ridge) it converges
only linearly: on measured data the gain per iteration shrinks by a factor 0.8-0.9 and a
fit can take 50-100 iterations. The iteration psi -> G(psi) = psi + alpha F^-1 g is then
Anderson-accelerated (type II, depth :data:`ANDERSON_DEPTH`): from the last iterates and
their images the extrapolation

    psi+ = G(psi_k) - dG gamma,   gamma = argmin || f_k - dF gamma ||,   f = G(psi) - psi,

(dF, dG the differences of successive f and G; f weighted by sqrt(diag F), so that every
parameter counts in bound units). The extrapolated point is taken only when the log
posterior does not fall there (the likelihood is the safeguard); otherwise the plain
step is taken with its line search, and the history restarts, as it does when the set of
free parameters changes. The fixed point, and so the estimate, is that of plain Fisher
scoring: where F^-1 g = 0.
"""

from __future__ import annotations

import numpy as np

#: largest change of a log-scale parameter (ln R_i, ln tau_c) in one Fisher-scoring step
MAX_LOG_STEP = 3.0
#: iterates Anderson acceleration extrapolates from (beyond the current one)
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


class FisherScoring:
    """Fisher scoring of a process-noise likelihood on the log posterior (the Gaussian
    priors' log density added). A subclass gives ``n`` (the parameters before the noise
    model's), ``penalty`` (a :class:`~bayeslat.inference.priors.GaussianPenalty`),
    ``loglike(psi)``, ``score_and_information(psi)``, ``log_indices()`` (the ln R and
    ln tau entries of psi) and ``level_tau_pairs()`` (each spectrum level's index in psi
    with its time constant's)."""

    #: the Anderson history depth (0: plain Fisher scoring)
    anderson_depth: int = ANDERSON_DEPTH

    def fit(self, psi0: np.ndarray, lower: np.ndarray, upper: np.ndarray, *,
            max_iter: int = 100, tol: float = 1e-8):
        """Fisher scoring from psi0 within [lower, upper] (theta's bounds; sigma2 >= 0),
        on the log-likelihood plus the Gaussian priors' log density (the MAP, as in
        :func:`bayeslat.inference.mle.fit`), Anderson-accelerated (module docstring).

        Returns (psi, loglike (without the prior), information (with the prior's
        precision), converged, iterations).
        """
        psi = np.clip(np.asarray(psi0, float), lower, upper)
        ll, g, F = self._with_prior(psi)
        converged = False
        it = 0
        logs = self.log_indices()
        accelerator, free = Anderson(self.anderson_depth), None
        for it in range(1, max_iter + 1):
            active = self._active(psi, g, F, lower, upper)
            step = np.zeros_like(psi)
            idx = np.flatnonzero(active)
            step[idx] = np.linalg.lstsq(F[np.ix_(idx, idx)], g[idx], rcond=None)[0]
            decrement = float(g[idx] @ step[idx])
            if decrement < tol * max(1.0, abs(ll)) * 1e-3 or decrement < 1e-9:
                converged = True
                break
            # the log-scale noise parameters move at most MAX_LOG_STEP per iteration
            largest = float(np.max(np.abs(step[logs])))
            alpha = min(1.0, MAX_LOG_STEP / largest) if largest > 0 else 1.0
            if free is None or not np.array_equal(free, active):
                accelerator.reset()
            free = active
            ahead = accelerator.extrapolate(psi, np.clip(psi + alpha * step, lower, upper),
                                            np.sqrt(np.clip(np.diag(F), 1e-300, None)))
            if ahead is not None:
                ahead = np.where(active, np.clip(ahead, lower, upper), psi)
                ll_ahead = self.loglike(ahead) - self.penalty.value(ahead)
                if np.isfinite(ll_ahead) and ll_ahead >= ll - 1e-12 * abs(ll):
                    psi = ahead
                    ll, g, F = self._with_prior(psi)
                    continue
                accelerator.reset()
            accepted = False
            for _ in range(30):
                trial = np.clip(psi + alpha * step, lower, upper)
                ll_new = self.loglike(trial) - self.penalty.value(trial)
                if np.isfinite(ll_new) and ll_new >= ll - 1e-12 * abs(ll):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                converged = decrement < 1e-6
                break
            psi = trial
            ll, g, F = self._with_prior(psi)
        return psi, ll + self.penalty.value(psi), F, converged, it

    def _with_prior(self, psi: np.ndarray):
        """The log posterior (up to a constant), its gradient and information at psi."""
        ll, g, F, _, _ = self.score_and_information(psi)
        pen, n = self.penalty, self.n
        g, F = g.copy(), F.copy()
        g[:n] -= pen.gradient(psi)
        F[:n, :n] += np.diag(pen.precision)
        return ll - pen.value(psi), g, F

    def _active(self, psi, g, F, lower, upper) -> np.ndarray:
        """Parameters free to move: informative, and not pressed against a bound; the time
        constant of a channel at zero intensity is frozen (it is not identified)."""
        diag = np.diag(F)
        active = diag > 1e-14 * max(diag.max(), 1e-300)
        at_lower = (psi <= lower) & (g < 0)
        at_upper = (psi >= upper) & (g > 0)
        active &= ~(at_lower | at_upper)
        for level, tau in self.level_tau_pairs():
            if psi[level] <= 0:
                active[tau] = False
        return active
