"""Fisher scoring of the process-noise likelihoods, with safeguarded Anderson acceleration.

Fisher scoring steps with the expected information F instead of the Hessian. Where the
two differ (model error in measured data, a time constant on a flat ridge) it converges
only linearly: on measured data the gain per iteration shrinks by a factor 0.8-0.9 and a
fit can take 50-100 iterations. The iteration psi -> G(psi) = psi + F^-1 g is then
Anderson-accelerated (:mod:`bayeslat.inference.anderson`; residuals weighted by
sqrt(diag F), so that every parameter counts in bound units). The extrapolated point is
taken only where the log posterior is at least that of the plain step from the same
iterate (the likelihood is the safeguard: no accelerated step does worse than the plain
one would); otherwise the plain step is taken with its line search, and the history
restarts, as it does when the set of free parameters changes. The fixed point, and so
the estimate, is that of plain Fisher scoring: where F^-1 g = 0. Converged: the decrement
g' F^-1 g below ``tol`` |ln L| 1e-3, or ln L stationary (gaining less than
:data:`STALL_GAIN` over :data:`STALL_WINDOW` iterations).
"""

from __future__ import annotations

import numpy as np

from bayeslat.inference.anderson import ANDERSON_DEPTH, Anderson

#: largest change of a log-scale parameter (ln R_i, ln tau_c) in one Fisher-scoring step
MAX_LOG_STEP = 3.0
#: a fit whose log-likelihood gained less than STALL_GAIN over its last STALL_WINDOW
#: iterations has converged in ln L (creeping along a ridge toward a boundary, a few 1e-5
#: per iteration, changes no test: their thresholds are several units of 2 dlnL)
STALL_WINDOW, STALL_GAIN = 10, 1e-3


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
        history = [ll]

        def posterior(x):                   # the log posterior at x (ln L less the penalty)
            return self.loglike(x) - self.penalty.value(x)

        def ascends(value, floor):          # no lower than ``floor``, to rounding
            return bool(np.isfinite(value) and value >= floor - 1e-12 * abs(ll))

        for it in range(1, max_iter + 1):
            active = self._active(psi, g, F, lower, upper)
            step = np.zeros_like(psi)
            idx = np.flatnonzero(active)
            step[idx] = _scaled_solve(F[np.ix_(idx, idx)], g[idx])
            decrement = float(g[idx] @ step[idx])
            stalled = len(history) > STALL_WINDOW and history[-1] - history[-1 - STALL_WINDOW] < STALL_GAIN
            if decrement < tol * max(1.0, abs(ll)) * 1e-3 or decrement < 1e-9 or stalled:
                converged = True
                break
            # the log-scale noise parameters move at most MAX_LOG_STEP per iteration: each
            # capped on its own first (a flat time constant's long step need not shrink
            # the rest), else the whole step scaled down
            largest = float(np.max(np.abs(step[logs])))
            alpha = min(1.0, MAX_LOG_STEP / largest) if largest > 0 else 1.0
            if free is None or not np.array_equal(free, active):
                accelerator.reset()
            free = active
            capped = step.copy()
            capped[logs] = np.clip(step[logs], -MAX_LOG_STEP, MAX_LOG_STEP)
            plain = np.clip(psi + capped, lower, upper)
            ll_plain = posterior(plain)
            if alpha < 1 and not ascends(ll_plain, ll):
                plain = np.clip(psi + alpha * step, lower, upper)
                ll_plain = posterior(plain)
            ahead = accelerator.extrapolate(psi, plain, np.sqrt(np.clip(np.diag(F), 1e-300, None)))
            if ahead is not None:
                ahead = np.where(active, np.clip(ahead, lower, upper), psi)
                if ascends(posterior(ahead), max(ll_plain, ll)):
                    psi = ahead
                    ll, g, F = self._with_prior(psi)
                    history.append(ll)
                    continue
                accelerator.reset()
            trial, accepted = plain, ascends(ll_plain, ll)
            for _ in range(30 if not accepted else 0):
                alpha *= 0.5
                trial = np.clip(psi + alpha * step, lower, upper)
                if ascends(posterior(trial), ll):
                    accepted = True
                    break
            if not accepted:
                converged = decrement < 1e-6
                break
            psi = trial
            ll, g, F = self._with_prior(psi)
            history.append(ll)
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
        constant of a channel at zero intensity is frozen (it is not identified).

        Informative is judged within each group of like units (the log-scale ln R and ln
        tau, the spectrum levels, the rest: the model's parameters): a level's information is of
        the order 1/level^2, 1e12 and more, and beside it every log-scale parameter would
        look uninformative."""
        diag = np.diag(F)
        active = np.zeros(diag.size, bool)
        logs = np.asarray(self.log_indices(), int)
        levels = np.array([level for level, _ in self.level_tau_pairs()], int)
        rest = np.ones(diag.size, bool)
        rest[logs] = rest[levels] = False
        rest = np.flatnonzero(rest)
        for group in (rest, logs, levels):
            if group.size:
                active[group] = diag[group] > 1e-14 * max(diag[group].max(), 1e-300)
        at_lower = (psi <= lower) & (g < 0)
        at_upper = (psi >= upper) & (g > 0)
        active &= ~(at_lower | at_upper)
        for level, tau in self.level_tau_pairs():
            if psi[level] <= 0:
                active[tau] = False
        return active


def _scaled_solve(F: np.ndarray, g: np.ndarray) -> np.ndarray:
    """F^-1 g by least squares on the Jacobi-scaled system (D^-1 F D^-1) (D x) = D^-1 g,
    D = sqrt(diag F). The rank cut-off then applies to the correlation matrix: on F itself,
    whose diagonal spans 15 orders of magnitude (a spectrum level's information, of the
    order 1/level^2, beside a time constant's), it dropped well-determined directions and
    the fit stopped short of the maximum, saying converged."""
    d = np.sqrt(np.diag(F))
    return np.linalg.lstsq(F / np.outer(d, d), g / d, rcond=None)[0] / d

