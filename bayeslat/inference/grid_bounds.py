"""Bounds that hold on any frequency grid: the bins' correlation in a sandwich covariance.

The finite Fourier transform of a stationary residual over a record of length T has, at
two frequencies of the grid,

    Cov(V(w_a), V(w_b)) ~ S((w_a + w_b)/2) K(w_a - w_b),   E[V(w_a) V(w_b)] ~ S K(w_a + w_b),
    K(d) = (1/T) int_0^T e^{-j d t} dt = e^{-j d T/2} sinc(d T/2),

(S the spectral matrix in the transform's units, slowly varying over 2 pi/T; the second
form, the pseudo-covariance, matters only near zero frequency). On the natural grid
w_k = 2 pi k/T, K vanishes between distinct bins and the Whittle weighting is efficient;
on a finer ("zoom") grid neighbouring bins are correlated, so the estimator that weights
them as independent has the sandwich covariance A^-1 B A^-1 with

    A = 2 Re sum_k J_k^H W_k J_k,   B = Var(score) = sum_kl of the bins' covariances,

W_k = S_k^-1 its weights. Here S((w_a + w_b)/2) is taken as (S_a + S_b)/2.
"""

from __future__ import annotations

import math

import numpy as np


def bin_kernel(omega_a: np.ndarray, omega_b: np.ndarray, duration: float) -> np.ndarray:
    """K(w_a - w_b) of the module docstring, (na, nb) complex; K(0) = 1."""
    d = omega_a[:, None] - omega_b[None, :]
    x = 0.5 * d * duration
    return np.exp(-1j * x) * np.sinc(x / np.pi)


def score_covariance(J: np.ndarray, S: np.ndarray, omega: np.ndarray,
                     duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the module docstring for sensitivities J (m, 5, P), spectra S (m, 5, 5)."""
    Sinv = np.linalg.inv(S)
    a = np.einsum("kij,kjp->kip", Sinv, J)                 # W_k J_k
    b = np.einsum("kij,kjp->kip", S, a)                    # S_k W_k J_k (= J_k)
    A = 2 * np.real(np.einsum("kip,kiq->pq", J.conj(), a, optimize=True))
    K = bin_kernel(omega, omega, duration)
    Kp = bin_kernel(omega, -omega, duration)               # K(w_a + w_b)
    m, n_out, P = J.shape
    af, bf = a.reshape(m, -1), b.reshape(m, -1)
    Ka, Kb = (K @ af).reshape(m, n_out, P), (K @ bf).reshape(m, n_out, P)
    Kpa, Kpb = (Kp @ af.conj()).reshape(m, n_out, P), (Kp @ bf.conj()).reshape(m, n_out, P)
    B = np.real(np.einsum("kip,kiq->pq", b.conj(), Ka) + np.einsum("kip,kiq->pq", a.conj(), Kb)
                + np.einsum("kip,kiq->pq", b.conj(), Kpa)
                + np.einsum("kip,kiq->pq", a.conj(), Kpb))
    return A, B


def sandwich_covariance(blocks, informative: np.ndarray | None = None) -> np.ndarray:
    """A^-1 B A^-1 (P, P) of the module docstring; NaN rows/columns where ``informative``
    (P,) is False (parameters without information). ``blocks`` are (J, S, omega,
    duration) of independent records (the maneuvers of a joint fit: their A and B add),
    J (m, n_out, P) in the columns of the whole parameter vector."""
    blocks = list(blocks)
    P = blocks[0][0].shape[-1]
    keep = np.ones(P, bool) if informative is None else np.asarray(informative, bool)
    out = np.full((P, P), np.nan)
    if keep.any():
        A = B = 0.0
        for J, S, omega, duration in blocks:
            A_s, B_s = score_covariance(J[..., keep], S, omega, duration)
            A, B = A + A_s, B + B_s
        Ainv = np.linalg.pinv(A)
        out[np.ix_(keep, keep)] = Ainv @ B @ Ainv
    return out


def independent_covariance(blocks, informative=None) -> np.ndarray:
    """A^-1, the covariance the bins' independence would give (NaN where not informative);
    ``blocks`` (J, S, ...) as :func:`sandwich_covariance` takes them."""
    blocks = list(blocks)
    P = blocks[0][0].shape[-1]
    keep = np.ones(P, bool) if informative is None else np.asarray(informative, bool)
    out = np.full((P, P), np.nan)
    if keep.any():
        A = sum(2 * np.real(np.einsum("kip,kij,kjq->pq", J[..., keep].conj(),
                                      np.linalg.inv(S), J[..., keep]))
                for J, S, *_ in blocks)
        out[np.ix_(keep, keep)] = np.linalg.pinv(A)
    return out


def grid_corrected(cov: np.ndarray, blocks, method: str) -> tuple[np.ndarray, str]:
    """``cov`` (the covariance the bins' independence gives) corrected for the grid's bin
    correlation by the sandwich factors (unchanged on the natural grid), and the sentence
    that says how it was formed. ``blocks``: (J, S, data) of each record (one, or each
    maneuver of a joint fit: ``grid_blocks`` of the likelihood), J in the columns of
    ``cov``."""
    zoomed = [(np.min(np.diff(data.omega)), 2 * math.pi / data.duration)
              for _, _, data in blocks
              if not data.natural and data.m > 1
              and np.min(np.diff(data.omega)) < 0.99 * 2 * math.pi / data.duration]
    if not zoomed:
        return cov, method + ", natural grid 2 pi k/T (bins independent)"
    informative = np.isfinite(np.diag(cov))
    grids = [(J, S, data.omega, data.duration) for J, S, data in blocks]
    sandwich = sandwich_covariance(grids, informative)
    plain = independent_covariance(grids, informative)
    with np.errstate(invalid="ignore", divide="ignore"):
        factors = np.sqrt(np.clip(np.diag(sandwich), 0, None) / np.diag(plain))
    factors = np.where(np.isfinite(factors), factors, 1.0)
    corrected = cov * np.outer(factors, factors)
    spacing, natural = min(zoomed)
    return corrected, (
        method + f", corrected for the correlation of bins on the {spacing:.4g} rad/s grid "
        f"(finer than 2 pi/T = {natural:.4g} rad/s; sandwich factors "
        f"{np.min(factors[informative]):.2f}-{np.max(factors[informative]):.2f})")
