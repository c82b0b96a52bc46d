"""The loop on several maneuvers: each maneuver's view of a joint fit, and their analyses.

A fit of the loop on several maneuvers is one fit of their joint likelihood
(:class:`~bayeslat.inference.joint.JointLikelihood`: derivatives and effect parameters
shared, boundary nuisance and noise model per maneuver), so the score tests, the
likelihood ratios, the equivalence of candidates and the backward check all see the
evidence of every maneuver at once. What is tested per maneuver is the residual: the
residuals of different maneuvers are independent records, each with its own grid,
band, noise model and time axis, so each is analysed on its own
(:func:`bayeslat.loop.residual_tests.analyse_residuals` of :func:`segment_state`) at
level alpha / N (Bonferroni over the N maneuvers, which keeps the family-wise level of
the joint verdict at alpha), and :class:`JointAnalysis` holds them together: structure
left in any maneuver is structure left.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bayeslat.inference.joint import JointLikelihood
from bayeslat.inference.mle import FitResult
from bayeslat.inference.process_noise import JointNoiseState
from bayeslat.loop.residual_tests import Band, ResidualAnalysis, analyse_residuals
from bayeslat.loop.selection import FitState


def segment_result(result: FitResult, joint: JointLikelihood, s: int) -> FitResult:
    """Segment ``s``'s part of a joint fit: its parameters (shared, then its own nuisance
    under their one-maneuver names), their bounds and covariance, its noise covariance
    block and noise model."""
    cols = joint.segment_columns(s)
    block = np.ix_(cols, cols)
    state = result.noise_state
    limits = result.limits
    return replace(
        result, names=joint.segments[s].names, values=result.values[cols],
        crb=result.crb[cols], covariance=result.covariance[block],
        correlation=result.correlation[block],
        noise_covariance=joint.blocks(result.noise_covariance)[s],
        crb_coloured=None if result.crb_coloured is None else result.crb_coloured[cols],
        recommended=None if result.recommended is None else result.recommended[cols],
        noise_state=state.segments[s] if isinstance(state, JointNoiseState) else state,
        limits=None if limits is None else (limits[0][cols], limits[1][cols]),
        information={})


def segment_state(state: FitState, s: int) -> FitState:
    """Maneuver ``s``'s view of a joint fit: its effects, its model at the estimates (its
    own flight condition), its own likelihood and :func:`segment_result`."""
    joint = state.likelihood
    seg = joint.segments[s]
    result = segment_result(state.result, joint, s)
    fitted = seg.model.with_parameters(**{n: result.value(n) for n in seg.model.param_names})
    return FitState(state.effects, fitted, seg, result)


def segment_states(state: FitState) -> tuple[FitState, ...]:
    """Every maneuver's :func:`segment_state` (the state itself for one maneuver)."""
    if not state.joint:
        return (state,)
    return tuple(segment_state(state, s) for s in range(len(state.likelihood.segments)))


@dataclass(frozen=True)
class JointAnalysis:
    """The residual analyses of the maneuvers of a joint fit, each at alpha / N (module
    docstring), with the interface of one :class:`ResidualAnalysis` that the loop reads."""

    labels: tuple[str, ...]
    parts: tuple[ResidualAnalysis, ...]

    @property
    def structured(self) -> bool:
        return any(p.structured for p in self.parts)

    @property
    def anything_left(self) -> bool:
        return any(p.anything_left for p in self.parts)

    @property
    def bands(self) -> tuple[Band, ...]:
        return tuple(b for p in self.parts for b in p.bands)

    def unexplained(self) -> list[dict]:
        """Every maneuver's :meth:`ResidualAnalysis.unexplained`, each entry with its
        ``segment`` label."""
        return [{"segment": label, **entry} for label, p in zip(self.labels, self.parts)
                for entry in p.unexplained()]

    def rms_by_output(self) -> dict:
        """{label: {output: frequency-domain residual RMS}}."""
        return {label: p.rms_by_output() for label, p in zip(self.labels, self.parts)}

    def as_dict(self) -> dict:
        return {"segments": {label: p.as_dict() for label, p in zip(self.labels, self.parts)},
                "structured": self.structured}


def analyse(state: FitState, alpha: float) -> ResidualAnalysis | JointAnalysis:
    """The residual analysis of a loop fit against its own noise model's spectrum: of one
    maneuver, or of each maneuver of a joint fit at alpha / N (module docstring)."""
    states = segment_states(state)
    level = alpha / len(states)
    parts = tuple(analyse_residuals(s.likelihood, s.result, alpha=level,
                                    spectra=s.spectra if s.coloured else None)
                  for s in states)
    if not state.joint:
        return parts[0]
    return JointAnalysis(tuple(state.likelihood.labels), parts)

