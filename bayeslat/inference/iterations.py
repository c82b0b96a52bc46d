"""The iterations of the output-error MLE (:func:`bayeslat.inference.mle.fit`).

1. Levenberg-Marquardt on sum_k v_k^H S^{-1} v_k (+ the priors' penalty) at the start's
   noise covariance S, to convergence (:func:`lm_fixed_noise`).
2. The noise updates (:func:`noise_updates`): S re-estimated from the residuals, one
   Gauss-Newton step at it, and so on. This alternation converges only linearly (on the
   Twin Otter's SIDPAC weighting at 0.97 per step, a few hundred steps), whatever the
   accuracy of the steps in between, so the iterates theta -> theta + F^-1 g(theta;
   S(theta)) are Anderson-accelerated (:mod:`bayeslat.inference.anderson`). The measure
   of progress is the Gauss-Newton decrement g' F^-1 g at each iterate's own S (twice
   the log-likelihood the step promises): an iterate where it grew is refused, and a
   Levenberg-Marquardt step (descent checked) is taken from the last accepted iterate
   instead, with a fresh history. Converged when S changes by less than ``s_tol``
   (relative Frobenius norm) and the step at it is below ``step_tol`` bounds or promises
   a relative cost change below ``rtol``.
3. For the maximum-likelihood forms (diagonal, full) a run that has not converged
   finishes on the profiled objective m ln det S(theta) (:func:`profile_polish`). SIDPAC's
   weighting is not the maximising S of any likelihood here, so its fixed point is not
   that objective's minimum, and it gets no polish.
"""

from __future__ import annotations

import numpy as np

from bayeslat.inference.anderson import Anderson
from bayeslat.inference.likelihood import information, score


def quadratic_cost(v: np.ndarray, Sinv: np.ndarray) -> float:
    """sum_k v_k^H S^{-1} v_k."""
    return float(np.real(np.einsum("ki,ij,kj->", v.conj(), Sinv, v)))


def noise_floor(Z: np.ndarray) -> np.ndarray:
    """The floor of each output's noise variance: 1e-12 of its spectral power."""
    return 1e-24 + 1e-12 * np.mean(np.abs(Z) ** 2, axis=0)


def regularised(S: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Keep S positive definite when residuals vanish (noise-free data).

    A floor of 1e-12 of each output's spectral power keeps the weighting finite; the
    fit then still converges to the exact parameters (documented edge case).
    """
    bump = np.maximum(noise_floor(Z) - np.real(np.diag(S)), 0)
    return S + np.diag(bump)


def _informative(F: np.ndarray) -> np.ndarray:
    """Indices of the parameters with information (nonzero Fisher diagonal)."""
    diag = np.diag(F)
    return np.flatnonzero(diag > 1e-14 * max(diag.max(), 1e-300))


def _gauss_newton(J, v, S, theta, penalty):
    """The Gauss-Newton step at S: (step, its largest entry in bounds, the decrement
    g' F^-1 g, sqrt(diag F), the cost)."""
    Sinv = np.linalg.inv(S)
    F = information(J, Sinv) + np.diag(penalty.precision)
    g = score(J, Sinv, v) + penalty.gradient(theta)                 # d cost / d theta
    idx = _informative(F)
    step = np.zeros_like(theta)
    step[idx] = -np.linalg.lstsq(F[np.ix_(idx, idx)], g[idx], rcond=None)[0]
    root = np.sqrt(np.clip(np.diag(F), 1e-300, None))
    size = float(np.max(np.abs(step[idx]) * root[idx])) if idx.size else 0.0
    return step, size, float(-g[idx] @ step[idx]), root, quadratic_cost(v, Sinv) + penalty.value(theta)


def at_optimum(J: np.ndarray, v: np.ndarray, S: np.ndarray, step_tol: float,
               prior_gradient: np.ndarray, prior_precision: np.ndarray) -> bool:
    """Whether theta is at a stationary point of the cost at S (prior included): the
    Gauss-Newton step F^-1 g is below ``step_tol`` bounds in every informative parameter,
    or the Newton decrement g^T F^-1 g (the gain in log-likelihood it promises) is below
    1e-9."""
    Sinv = np.linalg.inv(S)
    F = information(J, Sinv) + np.diag(prior_precision)
    g = score(J, Sinv, v) + prior_gradient
    idx = _informative(F)
    if not idx.size:
        return True
    Fi = F[np.ix_(idx, idx)]
    step = np.linalg.lstsq(Fi, g[idx], rcond=None)[0]
    bounds = np.sqrt(np.clip(np.diag(np.linalg.pinv(Fi)), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        small = np.all(np.abs(step) <= step_tol * np.where(bounds > 0, bounds, np.inf))
    return bool(small or abs(float(g[idx] @ step)) < 1e-9)


def lm_fixed_noise(L, theta, v, J, S, lo, hi, max_steps, rtol, step_tol, state, penalty):
    """Levenberg-Marquardt on sum_k v_k^H S^{-1} v_k (+ the prior's penalty) at fixed S.

    Returns (theta, v, J, steps taken, converged). Parameters with no information
    (zero Fisher diagonal) are not moved; ``state`` carries the damping ``lam``.
    """
    Sinv = np.linalg.inv(S)
    for step_no in range(1, max(max_steps, 0) + 1):
        current = quadratic_cost(v, Sinv) + penalty.value(theta)
        F = information(J, Sinv) + np.diag(penalty.precision)
        g = score(J, Sinv, v) + penalty.gradient(theta)  # d cost / d theta
        diag = np.diag(F).copy()
        idx = _informative(F)
        informative = np.zeros(diag.size, bool)
        informative[idx] = True
        accepted = False
        for _ in range(40):
            Fd = F + state["lam"] * np.diag(np.where(informative, diag, 1.0))
            step = np.zeros_like(theta)
            step[idx] = -np.linalg.lstsq(Fd[np.ix_(idx, idx)], g[idx], rcond=None)[0]
            trial = np.clip(theta + step, lo, hi)
            v_new, J_new = L.residuals_and_jacobian(trial)
            new_cost = quadratic_cost(v_new, Sinv) + penalty.value(trial)
            if np.isfinite(new_cost) and new_cost <= current:
                accepted = True
                break
            state["lam"] *= 10
        if not accepted:
            # no descent direction left at this S: a stationary point
            return theta, v, J, step_no, True
        state["lam"] = max(state["lam"] / 10, 1e-12)
        rel_change = (current - new_cost) / max(current, 1e-300)
        crb_now = 1 / np.sqrt(diag[idx]) if idx.size else np.zeros(0)
        step_in_crb = float(np.max(np.abs(trial - theta)[idx] / crb_now)) if idx.size else 0.0
        theta, v, J = trial, v_new, J_new
        if rel_change < rtol or step_in_crb < step_tol:
            return theta, v, J, step_no, True
    return theta, v, J, max(max_steps, 0), False


def noise_updates(L, theta, v, J, S, lo, hi, budget, max_updates, rtol, step_tol, s_tol,
                  state, penalty):
    """Stage 2 of the module docstring, from a Levenberg-Marquardt optimum at S.

    Returns (theta, v, J, S, steps, converged, within_budget); S is the one the last
    iterate's residuals give.
    """
    accelerator = Anderson()
    steps, last = 0, None               # last: the last accepted iterate and its decrement
    for _ in range(max_updates):
        S_new = regularised(L.noise_covariance(v), L.data.Z)
        change = float(np.linalg.norm(S_new - S) / np.linalg.norm(S))
        S = S_new
        step, size, decrement, root, current = _gauss_newton(J, v, S, theta, penalty)
        settled = size < step_tol or decrement < 2 * rtol * max(current, 1e-300)
        if settled and change < s_tol:
            return theta, v, J, S, steps, True, True
        if steps >= budget:
            return theta, v, J, S, steps, False, False
        if last is not None and not (np.isfinite(decrement) and decrement <= last[-1]):
            # worse than the iterate before: a plain, descent-checked step from that one
            theta, v, J, S = last[:4]
            accelerator.reset()
            theta, v, J, taken, _ = lm_fixed_noise(L, theta, v, J, S, lo, hi, 1, rtol,
                                                   step_tol, state, penalty)
            steps, last = steps + taken, None
            continue
        last = (theta, v, J, S, decrement)
        plain = np.clip(theta + step, lo, hi)
        ahead = accelerator.extrapolate(theta, plain, root)
        theta = plain if ahead is None else np.clip(ahead, lo, hi)
        v, J = L.residuals_and_jacobian(theta)
        steps += 1
    return theta, v, J, S, steps, False, True


def profile_polish(L, theta, lo, hi, penalty):
    """Minimise ln det S_hat(theta) (+ the prior's penalty / m) by L-BFGS-B with the exact
    gradient: the profiled -ln L is m ln det S_hat + const.

    d ln det S / d theta = -(2/m) Re sum_k v_k^H S^{-1} J_k (J = dY/dtheta); with
    several segments the objective is the likelihood's ``profile_log_det``, the sum of
    the segments' ln det S weighted by their share of the m frequencies.
    """
    from scipy.optimize import minimize     # scipy.optimize only when a fit needs it

    m = L.data.m

    def objective(th):
        v, J = L.residuals_and_jacobian(th)
        S = regularised(L.noise_covariance(v), L.data.Z)
        Sinv = np.linalg.inv(S)
        logdet = L.profile_log_det(S)
        grad = -2 / m * np.real(np.einsum("kj,kjp->p", np.einsum("ki,ij->kj", v.conj(), Sinv), J))
        return float(logdet) + penalty.value(th) / m, grad + penalty.gradient(th) / m

    def scaled(x):
        f, g = objective(x * scale)
        return f, g * scale

    scale = np.maximum(np.abs(theta), 1e-3)
    res = minimize(scaled, theta / scale, jac=True, method="L-BFGS-B",
                   bounds=list(zip(lo / scale, hi / scale)),
                   options={"maxiter": 500, "ftol": 1e-15, "gtol": 1e-10})
    theta = res.x * scale
    v, J = L.residuals_and_jacobian(theta)
    return theta, v, J, int(res.nit), bool(res.success)
