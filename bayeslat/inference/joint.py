"""Several maneuvers in one fit: the joint likelihood of segments that share their derivatives.

Each segment (a maneuver: a file, or one part of a record split at a time gap) keeps its
own :class:`~bayeslat.inference.likelihood.Likelihood`: its own model at its own flight
condition (the non-dimensional derivatives are shared, the dimensional scaling
qS/(mU), qSb/I, b/(2U) is the segment's), its own boundary nuisance and its own noise
covariance. The joint parameter vector is the shared model parameters followed by each
segment's nuisance parameters, renamed with the segment's label (``s1.dx_beta``), and

    ln p(theta) = sum_s ln p_s(theta_model, nuisance_s; S_s),
    F = sum_s P_s^T F_s P_s   (P_s maps the joint vector onto segment s's).

The noise covariance is per segment, the default and the only form here: maneuvers
flown at other times differ in sensor noise and, above all, in turbulence, so one S
for all would weight a calm maneuver by a rough one's noise. Turbulence in the noise
model (each segment its own intensities) is :mod:`bayeslat.inference.joint_noise`.

To serve :func:`bayeslat.inference.mle.fit` unchanged, the joint likelihood shows the
segments side by side: residuals ``(m, 5 N)`` with m the most frequencies of any segment
(segment s fills rows ``:m_s`` of its five columns, the rest are zero), sensitivities
``(m, 5 N, n)`` block-structured (the shared columns in every block, a segment's
nuisance columns in its own) and a block-diagonal noise covariance ``(5 N, 5 N)``; the
fit's cost, information and score are then exactly the sums over the segments.
Zero-padded rows add nothing to any of them. A segment on a zoom grid (finer than
2 pi/T_s) has its bins' correlation corrected in the bounds per segment
(:meth:`JointLikelihood.grid_blocks`: the sandwich's A and B of independent records add).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from bayeslat.errors import ModelError
from bayeslat.inference.likelihood import Likelihood, ParameterVector
from bayeslat.inference.mle import (FitResult, aileron_sign, data_json, equation_error_values,
                                    fit, result_json)
from bayeslat.inference.process_noise import ProcessNoiseLikelihood
from bayeslat.names import OUTPUT_NAMES

@dataclass(frozen=True)
class JointData:
    """What a fit reads of the joint likelihood's data: the segments' output spectra side by
    side ``Z`` (m, 5 N), zero-padded to the longest (its mean power per column, the
    regularising floor of the noise, is that of the segment's own rows times m_s/m), and
    whether the grid is natural in every segment."""

    Z: np.ndarray
    natural: bool = True

    @property
    def m(self) -> int:
        return self.Z.shape[0]


class JointLikelihood(ParameterVector):
    """The likelihood of several segments with shared model parameters (module docstring).

    ``segments`` are per-segment likelihoods whose models have the same free parameters;
    ``labels`` prefix each segment's nuisance names (default ``s1``, ``s2``, ...).
    """

    def __init__(self, segments: Sequence[Likelihood], labels: Sequence[str] | None = None):
        segments = tuple(segments)
        if not segments:
            raise ModelError("a joint fit needs at least one segment")
        labels = tuple(labels) if labels is not None else tuple(
            f"s{i}" for i in range(1, len(segments) + 1))
        if len(labels) != len(segments) or len(set(labels)) != len(labels):
            raise ModelError(f"segment labels {labels}: expected {len(segments)} distinct labels")
        first = segments[0]
        for label, seg in zip(labels, segments):
            if seg.model.param_names != first.model.param_names:
                raise ModelError(
                    f"segment {label} ({seg.data.source}) has free parameters "
                    f"{', '.join(seg.model.param_names)}; expected those of "
                    f"{first.data.source}: {', '.join(first.model.param_names)} (the same "
                    "model case, effects and fixed derivatives in every airplane file)")
        self.segments, self.labels = segments, labels
        #: the first segment's model: the shared parameters' order, bounds and start
        self.model = first.model
        self.n_model = first.n_model
        self.nuisance_names = tuple(f"{label}.{name}" for label, seg in zip(labels, segments)
                                    for name in seg.nuisance_names)
        self.nuisance0 = np.concatenate([seg.nuisance0 for seg in segments])
        sizes = [len(seg.nuisance_names) for seg in segments]
        starts = self.n_model + np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self._nuisance = [slice(a, b) for a, b in zip(starts[:-1], starts[1:])]
        self._m = [seg.data.m for seg in segments]
        m = max(self._m)
        Z = np.zeros((m, 5 * len(segments)), complex)
        for s, seg in enumerate(segments):
            Z[:seg.data.m, 5 * s:5 * s + 5] = seg.data.Z
        self.data = JointData(Z, all(seg.data.natural for seg in segments))
        self.output_names = tuple(f"{label}.{o}" for label in labels for o in OUTPUT_NAMES)

    # ----- parameter bookkeeping (names, theta0, n: :class:`ParameterVector`)

    def segment_theta(self, theta: np.ndarray, s: int) -> np.ndarray:
        """Segment ``s``'s parameter vector (shared model parameters, its nuisance)."""
        theta = np.asarray(theta, float)
        if theta.shape[-1] != self.n:
            raise ModelError(f"theta has {theta.shape[-1]} entries; expected {self.n} "
                             f"({', '.join(self.names)})")
        return np.concatenate([theta[..., :self.n_model], theta[..., self._nuisance[s]]],
                              axis=-1)

    def segment_columns(self, s: int) -> np.ndarray:
        """Indices into the joint vector of segment ``s``'s parameters (P_s of the docstring)."""
        return np.concatenate([np.arange(self.n_model),
                               np.arange(self.n)[self._nuisance[s]]])

    # ----- residuals, noise and likelihood
    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """The segments' residuals side by side, (m, 5 N) (or (nb, m, 5 N) for a batch)."""
        theta = np.asarray(theta, float)
        v = np.zeros(theta.shape[:-1] + self.data.Z.shape, complex)
        for s, seg in enumerate(self.segments):
            v[..., :self._m[s], 5 * s:5 * s + 5] = seg.residuals(self.segment_theta(theta, s))
        return v

    def residuals_and_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m, 5 N) and the block-structured dY/dtheta (m, 5 N, n)."""
        v = np.zeros(self.data.Z.shape, complex)
        J = np.zeros(self.data.Z.shape + (self.n,), complex)
        for s, seg in enumerate(self.segments):
            vs, Js = seg.residuals_and_jacobian(self.segment_theta(theta, s))
            rows, cols = slice(0, self._m[s]), slice(5 * s, 5 * s + 5)
            v[rows, cols] = vs
            J[rows, cols, :self.n_model] = Js[..., :self.n_model]
            J[rows, cols, self._nuisance[s]] = Js[..., self.n_model:]
        return v, J

    def blocks(self, S: np.ndarray) -> list[np.ndarray]:
        """The segments' 5 x 5 noise covariances on the diagonal of a joint ``S``."""
        return [S[5 * s:5 * s + 5, 5 * s:5 * s + 5] for s in range(len(self.segments))]

    def noise_covariance(self, v: np.ndarray) -> np.ndarray:
        """Block-diagonal S: each segment's own estimate from its own rows of ``v``."""
        N = len(self.segments)
        S = np.zeros((5 * N, 5 * N), complex)
        for s, seg in enumerate(self.segments):
            block = slice(5 * s, 5 * s + 5)
            S[block, block] = seg.noise_covariance(v[:self._m[s], block])
        return S

    def per_frequency_loglike(self, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
        """ln p_k of every segment's frequencies, concatenated: (sum m_s,) or (nb, sum m_s)."""
        return np.concatenate([seg.per_frequency_loglike(self.segment_theta(theta, s), Ss)
                               for s, (seg, Ss) in enumerate(zip(self.segments,
                                                                 self.blocks(S)))], axis=-1)

    def loglike(self, theta: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
        """The sum of the segments' log-likelihoods (``S=None``: each profiles its own out)."""
        blocks = self.blocks(S) if S is not None else [None] * len(self.segments)
        return sum(seg.loglike(self.segment_theta(theta, s), Ss)
                   for s, (seg, Ss) in enumerate(zip(self.segments, blocks)))

    def marginal_loglike(self, theta: np.ndarray) -> np.ndarray:
        """The sum of the segments' marginal log-likelihoods (each its own diagonal S
        integrated out)."""
        return sum(seg.marginal_loglike(self.segment_theta(theta, s))
                   for s, seg in enumerate(self.segments))

    def marginal_per_frequency(self, theta: np.ndarray) -> np.ndarray:
        """Every segment's :meth:`Likelihood.marginal_per_frequency`, concatenated."""
        return np.concatenate([seg.marginal_per_frequency(self.segment_theta(theta, s))
                               for s, seg in enumerate(self.segments)], axis=-1)

    @property
    def noise(self) -> str:
        """The segments' noise form (one for all, or their forms joined)."""
        return ", ".join(dict.fromkeys(seg.noise for seg in self.segments))

    @property
    def boundary(self) -> str:
        return ", ".join(dict.fromkeys(seg.boundary for seg in self.segments))

    def grid_blocks(self, J: np.ndarray, S: np.ndarray) -> list:
        """Each segment's (J_s, S_s, data_s) cut from the side-by-side sensitivities
        (m, 5 N, n) and spectra (m, 5 N, 5 N): its rows and its five outputs, J_s in the
        joint vector's columns (:func:`bayeslat.inference.grid_bounds.grid_corrected`)."""
        return [(J[:ms, 5 * s:5 * s + 5], S[:ms, 5 * s:5 * s + 5, 5 * s:5 * s + 5], seg.data)
                for s, (ms, seg) in enumerate(zip(self._m, self.segments))]

    def segment_blocks(self, jacobians, spectra) -> list:
        """(J_s, S_s, data_s) of each segment from its own sensitivities (m_s, 5, n_s) in
        its own columns and spectra, J_s placed in the joint vector's columns."""
        out = []
        for s, (Js, Ss, seg) in enumerate(zip(jacobians, spectra, self.segments)):
            J = np.zeros(Js.shape[:2] + (self.n,), complex)
            J[..., self.segment_columns(s)] = Js[..., :len(self.segment_columns(s))]
            out.append((J, Ss, seg.data))
        return out

    @property
    def n_frequencies(self) -> int:
        """The frequencies of all segments (the entries of :meth:`per_frequency_loglike`)."""
        return int(sum(self._m))

    def stacked_spectra(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """omega (sum m_s,), output spectra Z (sum m_s, 5) and input spectra U of every
        segment one after the other (the order of :meth:`per_frequency_loglike`)."""
        return tuple(np.concatenate([getattr(seg.data, key) for seg in self.segments])
                     for key in ("omega", "Z", "U"))

    def profile_log_det(self, S: np.ndarray) -> float:
        """sum_s (m_s/m) ln det S_s: the profiled objective -ln p / m of the joint fit (up
        to constants), m the rows of the side-by-side layout."""
        m = self.data.m
        return float(sum(ms / m * seg.profile_log_det(Ss) for ms, seg, Ss in
                         zip(self._m, self.segments, self.blocks(S))))


def fit_joint(joint: JointLikelihood, start: np.ndarray | None = None, **fit_options
              ) -> FitResult:
    """The white-noise MLE of several segments (:func:`bayeslat.inference.mle.fit`), from
    the stacked equation-error start unless ``start`` is given (turbulence in the noise
    model: :func:`bayeslat.inference.estimate.estimate`)."""
    if fit_options.get("coloured"):
        raise ModelError("coloured-residual bounds are not offered for fits of several "
                         "maneuvers (the residual correlation across frequencies is per "
                         "segment)")
    return fit(joint, equation_error_start_of(joint) if start is None else start,
               **fit_options)


def equation_error_start_of(likelihood) -> np.ndarray:
    """The equation-error start (:func:`bayeslat.inference.mle.equation_error_start`) of
    one segment's likelihood or of a joint one (the segments' equations stacked)."""
    segments = (likelihood.segments if isinstance(likelihood, JointLikelihood)
                else (likelihood,))
    theta = likelihood.theta0.copy()
    theta[:likelihood.n_model] = equation_error_values(segments)
    return theta


def estimate_segments(segments: Sequence[Likelihood], **fit_options
                      ) -> tuple[JointLikelihood, FitResult]:
    """The Python API of several maneuvers: per-segment likelihoods in, the joint likelihood
    and its white-noise MLE out (see :func:`fit_joint`)."""
    joint = JointLikelihood(segments)
    return joint, fit_joint(joint, **fit_options)


def joint_fit_json(result: FitResult, joint: JointLikelihood) -> dict:
    """FIT.json of a joint fit: the shared keys of a one-maneuver FIT.json (``parameters``
    holds the shared derivatives and every segment's prefixed nuisance), and ``segments``
    listing each maneuver with its data, airplane, nuisance values and noise covariance."""
    names = list(result.names)
    params = result.as_dict()
    segments = []
    state = result.noise_state
    for s, (label, seg, S) in enumerate(zip(joint.labels, joint.segments,
                                            joint.blocks(result.noise_covariance))):
        own = [names[i] for i in joint.segment_columns(s)[joint.n_model:]]
        theta_s = joint.segment_theta(result.values, s)
        if state is None or not state.channels:
            log_likelihood = seg.per_frequency_loglike(theta_s, S).sum()
        else:
            P = ProcessNoiseLikelihood(seg, state.channels)
            log_likelihood = P.loglike(P.pack(theta_s, state.segments[s]))
        segments.append({
            "label": label,
            "source": seg.data.source,
            "duration_s": float(seg.data.duration),
            "aircraft": seg.model.aircraft.name,
            "airspeed_m_s": float(seg.model.constants.U),
            **data_json(seg),
            "nuisance": {n.split(".", 1)[1]: params[n] for n in own},
            "noise_covariance": np.real(S).tolist(),
            "log_likelihood": float(log_likelihood),
            "aileron_sign": aileron_sign(seg.data),
        })
    aircraft = list(dict.fromkeys(seg.model.aircraft.name for seg in joint.segments))
    return {
        "model": joint.model.case,
        "aircraft": ", ".join(aircraft),
        "n_frequencies": int(sum(seg.data.m for seg in joint.segments)),
        "noise_per_segment": True,
        "segments": segments,
        **result_json(result, joint.output_names, joint.model),
        "source": [seg.data.source for seg in joint.segments],
    }

