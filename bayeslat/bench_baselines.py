"""The baselines of ``bayeslat bench``: the log-likelihood as it was computed before the
batched entry-by-entry solver, kept to measure the hot path against (same numbers to
round-off)."""

from __future__ import annotations

import math

import numpy as np

from bayeslat.inference.likelihood import Likelihood


class NumpySolveLikelihood(Likelihood):
    """The likelihood as it was before the entry-by-entry LU: the baseline of the figures.

    Batched over walkers and frequencies with ``np.linalg.solve`` / ``np.linalg.inv``,
    dense C, Cd, D and the einsum quadratic form; same numbers to round-off.
    """

    def residuals(self, theta):
        theta = np.asarray(theta, dtype=float)
        th, Dx = self._split(theta)
        ws = self.model.matrices(th, self.data.omega)
        U = self.data.U
        rhs = ws.B @ U[None, :, :, None]
        if Dx is not None:
            rhs = rhs - self.model.M @ Dx[..., None]
        X = np.linalg.solve(ws.A, rhs)
        Y = (ws.C + 1j * self.data.omega[:, None, None] * ws.Cd) @ X + ws.D @ U[None, :, :, None]
        if Dx is not None:
            Y = Y + ws.Cd @ Dx[..., None]
        v = self.data.Z[None] - Y[..., 0]
        return v[0] if theta.ndim == 1 else v

    def per_frequency_loglike(self, theta, S):
        v = self.residuals(theta)
        quad = np.real(np.einsum("...ki,ij,...kj->...k", v.conj(), np.linalg.inv(S), v))
        return -quad - np.linalg.slogdet(math.pi * S)[1]

    def loglike(self, theta, S):
        return self.per_frequency_loglike(theta, S).sum(axis=-1)


def _boundary_term(likelihood: Likelihood, nuisance: np.ndarray) -> np.ndarray:
    """Dx(omega) (m, 4) of one walker's nuisance parameters."""
    L, m = likelihood, likelihood.data.m
    if L.boundary == "delta":
        return np.broadcast_to(nuisance, (m, 4)).astype(complex)
    if L.boundary == "ends":
        phase = np.exp(-1j * L.data.omega * L.data.duration)[:, None]
        return nuisance[4:] * phase - nuisance[:4]
    return np.zeros((m, 4), complex)


def loop_loglike(likelihood: Likelihood, theta: np.ndarray, S: np.ndarray, *,
                 grid_workspace: bool = False) -> np.ndarray:
    """ln p of each walker by a per-walker, per-frequency ``np.linalg.solve`` loop.

    For every frequency and walker the model's workspace is built for that one walker at
    that one frequency (``grid_workspace=True``: once per walker on the whole grid) and
    Y_k = (C + s Cd) A^{-1} (B U_k - M Dx_k) + Cd Dx_k + D U_k is formed with
    ``np.linalg.solve``. The frequency loop is outermost so that the unsteady kernels
    cached per grid are evaluated once per frequency, not once per walker.
    """
    L = likelihood
    model, data = L.model, L.data
    theta = np.atleast_2d(theta)
    n_model = L.n_model
    Sinv = np.linalg.inv(S)
    logdet = np.linalg.slogdet(math.pi * S)[1]
    M = model.M
    Dx = [_boundary_term(L, th[n_model:]) for th in theta]
    total = np.zeros(len(theta))
    spaces = ([model.matrices(th[:n_model], data.omega) for th in theta]
              if grid_workspace else None)
    for k in range(data.m):
        for w, th in enumerate(theta):
            if grid_workspace:
                ws, i = spaces[w], k
            else:
                ws, i = model.matrices(th[:n_model], data.omega[k:k + 1]), 0
            A, B, C, Cd, D = (getattr(ws, n)[0, i] for n in ("A", "B", "C", "Cd", "D"))
            x = np.linalg.solve(A, B @ data.U[k] - M @ Dx[w][k])
            y = (C + 1j * data.omega[k] * Cd) @ x + Cd @ Dx[w][k] + D @ data.U[k]
            v = data.Z[k] - y
            total[w] += -np.real(v.conj() @ Sinv @ v) - logdet
    return total
