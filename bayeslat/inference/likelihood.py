"""Frequency-domain data and the one likelihood the MLE, the posterior and the loop share.

Whittle (complex Gaussian) likelihood of the output-error residuals v_k = Z_k - Y_k(theta)
at frequencies omega_k (spec section 6):

    ln p = -sum_k [ v_k^H S^{-1} v_k + ln det(pi S) ],   S = (1/m) sum_k v_k v_k^H,
    Fisher F = 2 Re sum_k J_k^H S^{-1} J_k,   J_k = dY_k / d theta.

Boundary terms. A record that does not start and end at trim adds
``Dx(omega) = x(T) e^{-j omega T} - x(0)`` (``Y = (C + s Cd) A^{-1}(B U - M Dx) + Cd Dx + D U``).
Its real nuisance parameters are estimated with the rest: on the natural grid
omega_k = 2 pi k / T, ``Dx = x(T) - x(0)`` (4 parameters ``dx_<state>``); on any other
grid x(0) and x(T) separately (8 parameters ``x0_<state>``, ``xT_<state>``). With
SIDPAC's end-point detrending both ends are zero and there is no boundary term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bayeslat.errors import DataError, ModelError
from bayeslat.data.record import FlightData
from bayeslat.data.fourier import endpoint_detrend, fourier_transform, natural_grid, uniform_grid
from bayeslat.model.lateral import (OUTPUT_NAMES, STATE_NAMES, BatchLU, LateralModel, _dot, _output_map,
                    _output_spectra)

NOISE_FORMS = ("diagonal", "full", "sidpac")
#: walker x frequency pairs evaluated at once by the batched residuals
_BLOCK_POINTS = 8192


@dataclass(frozen=True)
class FrequencyData:
    """Fourier transforms of one maneuver on a frequency grid.

    ``Z`` (m, 5) output spectra [beta, p, r, phi, ay], ``U`` (m, 2) input spectra
    [dr, da]; ``x_start``/``x_end`` the measured states at the record's ends (used as
    the boundary nuisance parameters' starting values).
    """

    omega: np.ndarray
    Z: np.ndarray
    U: np.ndarray
    duration: float
    natural: bool
    detrended: bool
    x_start: np.ndarray
    x_end: np.ndarray
    band: tuple[float, float]
    source: str = "<memory>"
    settings: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        return self.omega.size

    @classmethod
    def from_flight(cls, data: FlightData, band: tuple[float, float] = (0.1, 10.0), *,
                    step: float | None = None, detrend: bool = False,
                    method: str = "spline", input_method: str | None = None) -> "FrequencyData":
        """Transform a maneuver on ``band`` (rad/s).

        ``step`` None uses the natural grid 2 pi k / T; a step in rad/s gives a uniform
        (zoom) grid (SIDPAC's Twin Otter example: 0.02 Hz = 0.1257 rad/s).
        ``detrend`` removes from every channel the line joining its end samples first.
        ``method`` is the Fourier method of the outputs; ``input_method`` that of the
        inputs, by default "linear" when the metadata says the inputs are held linear
        between samples (``input_hold: linear``, as the simulator does: then that
        transform is exact) and ``method`` otherwise.
        """
        t = data.t - data.t[0]
        T = float(t[-1])
        nyquist = math.pi / data.dt
        if band[1] > nyquist:
            raise DataError(f"{data.source}: band upper edge {band[1]:g} rad/s lies above the "
                            f"Nyquist frequency pi/dt = {nyquist:.4g} rad/s of these data "
                            f"(dt = {data.dt:g} s); expected hi <= {nyquist:.4g} rad/s")
        omega = natural_grid(T, band) if step is None else uniform_grid(band, step)
        y, u = data.outputs, data.inputs
        if detrend:
            y, u = endpoint_detrend(y), endpoint_detrend(u)
        Z = fourier_transform(t, y, omega, method)
        if input_method is None:
            hold = str(data.metadata.get("input_hold", ""))
            input_method = "linear" if hold.startswith("linear") else method
        U = fourier_transform(t, u, omega, input_method)
        if not np.any(np.abs(U) > 0):
            raise DataError(f"{data.source}: the inputs carry no energy in band {band} rad/s")
        return cls(omega=omega, Z=Z, U=U, duration=T, natural=step is None,
                   detrended=detrend, x_start=y[0, :4].copy(), x_end=y[-1, :4].copy(),
                   band=(float(band[0]), float(band[1])), source=data.source,
                   settings={"step_rad_s": step, "method": method,
                             "input_method": input_method, "detrend": detrend,
                             "aileron_sign": str(data.metadata.get("aileron_sign", "bayeslat"))})


class Likelihood:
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
    """

    def __init__(self, model: LateralModel, data: FrequencyData, *, boundary: str = "auto",
                 noise: str = "diagonal"):
        if noise not in NOISE_FORMS:
            raise ModelError(f"unknown noise form '{noise}'; expected one of {NOISE_FORMS}")
        self.model, self.data, self.noise = model, data, noise
        self._weights_cache: tuple | None = None
        if boundary == "auto":
            boundary = "none" if data.detrended else ("delta" if data.natural else "ends")
        if boundary not in ("none", "delta", "ends"):
            raise ModelError(f"unknown boundary treatment '{boundary}'")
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

    # ----- parameter bookkeeping
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.model.param_names) + self.nuisance_names

    @property
    def theta0(self) -> np.ndarray:
        return np.concatenate([self.model.theta0, self.nuisance0])

    @property
    def n(self) -> int:
        return self.n_model + len(self.nuisance_names)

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
        th, Dx = self._split(theta)
        omega, Z, U, M = self.data.omega, self.data.Z, self.data.U, self.model.M
        # Blocks of at most _BLOCK_POINTS walker-frequency pairs keep every temporary
        # array small enough for the allocator to reuse (no fresh pages per call).
        step = max(1, _BLOCK_POINTS // omega.size)
        if th.shape[0] <= step:
            v = Z[None] - _output_spectra(self.model.workspace(th, omega), M, U, Dx)
        else:
            v = np.empty((th.shape[0],) + Z.shape, complex)
            for i in range(0, th.shape[0], step):
                block = slice(i, i + step)
                ws = self.model.workspace(th[block], omega)
                v[block] = Z - _output_spectra(ws, M, U, None if Dx is None else Dx[block])
        return v[0] if theta.ndim == 1 else v

    def residuals_and_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m, 5) and dY/dtheta (m, 5, n) for one theta, exact sensitivities.

        One LU factorisation of A per frequency serves the solve and all sensitivities:
        dX = A^{-1} (dB U - dA X - M dDx), entry by entry over the frequencies.
        """
        th, Dx = self._split(theta)
        ws = self.model.workspace(th, self.data.omega, jacobian=True)
        M, U = self.model.M, self.data.U
        u = [U[:, j] for j in range(U.shape[1])]
        A, B, dA, dB = ws.A[0], ws.B[0], ws.dA[0], ws.dB[0]
        dx = None if Dx is None else [Dx[0][:, j] for j in range(4)]
        lu = BatchLU(A)
        rhs = [_dot([B[:, i, j] for j in range(len(u))], u) for i in range(4)]
        if dx is not None:
            rhs = [rhs[i] - _dot(M[i], dx) for i in range(4)]
        X = lu.solve_rows(rhs)                                   # 4 x (m,)
        sens = [_dot([dB[..., i, j] for j in range(len(u))], u)
                - _dot([dA[..., i, j] for j in range(4)], X) for i in range(4)]   # 4 x (P, m)
        n_nuis = self._dDx.shape[0]
        if n_nuis:
            ddx = [self._dDx[..., j] for j in range(4)]          # 4 x (n_nuis, m)
            sens = [np.concatenate([sens[i], -_dot(M[i], ddx)]) for i in range(4)]
        dX = lu.solve_rows(sens)                                 # 4 x (P + n_nuis, m)
        P = ws.npar
        if ws.output_materialised or ws.output_rows is None:
            return self._dense_outputs(ws, X, dX, Dx, P)
        rows = ws.output_rows
        s = ws.s
        c = [e if isinstance(e, float) else e[0] for e in rows.c]
        ay = _dot(c, X)
        day = _dot(c, dX)
        if any(rows.cd):
            ay = ay + _dot(rows.cd, [s * X[j] + (0 if dx is None else dx[j]) for j in range(4)])
            day = day + _dot(rows.cd, [s * dX[j] for j in range(4)])
            if n_nuis:
                day[P:] += _dot(rows.cd, ddx)
        if rows.d is not None:
            ay = ay + _dot([e[0] for e in rows.d], u)
        if rows.dc is not None:
            day[:P] += _dot([e[0] for e in rows.dc], X)
        if rows.dd is not None:
            day[:P] += _dot([e[0] for e in rows.dd], u)
        v = self.data.Z - np.stack(X + [ay], axis=-1)
        J = np.stack(dX + [day], axis=1)                         # (n, 5, m)
        return v, J.transpose(2, 1, 0)

    def _dense_outputs(self, ws, X, dX, Dx, P):
        """Residuals and Jacobian with the materialised C, Cd, D (a system piece built them)."""
        U = self.data.U[:, :, None]
        X = np.stack(X, axis=-1)[..., None]                      # (m, 4, 1)
        dX = np.stack(dX, axis=-1)[..., None]                    # (n, m, 4, 1)
        G = _output_map(ws)[0]                                   # (m, 5, 4)
        Y = G @ X + ws.D[0] @ U
        dG = ws.dC[0] + ws.s[None, :, None, None] * ws.dCd[0]    # (P, m, 5, 4)
        dY = G @ dX                                              # (n, m, 5, 1)
        dY[:P] += dG @ X + ws.dD[0] @ U
        if Dx is not None:
            Y = Y + ws.Cd[0] @ Dx[0][..., None]
            dY[:P] += ws.dCd[0] @ Dx[0][..., None]
            dY[P:] += ws.Cd[0] @ self._dDx[..., None]
        v = self.data.Z - Y[..., 0]
        return v, dY[..., 0].transpose(1, 2, 0)

    # ----- noise and likelihood
    def noise_covariance(self, v: np.ndarray) -> np.ndarray:
        """S = (1/m) sum_k v_k v_k^H (its diagonal, or its conjugate: see ``noise``)."""
        S = np.einsum("...ki,...kj->...ij", v, v.conj()) / v.shape[-2]
        if self.noise == "sidpac":
            S = S.conj()
        elif self.noise == "diagonal":
            S = np.real(np.diagonal(S, axis1=-2, axis2=-1))[..., None] * np.eye(S.shape[-1])
        return S

    def per_frequency_loglike(self, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
        """ln p_k = -v_k^H S^{-1} v_k - ln det(pi S): ``(m,)`` or ``(nb, m)``."""
        v = self.residuals(theta)
        Sinv, logdet, diagonal = self._weights(S)
        # einsum's own loops rather than matmul: no BLAS threads in the hot path
        if diagonal is not None:
            quad = np.einsum("...i,i->...", v.real ** 2 + v.imag ** 2, diagonal)
        else:
            quad = np.real(np.einsum("...i,...i->...", v.conj(),
                                     np.einsum("...j,ij->...i", v, Sinv)))
        return -quad - logdet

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
            return self.per_frequency_loglike(theta, S).sum(axis=-1)
        v = self.residuals(theta)
        S_hat = self.noise_covariance(v)
        sign, logdet = np.linalg.slogdet(math.pi * S_hat)
        return -v.shape[-2] * (logdet + S_hat.shape[-1])

    def marginal_loglike(self, theta: np.ndarray) -> np.ndarray:
        """S marginalised with a Jeffreys prior (diagonal S): -m sum_i ln sum_k |v_ik|^2."""
        v = self.residuals(theta)
        m = v.shape[-2]
        return -m * np.log(np.sum(np.abs(v) ** 2, axis=-2)).sum(axis=-1)

    def fisher(self, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
        """F = 2 Re sum_k J_k^H S^{-1} J_k at theta."""
        _, J = self.residuals_and_jacobian(theta)
        Sinv = np.linalg.inv(S)
        return 2 * np.real(np.einsum("kip,ij,kjq->pq", J.conj(), Sinv, J))
