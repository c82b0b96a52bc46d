"""Process noise in the frequency-domain likelihood: turbulence the model can carry.

Unmeasured disturbances d_c (a gust in the aerodynamic sideslip, roll or yaw rate;
process noise on the roll or yaw equation; :data:`bayeslat.names.DISTURBANCES`) reach
the outputs through the model's own transfer G_c(omega) (:meth:`LateralModel.
response_and_disturbances`), so the residual of an output-error fit is the sum of white
measurement noise and coloured, correlated-across-outputs disturbance responses. Its
spectral covariance per frequency is

    S(omega_k) = R + T sum_c Phi_c(omega_k) g_kc g_kc^H,   g_kc = G_c(omega_k),

with R = diag(R_i) the measurement noise (in the transform's units, E|V|^2 for white
noise), T the record length (E|V(omega)|^2 = T Phi(omega) for a stationary process of
two-sided spectral density Phi) and Phi_c a first-order spectrum of free intensity and
time constant, Phi_c(w) = sigma_c^2 2 tau_c / (1 + (w tau_c)^2) (the Dryden form when
tau = L/U; with tau free the shape follows what the data support, from white,
tau -> 0, to integrated, tau large). The Whittle log-likelihood

    l = -sum_k [ ln det(pi S_k) + v_k^H S_k^{-1} v_k ]

is maximised over psi = (theta, eta), eta = (ln R_i, P_c, ln tau_c), by Fisher scoring
with exact gradients (:mod:`bayeslat.inference.fisher_scoring`). P_c = Phi_c(omega_ref) is the spectrum level at the band's
geometric-mean frequency omega_ref, so that

    Phi_c(w) = P_c (1 + (omega_ref tau_c)^2) / (1 + (w tau_c)^2),

sigma_c^2 = P_c (1 + (omega_ref tau_c)^2) / (2 tau_c): the level in the band is
identified whatever tau_c, and a spectrum that is flat (tau -> 0) or integrated (tau
large) over the band leaves tau_c alone unidentified, instead of a ridge along which
sigma^2 and tau trade. The score and the Fisher information of a complex Gaussian with
mean Y(theta) and covariance S(psi) are

    dl/dpsi_i = sum_k 2 Re(J_ki^H S^-1 v_k) + v_k^H S^-1 dS_i S^-1 v_k - tr(S^-1 dS_i),
    F_ij      = sum_k 2 Re(J_ki^H S^-1 J_kj) + tr(S^-1 dS_i S^-1 dS_j),

where dS/dtheta comes from the exact sensitivities dG/dtheta. P_c >= 0 (sigma_c^2 >= 0)
is kept on its boundary when the data want less than none; the time constant of a
channel at zero intensity is not identified and is not reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bayeslat.errors import ModelError
from bayeslat.inference.fisher_scoring import FisherScoring
from bayeslat.inference.priors import GaussianPenalty
from bayeslat.names import DISTURBANCES, OUTPUT_NAMES

#: time constants of the disturbance spectra are kept in [1e-3, 1e3] s
LOG_TAU_BOUNDS = (math.log(1e-3), math.log(1e3))


@dataclass(frozen=True)
class NoiseState:
    """The noise model at one point: R (5,), intensities sigma2 (nc,), time constants tau (nc,)."""

    channels: tuple[str, ...]
    R: np.ndarray
    sigma2: np.ndarray
    tau: np.ndarray

    def phi(self, omega: np.ndarray) -> np.ndarray:
        """Phi_c(omega) (m, nc)."""
        wt = omega[:, None] * self.tau[None, :]
        return self.sigma2[None, :] * 2 * self.tau[None, :] / (1 + wt**2)

    def level(self, omega_ref: float) -> np.ndarray:
        """P_c = Phi_c(omega_ref) (nc,)."""
        return self.sigma2 * 2 * self.tau / (1 + (omega_ref * self.tau) ** 2)

    @classmethod
    def from_level(cls, channels, R, level, tau, omega_ref: float) -> "NoiseState":
        """The state whose spectra have level ``level`` at ``omega_ref``."""
        tau = np.asarray(tau, float)
        sigma2 = np.asarray(level, float) * (1 + (omega_ref * tau) ** 2) / (2 * tau)
        return cls(tuple(channels), np.asarray(R, float), sigma2, tau)

    def as_dict(self, bounds: dict | None = None, omega_ref: float | None = None) -> dict:
        """The noise model as FIT.json reports it (bounds by parameter name, if given;
        ``level`` = Phi at ``omega_ref``, the band's geometric-mean frequency)."""
        bounds = bounds or {}
        out = {"measurement_noise": {o: float(r) for o, r in zip(OUTPUT_NAMES, self.R)},
               "spectrum": "first-order: Phi(w) = sigma^2 2 tau / (1 + (w tau)^2)",
               "omega_ref_rad_s": omega_ref, "disturbances": {}}
        for c, s2, tau in zip(self.channels, self.sigma2, self.tau):
            entry = {"sigma": math.sqrt(max(s2, 0.0)), "sigma2": float(s2),
                     "sigma2_bound": bounds.get(f"{c}.sigma2")}
            if s2 > 0:
                entry.update(tau_s=float(tau), tau_s_bound=bounds.get(f"{c}.tau_s"),
                             level=float(s2 * 2 * tau / (1 + (omega_ref * tau) ** 2))
                             if omega_ref else None,
                             level_bound=bounds.get(f"{c}.level"))
            else:
                entry.update(tau_s=None, note="zero intensity: the time constant is not "
                                              "identified and not reported")
            out["disturbances"][c] = entry
        return out


@dataclass(frozen=True)
class JointNoiseState:
    """The noise model of several segments: one :class:`NoiseState` per segment, every
    segment with the same disturbance channels (its own R, intensities and time
    constants)."""

    segments: tuple[NoiseState, ...]

    @property
    def channels(self) -> tuple[str, ...]:
        return self.segments[0].channels


class ProcessNoiseLikelihood(FisherScoring):
    """The likelihood of a :class:`~bayeslat.inference.likelihood.Likelihood`'s model and
    data with disturbances ``channels`` in the noise (see the module docstring).

    Parameters psi: the likelihood's (model parameters, boundary nuisance), then
    ``R_<output>`` (log), ``<channel>.level`` (Phi_c at ``omega_ref``), ``<channel>.tau_s``
    (log) per channel.
    """

    def __init__(self, likelihood, channels):
        channels = tuple(channels)
        unknown = [c for c in channels if c not in DISTURBANCES]
        if unknown or not channels:
            raise ModelError(f"process noise needs disturbances from {DISTURBANCES}; got {channels}")
        self.L, self.channels = likelihood, channels
        self.n, self.nc = likelihood.n, len(channels)
        omega = likelihood.data.omega
        #: the reference frequency of the spectrum levels: the band's geometric mean
        self.omega_ref = float(math.sqrt(omega[0] * omega[-1]))
        self.penalty = GaussianPenalty(likelihood)
        self.noise_names = (tuple(f"R_{o}" for o in OUTPUT_NAMES)
                            + tuple(f"{c}.level" for c in channels)
                            + tuple(f"{c}.tau_s" for c in channels))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.L.names) + self.noise_names

    def pack(self, theta: np.ndarray, state: NoiseState) -> np.ndarray:
        return np.concatenate([theta, np.log(state.R), state.level(self.omega_ref),
                               np.log(state.tau)])

    def unpack(self, psi: np.ndarray) -> tuple[np.ndarray, NoiseState]:
        n, nc = self.n, self.nc
        eta = psi[n:]
        return psi[:n], NoiseState.from_level(self.channels, np.exp(eta[:5]), eta[5:5 + nc],
                                              np.exp(eta[5 + nc:]), self.omega_ref)

    def noise_bounds(self, psi: np.ndarray, cov: np.ndarray) -> dict[str, float | None]:
        """Bounds of sigma_c^2, tau_c (s) and P_c from the joint covariance ``cov`` of psi
        (delta method through sigma^2 = P (1 + (omega_ref tau)^2) / (2 tau))."""
        _, state = self.unpack(psi)
        base, nc, wr = self.n + 5, self.nc, self.omega_ref
        out = {}
        for k, c in enumerate(self.channels):
            i, j = base + k, base + nc + k
            block = cov[np.ix_([i, j], [i, j])]
            level, tau = psi[i], state.tau[k]
            grad = np.array([(1 + (wr * tau) ** 2) / (2 * tau),
                             level * ((wr * tau) ** 2 - 1) / (2 * tau)])
            out[f"{c}.sigma2"] = _finite_sd(grad @ block @ grad)
            out[f"{c}.tau_s"] = _finite_sd(block[1, 1] * tau ** 2)
            out[f"{c}.level"] = _finite_sd(block[0, 0])
        return out

    # ----- evaluation
    def _spectra(self, theta, jacobian):
        L = self.L
        th, Dx = L._split(theta)
        d = L.data
        Y, dY, dYx, G, dG = L.model.response_and_disturbances(
            th[0], d.omega, d.U, None if Dx is None else Dx[0], self.channels,
            duration=d.duration, jacobian=jacobian)
        v = d.Z - Y
        J = None
        if jacobian:
            J = dY
            if L._dDx.shape[0]:
                J = np.concatenate([dY, np.einsum("kij,nkj->kin", dYx, L._dDx)], axis=-1)
        return v, J, G, dG

    def covariance(self, G: np.ndarray, state: NoiseState) -> np.ndarray:
        """S_k (m, 5, 5) from the disturbance transfer G (m, 5, nc)."""
        T = self.L.data.duration
        phi = state.phi(self.L.data.omega)
        S = T * np.einsum("kc,kic,kjc->kij", phi, G, G.conj())
        S[:, range(5), range(5)] += state.R
        return S

    def per_frequency_loglike(self, psi: np.ndarray) -> np.ndarray:
        """ln p_k = -ln det(pi S_k) - v_k^H S_k^-1 v_k, (m,)."""
        theta, state = self.unpack(np.asarray(psi, float))
        v, _, G, _ = self._spectra(theta, False)
        S = self.covariance(G, state)
        sign, logdet = np.linalg.slogdet(math.pi * S)
        quad = np.real(np.einsum("ki,ki->k", v.conj(), np.linalg.solve(S, v[..., None])[..., 0]))
        return -logdet - quad

    def loglike(self, psi: np.ndarray) -> float:
        return float(self.per_frequency_loglike(psi).sum())

    def batch_per_frequency(self, theta: np.ndarray, state: NoiseState) -> np.ndarray:
        """ln p_k for a batch of theta ``(nb, n)`` at a fixed noise model: ``(nb, m)``.

        With R diagonal, S_k = R + G_k D_k G_k^H (D_k = T diag Phi_c) is a low-rank update,
        so by the Woodbury identity, with u = G^H R^-1 v and K = D^-1 + G^H R^-1 G,
        v^H S^-1 v = v^H R^-1 v - u^H K^-1 u and det S = det R det D det K: no 5 x 5
        factorisation per walker and frequency. Channels at zero intensity drop out.
        """
        L, d = self.L, self.L.data
        th, Dx = L._split(np.asarray(theta, float))
        keep = state.sigma2 > 0
        channels = tuple(c for c, k in zip(self.channels, keep) if k)
        Y, _, _, G, _ = L.model.response_and_disturbances(
            th, d.omega, d.U, Dx, channels, duration=d.duration)
        # output by output (5, nb, m), the solver's own layout: contiguous rows
        v = d.Z.T[:, None, :] - Y.transpose(2, 0, 1)
        rinv = 1.0 / state.R
        parts = v.view(float)                                           # re, im side by side
        both = np.einsum("ibk,ibk,i->bk", parts, parts, rinv)
        quad = both[:, 0::2] + both[:, 1::2]
        logdet = np.sum(np.log(math.pi * state.R))
        if channels:
            D = d.duration * state.phi(d.omega)[:, keep]                # (m, nc)
            rows = G.transpose(3, 2, 0, 1)                              # (nc, 5, nb, m)
            weighted = rows.conj() * rinv[None, :, None, None]          # R^-1 G, conjugated
            u = np.einsum("cibk,ibk->bkc", weighted, v)
            K = np.einsum("cibk,dibk->bkcd", weighted, rows)
            K[..., range(len(channels)), range(len(channels))] += 1.0 / D
            if len(channels) == 1:
                quad = quad - np.abs(u[..., 0]) ** 2 / np.real(K[..., 0, 0])
                logdet = logdet + np.log(np.real(K[..., 0, 0]))
            else:
                quad = quad - np.real(np.einsum("bkc,bkc->bk", u.conj(),
                                                np.linalg.solve(K, u[..., None])[..., 0]))
                logdet = logdet + np.linalg.slogdet(K)[1]
            logdet = logdet + np.sum(np.log(D), axis=-1)
        return -quad - logdet

    def score_and_information(self, psi: np.ndarray):
        """(l, dl/dpsi, Fisher information, S_k, J) at psi (see the module docstring)."""
        theta, state = self.unpack(np.asarray(psi, float))
        v, J, G, dG = self._spectra(theta, True)
        d = self.L.data
        T, omega = d.duration, d.omega
        m, n_model, nc = d.m, self.L.n_model, self.nc
        S = self.covariance(G, state)
        Sinv = np.linalg.inv(S)
        sign, logdet = np.linalg.slogdet(math.pi * S)
        w = np.einsum("kij,kj->ki", Sinv, v)                            # S^-1 v
        ll = float(np.sum(-logdet - np.real(np.einsum("ki,ki->k", v.conj(), w))))
        n_all = self.n + 5 + 2 * nc
        dS = np.zeros((m, n_all, 5, 5), complex)
        phi = state.phi(omega)                                          # (m, nc)
        # theta: dS = T sum_c phi_c (dg g^H + g dg^H), model parameters only
        outer = np.einsum("kc,kicp,kjc->kpij", phi, dG, G.conj())
        dS[:, :n_model] = T * (outer + np.conj(np.swapaxes(outer, -1, -2)))
        for i in range(5):                                              # ln R_i
            dS[:, self.n + i, i, i] = state.R[i]
        gg = np.einsum("kic,kjc->kcij", G, G.conj())                    # (m, nc, 5, 5)
        wt = omega[:, None] * state.tau[None, :]
        wr = self.omega_ref * state.tau[None, :]
        shape = (1 + wr**2) / (1 + wt**2)                               # dPhi / dP
        level = state.level(self.omega_ref)[None, :]
        dphi_dlogtau = level * 2 * (wr**2 - wt**2) / (1 + wt**2) ** 2
        dS[:, self.n + 5:self.n + 5 + nc] = T * shape[..., None, None] * gg
        dS[:, self.n + 5 + nc:] = T * dphi_dlogtau[..., None, None] * gg
        A = Sinv[:, None] @ dS                                          # S^-1 dS_p
        score = (-np.real(np.einsum("kpii->p", A))
                 + np.real(np.einsum("ki,kpij,kj->p", w.conj(), dS, w)))
        # tr(A_p A_q) summed over k: one matrix product over (k, a, b)
        left = np.moveaxis(A, 1, 0).reshape(n_all, -1)
        right = np.moveaxis(np.swapaxes(A, -1, -2), 1, 0).reshape(n_all, -1)
        F = np.real(left @ right.T)
        Jf = np.zeros((m, 5, n_all), complex)
        Jf[..., :self.n] = J
        score += 2 * np.real(np.einsum("kip,ki->p", Jf.conj(), w))
        W = Sinv @ Jf                                                   # S^-1 J per bin
        F += 2 * np.real(Jf.reshape(-1, n_all).conj().T @ W.reshape(-1, n_all))
        return ll, score, F, S, J

    # ----- maximisation
    def log_indices(self) -> np.ndarray:
        return np.r_[self.n:self.n + 5, self.n + 5 + self.nc:self.n + 5 + 2 * self.nc]

    def level_tau_pairs(self) -> list[tuple[int, int]]:
        base = self.n + 5
        return [(base + c, base + self.nc + c) for c in range(self.nc)]

    def start(self, theta: np.ndarray, state: NoiseState) -> np.ndarray:
        """psi to start a fit from: theta and ``state`` (its channels a prefix of this
        likelihood's), each further channel at unit time constant and the intensity at
        which it explains a tenth of the residual power of the output it reaches most."""
        n_new = self.nc - len(state.channels)
        sigma2 = np.concatenate([state.sigma2, np.zeros(n_new)])
        tau = np.concatenate([state.tau, np.ones(n_new)])
        if n_new:
            _, _, G, _ = self._spectra(theta, False)
            omega = self.L.data.omega
            unit = self.L.data.duration * 2 / (1 + omega ** 2)              # tau = 1 s
            for k in range(len(state.channels), self.nc):
                reach = np.mean(unit[:, None] * np.abs(G[:, :, k]) ** 2, axis=0)
                with np.errstate(divide="ignore"):
                    ratio = np.where(reach > 0, 0.1 * state.R / reach, np.inf)
                sigma2[k] = float(np.min(ratio)) if np.isfinite(ratio).any() else 1e-6
        return self.pack(theta, NoiseState(self.channels, state.R, sigma2, tau))

    def describe(self, psi: np.ndarray, cov: np.ndarray) -> dict:
        """The fitted noise model as FIT.json reports it (:meth:`NoiseState.as_dict`, bounds
        from the covariance ``cov`` of psi), with a note on each channel whose time
        constant the band does not identify."""
        _, state = self.unpack(psi)
        bounds = self.noise_bounds(psi, cov)
        out = state.as_dict(bounds, self.omega_ref)
        for k, c in enumerate(state.channels):
            tau_bound = bounds.get(f"{c}.tau_s")
            at_limit = not (LOG_TAU_BOUNDS[0] < math.log(state.tau[k]) < LOG_TAU_BOUNDS[1])
            if state.sigma2[k] > 0 and (at_limit or tau_bound is None
                                        or tau_bound > state.tau[k]):
                out["disturbances"][c]["note"] = (
                    "the time constant is poorly identified (the spectrum's corner lies "
                    "outside the band): the data fix the spectrum level in the band, not "
                    "sigma and tau separately")
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box constraints of psi: theta's own, ln R free, levels >= 0, ln tau in range."""
        lo_m, hi_m = self.L.model.parameter_set.bounds
        n_nuis = self.n - self.L.n_model
        nc = self.nc
        lower = np.concatenate([lo_m, np.full(n_nuis, -np.inf), np.full(5, -np.inf),
                                np.zeros(nc), np.full(nc, LOG_TAU_BOUNDS[0])])
        upper = np.concatenate([hi_m, np.full(n_nuis, np.inf), np.full(5, np.inf),
                                np.full(nc, np.inf), np.full(nc, LOG_TAU_BOUNDS[1])])
        return lower, upper


def _finite_sd(variance: float) -> float | None:
    return float(math.sqrt(variance)) if np.isfinite(variance) and variance >= 0 else None
