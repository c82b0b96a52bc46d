"""Process noise (turbulence) in a fit of several maneuvers.

Each segment keeps its own noise model: its own measurement noise R_s and, for every
disturbance channel c of the joint noise model, its own spectrum level P_sc and time
constant tau_sc (:class:`~bayeslat.inference.process_noise.ProcessNoiseLikelihood` on the
segment's likelihood). Maneuvers flown at other times meet other air, so one intensity
for all would weight a calm maneuver by a rough one's turbulence; a segment flown in calm
air keeps its level on the boundary P_sc = 0. The channel set is chosen jointly (one
forward selection over the joint likelihood, :func:`bayeslat.inference.estimate.
estimate`): the disturbance paths are the airplane's, the same in every segment, and one
test over all segments is more powerful than one per segment and keeps a single
parameter layout.

The joint vector psi is the joint likelihood's parameters (shared model parameters, each
segment's boundary nuisance), then each segment's noise parameters, named with the
segment's label (``s1.R_beta``, ``s1.beta_gust.level``, ``s1.beta_gust.tau_s``), and

    l(psi) = sum_s l_s(psi_s),   dl/dpsi = sum_s P_s^T dl_s/dpsi_s,
    F = sum_s P_s^T F_s P_s      (P_s maps psi onto segment s's own psi_s).

It is maximised by the same Fisher scoring as one segment's
(:class:`~bayeslat.inference.fisher_scoring.FisherScoring`).
"""

from __future__ import annotations

import numpy as np

from bayeslat.inference.fisher_scoring import FisherScoring
from bayeslat.inference.joint import JointLikelihood
from bayeslat.inference.priors import GaussianPenalty
from bayeslat.inference.process_noise import JointNoiseState, NoiseState, ProcessNoiseLikelihood


class JointProcessNoiseLikelihood(FisherScoring):
    """The process-noise likelihood of a :class:`~bayeslat.inference.joint.JointLikelihood`
    with disturbances ``channels`` in every segment's noise (module docstring)."""

    def __init__(self, joint: JointLikelihood, channels):
        self.L, self.channels = joint, tuple(channels)
        self.parts = tuple(ProcessNoiseLikelihood(seg, self.channels)
                           for seg in joint.segments)
        self.n, self.nc = joint.n, len(self.channels)
        self.penalty = GaussianPenalty(joint)
        k = 5 + 2 * self.nc
        self._eta = [np.arange(self.n + s * k, self.n + (s + 1) * k)
                     for s in range(len(self.parts))]
        self._columns = [np.concatenate([joint.segment_columns(s), eta])
                         for s, eta in enumerate(self._eta)]
        self.noise_names = tuple(f"{label}.{name}" for label, P in zip(joint.labels, self.parts)
                                 for name in P.noise_names)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.L.names) + self.noise_names

    @property
    def size(self) -> int:
        return self.n + sum(eta.size for eta in self._eta)

    def segment_psi(self, psi: np.ndarray, s: int) -> np.ndarray:
        """Segment ``s``'s own psi_s (its likelihood's parameters, its noise model)."""
        return np.asarray(psi, float)[self._columns[s]]

    def pack(self, theta: np.ndarray, state: JointNoiseState) -> np.ndarray:
        return np.concatenate([np.asarray(theta, float)] + [
            P.pack(self.L.segment_theta(theta, s), st)[P.n:]
            for s, (P, st) in enumerate(zip(self.parts, state.segments))])

    def unpack(self, psi: np.ndarray) -> tuple[np.ndarray, JointNoiseState]:
        psi = np.asarray(psi, float)
        return psi[:self.n], JointNoiseState(tuple(
            P.unpack(self.segment_psi(psi, s))[1] for s, P in enumerate(self.parts)))

    def start(self, theta: np.ndarray, state: JointNoiseState) -> np.ndarray:
        """psi to start from: each segment's own start (:meth:`ProcessNoiseLikelihood.start`)."""
        return np.concatenate([np.asarray(theta, float)] + [
            P.start(self.L.segment_theta(theta, s), st)[P.n:]
            for s, (P, st) in enumerate(zip(self.parts, state.segments))])

    # ----- evaluation
    def per_frequency_loglike(self, psi: np.ndarray) -> np.ndarray:
        """ln p_k of every segment's frequencies, concatenated: (sum m_s,)."""
        return np.concatenate([P.per_frequency_loglike(self.segment_psi(psi, s))
                               for s, P in enumerate(self.parts)])

    def loglike(self, psi: np.ndarray) -> float:
        return float(sum(P.loglike(self.segment_psi(psi, s)) for s, P in enumerate(self.parts)))

    def batch_per_frequency(self, theta: np.ndarray, state: JointNoiseState) -> np.ndarray:
        """ln p_k for a batch of joint theta ``(nb, n)`` at a fixed noise model:
        ``(nb, sum m_s)``."""
        theta = np.asarray(theta, float)
        return np.concatenate([P.batch_per_frequency(self.L.segment_theta(theta, s), st)
                               for s, (P, st) in enumerate(zip(self.parts, state.segments))],
                              axis=-1)

    def score_and_information(self, psi: np.ndarray):
        """(l, dl/dpsi, F, [S_k of each segment], [J of each segment]): the segments' own,
        summed onto the joint vector."""
        size = self.size
        ll, g, F = 0.0, np.zeros(size), np.zeros((size, size))
        spectra, jacobians = [], []
        for s, P in enumerate(self.parts):
            ll_s, g_s, F_s, S_s, J_s = P.score_and_information(self.segment_psi(psi, s))
            idx = self._columns[s]
            ll += ll_s
            g[idx] += g_s
            F[np.ix_(idx, idx)] += F_s
            spectra.append(S_s)
            jacobians.append(J_s)
        return ll, g, F, spectra, jacobians

    # ----- maximisation and reporting
    def log_indices(self) -> np.ndarray:
        return np.concatenate([eta[np.r_[0:5, 5 + self.nc:5 + 2 * self.nc]]
                               for eta in self._eta])

    def level_tau_pairs(self) -> list[tuple[int, int]]:
        return [(int(eta[5 + c]), int(eta[5 + self.nc + c]))
                for eta in self._eta for c in range(self.nc)]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint likelihood's box for theta, each segment's own for its noise model."""
        lo_m, hi_m = self.L.model.parameter_set.bounds
        n_nuis = self.n - self.L.n_model
        lower = [lo_m, np.full(n_nuis, -np.inf)]
        upper = [hi_m, np.full(n_nuis, np.inf)]
        for P in self.parts:
            lo, hi = P.bounds()
            lower.append(lo[P.n:])
            upper.append(hi[P.n:])
        return np.concatenate(lower), np.concatenate(upper)

    def noise_bounds(self, psi: np.ndarray, cov: np.ndarray) -> dict[str, float | None]:
        """Each segment's :meth:`ProcessNoiseLikelihood.noise_bounds`, names prefixed."""
        out = {}
        for s, (label, P) in enumerate(zip(self.L.labels, self.parts)):
            idx = self._columns[s]
            own = P.noise_bounds(self.segment_psi(psi, s), cov[np.ix_(idx, idx)])
            out.update({f"{label}.{k}": v for k, v in own.items()})
        return out

    def describe(self, psi: np.ndarray, cov: np.ndarray) -> dict:
        """The noise model as FIT.json reports it: the channels, and each segment's own
        (:meth:`ProcessNoiseLikelihood.describe`) by label."""
        return {"per_segment": True, "channels": list(self.channels),
                "segments": {label: P.describe(self.segment_psi(psi, s),
                                               cov[np.ix_(self._columns[s], self._columns[s])])
                             for s, (label, P) in enumerate(zip(self.L.labels, self.parts))}}


def noise_likelihood(likelihood, channels):
    """The process-noise likelihood of a likelihood, one segment's or several's."""
    if isinstance(likelihood, JointLikelihood):
        return JointProcessNoiseLikelihood(likelihood, channels)
    return ProcessNoiseLikelihood(likelihood, channels)


def white_state(likelihood, noise_covariance: np.ndarray):
    """The noise model of a white-noise fit (no disturbance channel): R the diagonal of
    its noise covariance, per segment for a joint likelihood."""
    def one(S):
        return NoiseState((), np.real(np.diagonal(S)).copy(), np.zeros(0), np.zeros(0))

    if isinstance(likelihood, JointLikelihood):
        return JointNoiseState(tuple(one(S) for S in likelihood.blocks(noise_covariance)))
    return one(noise_covariance)
