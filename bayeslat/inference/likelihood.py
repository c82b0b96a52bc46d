"""The one likelihood the MLE, the posterior and the loop share.

Whittle (complex Gaussian) likelihood of the output-error residuals v_k = Z_k - Y_k(theta)
at frequencies omega_k, with Y from the model's forward evaluator ``model.response``
(the likelihood holds the data, the boundary nuisance, the noise form and the band, and
calls nothing else of the model):

    ln p = -sum_k [ v_k^H S^{-1} v_k + ln det(pi S) ],   S = (1/m) sum_k v_k v_k^H,
    Fisher F = 2 Re sum_k J_k^H S^{-1} J_k,   J_k = dY_k / d theta.

Boundary terms. A record that does not start and end at trim adds
``Dx(omega) = x(T) e^{-j omega T} - x(0)`` to the model's response. Its real nuisance
parameters are estimated with the rest: on the natural grid omega_k = 2 pi k / T,
``Dx = x(T) - x(0)`` (4 parameters ``dx_<state>``); on any other grid x(0) and x(T)
separately (8 parameters ``x0_<state>``, ``xT_<state>``). With end-point detrending both
ends are zero and there is no boundary term.
"""

from __future__ import annotations

import math

import numpy as np

from bayeslat.data.frequency import FrequencyData
from bayeslat.errors import ModelError
from bayeslat.model.lateral import LateralModel
from bayeslat.model.memo import BoundedCache
from bayeslat.names import BOUNDARY_FORMS, NOISE_FORMS, OUTPUT_NAMES, STATE_NAMES

#: walker x frequency pairs evaluated at once by the batched residuals
_BLOCK_POINTS = 8192


class ParameterVector:
    """The parameter vector of a likelihood: its model's parameters, then its boundary
    nuisance (``model``, ``n_model``, ``nuisance_names`` and ``nuisance0`` of the class)."""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.model.param_names) + self.nuisance_names

    @property
    def theta0(self) -> np.ndarray:
        return np.concatenate([self.model.theta0, self.nuisance0])

    @property
    def n(self) -> int:
        return self.n_model + len(self.nuisance_names)


class Likelihood(ParameterVector):
    """Output-error likelihood of a model on frequency-domain data.

    Parameters are the model's free parameters followed by the boundary nuisance
    parameters. ``noise`` is the form of S:

    - "diagonal": independent output noise (the default);
    - "full": the Hermitian cross-spectral matrix (1/m) sum_k v_k v_k^H, the complex-
      Gaussian (Whittle) estimate;
    - "sidpac": what SIDPAC's ``fdoe`` effectively weights with: its ``estsvv`` forms
      R = dt v'v with frequencies as rows, the element-wise conjugate (transpose) of the
      Hermitian matrix, so the imaginary parts of the cross-spectra enter with the
      opposite sign. Identical to "full" when the cross-spectra are real. Offered to
      reproduce published SIDPAC results (docs/decisions.md, Twin Otter).

    ``mask`` (m, 5) weights residual entries 0/1.
    """

    def __init__(self, model: LateralModel, data: FrequencyData, *, boundary: str = "auto",
                 noise: str = "diagonal", mask: np.ndarray | None = None):
        if noise not in NOISE_FORMS:
            raise ModelError(f"unknown noise form '{noise}'; expected one of {NOISE_FORMS}")
        if boundary not in BOUNDARY_FORMS:
            raise ModelError(f"unknown boundary treatment '{boundary}'; expected one of "
                             f"{', '.join(BOUNDARY_FORMS)}")
        self.model, self.data, self.noise = model, data, noise
        #: (m, 5) weights 0/1 of residual entries (a band of one output left out); with a
        #: mask, use a fixed noise covariance (S estimated from masked residuals is low)
        self.mask = None if mask is None else np.asarray(mask, dtype=float)
        self._weights_cache: tuple | None = None
        self._rows_cache = BoundedCache(4)
        if boundary == "auto":
            boundary = "none" if data.detrended else ("delta" if data.natural else "ends")
        self.boundary = boundary
        if boundary == "delta":
            self.nuisance_names = tuple(f"dx_{s}" for s in STATE_NAMES)
            self.nuisance0 = data.x_end - data.x_start
        elif boundary == "ends":
            self.nuisance_names = tuple(f"x0_{s}" for s in STATE_NAMES) + tuple(
                f"xT_{s}" for s in STATE_NAMES)
            self.nuisance0 = np.concatenate([data.x_start, data.x_end])
        else:
            self.nuisance_names, self.nuisance0 = (), np.zeros(0)
        self.n_model = len(model.param_names)
        # d Dx / d nuisance: (n_nuis, m, 4), fixed by the grid.
        m = data.m
        if boundary == "delta":
            self._dDx = np.broadcast_to(np.eye(4)[:, None, :], (4, m, 4)).astype(complex)
        elif boundary == "ends":
            phase = np.exp(-1j * data.omega * data.duration)
            self._phase = phase
            self._dDx = np.concatenate([
                -np.broadcast_to(np.eye(4)[:, None, :], (4, m, 4)),
                np.eye(4)[:, None, :] * phase[None, :, None]]).astype(complex)
        else:
            self._dDx = np.zeros((0, m, 4), complex)

    #: the rows of the residuals and of the noise covariance
    output_names = OUTPUT_NAMES

    # ----- parameter bookkeeping: :class:`ParameterVector`

    def _split(self, theta: np.ndarray):
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-1] != self.n:
            raise ModelError(f"theta has {theta.shape[-1]} entries; expected {self.n} "
                             f"({', '.join(self.names)})")
        batch = theta.reshape(-1, self.n)
        nuis = batch[:, self.n_model:]
        m = self.data.m
        if self.boundary == "delta":            # Dx = x(T) - x(0) at every frequency
            Dx = np.broadcast_to(nuis[:, None, :].astype(complex), (batch.shape[0], m, 4))
        elif self.boundary == "ends":           # Dx = x(T) e^{-j w T} - x(0)
            Dx = nuis[:, None, 4:] * self._phase[None, :, None] - nuis[:, None, :4]
        else:
            Dx = None
        return batch[:, :self.n_model], Dx

    # ----- residuals
    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """v = Z - Y(theta): ``(m, 5)`` for one theta or ``(nb, m, 5)`` for a batch."""
        theta = np.asarray(theta, dtype=float)
        v = np.ascontiguousarray(self._residual_components(theta).transpose(1, 2, 0))
        return v[0] if theta.ndim == 1 else v

    def _residual_components(self, theta: np.ndarray) -> np.ndarray:
        """v = Z - Y(theta) output by output: ``(5, nb, m)`` (each output's residuals one
        contiguous block, as the model's solver produces them)."""
        th, Dx = self._split(theta)
        data = self.data
        # Blocks of at most _BLOCK_POINTS walker-frequency pairs keep every temporary
        # array small enough for the allocator to reuse (no fresh pages per call).
        step = max(1, _BLOCK_POINTS // data.m)

        def outputs(block):                     # Y output by output, (5, walkers, m)
            Y = self.model.response(th[block], data.omega, data.U,
                                    None if Dx is None else Dx[block], duration=data.duration)
            return Y.transpose(2, 0, 1)

        if th.shape[0] <= step:                 # one block: the residuals in Y's place
            v = np.ascontiguousarray(outputs(slice(None)))
            np.subtract(self._data_rows(v.shape[1]), v, out=v)
        else:
            v = np.empty((data.Z.shape[1], th.shape[0], data.m), complex)
            for i in range(0, th.shape[0], step):
                Yc = outputs(slice(i, i + step))
                np.subtract(self._data_rows(Yc.shape[1]), Yc, out=v[:, i:i + step])
        if self.mask is not None:
            v *= self.mask.T[:, None, :]
        return v

    def residuals_and_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m, 5) and dY/dtheta (m, 5, n) for one theta, exact sensitivities.

        The model's own sensitivities for its parameters; for the boundary nuisance,
        the model's transfer dY/dDx times dDx/d(nuisance).
        """
        th, Dx = self._split(theta)
        data = self.data
        Y, dY, dYx = self.model.response(th[0], data.omega, data.U,
                                         None if Dx is None else Dx[0],
                                         duration=data.duration, jacobian=True)
        v = data.Z - Y
        if self._dDx.shape[0]:
            dY = np.concatenate([dY, np.einsum("kij,nkj->kin", dYx, self._dDx)], axis=-1)
        if self.mask is not None:
            v, dY = v * self.mask, dY * self.mask[..., None]
        return v, dY

    # ----- noise and likelihood
    def noise_covariance(self, v: np.ndarray) -> np.ndarray:
        """S = (1/m) sum_k v_k v_k^H (its diagonal, or its conjugate: see ``noise``)."""
        S = np.einsum("...ki,...kj->...ij", v, v.conj()) / v.shape[-2]
        if self.noise == "sidpac":
            S = S.conj()
        elif self.noise == "diagonal":
            S = np.real(np.diagonal(S, axis1=-2, axis2=-1))[..., None] * np.eye(S.shape[-1])
        return S

    def _data_rows(self, nb: int) -> np.ndarray:
        """Z output by output, repeated for ``nb`` walkers: ``(5, nb, m)`` (kept per batch
        size, so that the residuals are one contiguous subtraction per block)."""
        Z = self.data.Z
        # keyed by the array itself (held in the entry, so its id is not reused)
        return self._rows_cache.get_or_compute((nb, id(Z)), lambda: (np.ascontiguousarray(
            np.broadcast_to(Z.T[:, None, :], (Z.shape[1], nb, Z.shape[0]))), Z))[0]

    def per_frequency_loglike(self, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
        """ln p_k = -v_k^H S^{-1} v_k - ln det(pi S): ``(m,)`` or ``(nb, m)``."""
        theta = np.asarray(theta, dtype=float)
        out = -self._quadratic_form(theta, S, per_frequency=True) - self._weights(S)[1]
        return out[0] if theta.ndim == 1 else out

    def _quadratic_form(self, theta: np.ndarray, S: np.ndarray, per_frequency: bool):
        """v_k^H S^{-1} v_k per walker and frequency ``(nb, m)``, or its sum over the
        frequencies ``(nb,)``."""
        v = self._residual_components(theta)                        # (5, nb, m)
        Sinv, logdet, diagonal = self._weights(S)
        # einsum's own loops rather than matmul: no BLAS threads in the hot path
        if diagonal is None:
            return np.real(np.einsum("ibk,ibk->bk" if per_frequency else "ibk,ibk->b",
                                     v.conj(), np.einsum("ij,jbk->ibk", Sinv, v)))
        # real and imaginary parts side by side: sum_i S^-1_ii (re^2, im^2), then pairs
        parts = v.view(float)
        if not per_frequency:       # sum_k |v_ik|^2 first (two-operand einsum: one pass)
            return np.einsum("i,ib->b", diagonal, np.einsum("ibk,ibk->ib", parts, parts))
        both = np.einsum("ibk,ibk,i->bk", parts, parts, diagonal)
        return both[:, 0::2] + both[:, 1::2]

    def _weights(self, S: np.ndarray):
        """S^{-1}, ln det(pi S) and, for a diagonal S, the diagonal of S^{-1} (cached)."""
        S = np.asarray(S)
        key = (S.shape, S.dtype.str, S.tobytes())
        cached = self._weights_cache
        if cached is None or cached[0] != key:
            Sinv = np.linalg.inv(S)
            sign, logdet = np.linalg.slogdet(math.pi * S)
            off = S - np.diag(np.diagonal(S))
            diagonal = None
            if not np.any(off) and not np.any(np.imag(np.diagonal(S))):
                diagonal = np.real(np.diagonal(Sinv)).copy()
            cached = (key, (Sinv, logdet, diagonal))
            self._weights_cache = cached
        return cached[1]

    def loglike(self, theta: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
        """Whittle log-likelihood with plug-in S; ``S=None`` profiles S out.

        Profiling (S = its estimate at theta) gives -m [ln det(pi S_hat) + n_out].
        """
        if S is not None:
            theta = np.asarray(theta, dtype=float)
            out = -self._quadratic_form(theta, S, False) - self.data.m * self._weights(S)[1]
            return out[0] if theta.ndim == 1 else out
        v = self.residuals(theta)
        S_hat = self.noise_covariance(v)
        sign, logdet = np.linalg.slogdet(math.pi * S_hat)
        return -v.shape[-2] * (logdet + S_hat.shape[-1])

    def profile_log_det(self, S: np.ndarray) -> float:
        """ln det S: the profiled objective per frequency (the log-likelihood with S at its
        estimate is -m [ln det(pi S) + n_out])."""
        return float(np.linalg.slogdet(S)[1])

    def marginal_loglike(self, theta: np.ndarray) -> np.ndarray:
        """S marginalised with a Jeffreys prior (diagonal S): -m sum_i ln sum_k |v_ik|^2."""
        theta = np.asarray(theta, dtype=float)
        parts = self._residual_components(theta).view(float)          # (5, nb, 2m)
        m = parts.shape[-1] // 2
        out = -m * np.log(np.einsum("ibk,ibk->bi", parts, parts)).sum(axis=-1)
        return out[0] if theta.ndim == 1 else out

    def marginal_per_frequency(self, theta: np.ndarray) -> np.ndarray:
        """The Whittle terms per frequency with S at its estimate given theta,
        ``S_hat(theta) = diag(sum_k |v_k|^2)/m``: ``(nb, m)``. They sum to
        :meth:`marginal_loglike` plus a constant, the same for every model on these data."""
        v = self.residuals(np.asarray(theta, float).reshape(-1, self.n))    # (nb, m, 5)
        s_hat = np.real(np.diagonal(self.noise_covariance(v), axis1=-2, axis2=-1))
        return -np.sum(np.abs(v) ** 2 / s_hat[:, None, :]
                       + np.log(math.pi * s_hat)[:, None, :], axis=-1)

    @property
    def n_frequencies(self) -> int:
        """The frequencies of the data (the entries of :meth:`per_frequency_loglike`)."""
        return self.data.m

    def grid_blocks(self, J: np.ndarray, S: np.ndarray) -> list:
        """[(J, S, data)]: the record's sensitivities (m, 5, n) and spectra (m, 5, 5) with
        its grid, as :func:`bayeslat.inference.grid_bounds.grid_corrected` takes them."""
        return [(J, S, self.data)]

    def stacked_spectra(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """omega (m,), output spectra Z (m, 5) and input spectra U (m, 3) of the data (as
        :meth:`bayeslat.inference.joint.JointLikelihood.stacked_spectra` gives several
        segments')."""
        return self.data.omega, self.data.Z, self.data.U

    def fisher(self, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
        """F = 2 Re sum_k J_k^H S^{-1} J_k at theta."""
        _, J = self.residuals_and_jacobian(theta)
        return information(J, np.linalg.inv(S))


def information(J: np.ndarray, Sinv: np.ndarray) -> np.ndarray:
    """Fisher information 2 Re sum_k J_k^H S^{-1} J_k of sensitivities ``J`` (m, 5, n)."""
    # S^{-1} J_k by einsum's own loop, then one (n x 5m) (5m x n) product: einsum's
    # optimize=True path batches small products through BLAS and is several times slower
    n = J.shape[-1]
    W = np.einsum("ij,kjq->kiq", Sinv, J).reshape(-1, n)
    return 2 * np.real(J.conj().reshape(-1, n).T @ W)


def score(J: np.ndarray, Sinv: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Gradient of sum_k v_k^H S^{-1} v_k with respect to theta (v = Z - Y): -2 Re J^H S^-1 v."""
    return -2 * np.real(np.einsum("kip,ki->p", J.conj(), np.einsum("ij,kj->ki", Sinv, v)))
