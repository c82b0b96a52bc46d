"""Equivalent and competing candidates: effects the data cannot tell apart, and why.

Two candidates are *equivalent* at a fit when their tangent subspaces coincide: the
columns dY/d(effect parameters) at the effect's null, over all frequencies and outputs,
whitened by the fit's noise model (C_k^{-1} J_k with C_k C_k^H = S_k, real and imaginary
parts stacked), with the columns of the model's own parameters (boundary nuisance
included) projected out, span the same space up to a largest principal angle of
:data:`EQUIVALENT_ANGLE` (:func:`scipy.linalg.subspace_angles`). Such effects are
reparametrisations of one another given the free parameters (a vane at (x, z) and an
accelerometer at (-x, -z) when every side-force derivative is free): no maneuver
separates them, only knowledge from outside the data does. The loop accepts an
equivalent group as one, adding its first member in catalogue order.

Two refits that are not equivalent but reach likelihoods within the noise of each other
(|2 dlnL difference| below the acceptance threshold, or Vuong's |z| below its two-sided
quantile) are *competing*. Either kind of member is reported with what it does to every
derivative: the refit's value minus the value in the model it was added to, and that
change in the refit's bounds.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import subspace_angles

from bayeslat.loop.selection import (Candidate, FitState, effect_estimate, finite_or_none,
                                     null_sensitivities)
from bayeslat.model.effects import SENSOR_KEYS
from bayeslat.model.pieces import Piece
from bayeslat.names import DERIVATIVE_NAMES

#: largest principal angle (rad) below which two tangent subspaces coincide
EQUIVALENT_ANGLE = 1e-6
#: relative singular value below which a whitened column direction is not informative
_RANK_TOL = 1e-10


def effect_tangent(state: FitState, effect: Piece) -> np.ndarray:
    """The effect's whitened sensitivities at ``state`` with the model's own parameters'
    projected out: (2 m n_out, k) real, k the effect's parameters (module docstring)."""
    _, _, J, own = null_sensitivities(state, effect)
    W = np.linalg.solve(np.linalg.cholesky(state.spectra), J)
    X = np.concatenate([W.real, W.imag], axis=0).reshape(-1, J.shape[2])
    rest = [i for i in range(X.shape[1]) if i not in own]
    B = X[:, rest]
    norms = np.linalg.norm(B, axis=0)
    B = B[:, norms > 0] / norms[norms > 0]
    U, s, _ = np.linalg.svd(B, full_matrices=False)
    U = U[:, s > _RANK_TOL * s.max()] if s.size else U[:, :0]
    E = X[:, own]
    return E - U @ (U.T @ E)


def largest_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The largest principal angle (rad) between the spans of ``a`` and ``b``; pi/2 when
    their dimensions differ (the subspaces cannot coincide)."""
    if a.shape[1] != b.shape[1]:
        return float(np.pi / 2)
    return float(np.max(subspace_angles(a, b)))


def equivalence_classes(names: list[str], tangents: dict[str, np.ndarray]
                        ) -> dict[str, tuple[str, ...]]:
    """Each name -> the names whose tangent subspaces coincide with its own (itself
    included), in the order of ``names`` (the catalogue's)."""
    classes: dict[str, tuple[str, ...]] = {}
    for i, name in enumerate(names):
        if name in classes:
            continue
        members = [name] + [other for other in names[i + 1:] if other not in classes and
                            largest_angle(tangents[name], tangents[other]) < EQUIVALENT_ANGLE]
        for member in members:
            classes[member] = tuple(members)
    return classes


def derivative_changes(trial: FitState, state: FitState) -> dict[str, dict]:
    """Every derivative free in both fits: the refit's value minus ``state``'s (``change``)
    and that change in the refit's bound (``in_bounds``)."""
    out = {}
    for name in DERIVATIVE_NAMES:
        if name not in trial.result.names or name not in state.result.names:
            continue
        change = trial.result.value(name) - state.result.value(name)
        bound = trial.result.bound(name)
        out[name] = {"change": change,
                     "in_bounds": finite_or_none(change / bound) if bound > 0 else None}
    return out


def member_report(rec: Candidate, trial: FitState, state: FitState, effect: Piece) -> dict:
    """One member of a group: effect, parameters [value, bound], its LR and what it does
    to every derivative."""
    return {"effect": rec.effect,
            "parameters": {k: [v, finite_or_none(c)]
                           for k, (v, c) in effect_estimate(trial.result, effect).items()},
            "lr_statistic": rec.lr_statistic,
            "delta_log_likelihood": rec.delta_log_likelihood,
            "derivative_changes": derivative_changes(trial, state)}


def separation(names: tuple[str, ...]) -> str:
    """What would separate the equivalent effects ``names`` (the data cannot)."""
    declarable = []
    for name in names:
        keys = [k for k, (effect, _) in SENSOR_KEYS.items() if effect == name]
        if keys:
            declarable.append(f"{name} ({', '.join(keys)})")
    if declarable:
        return ("declare " + " or ".join(declarable) + " in the airplane file's [sensors] "
                "table")
    return "no maneuver separates them: hold one of them fixed from knowledge outside the data"
