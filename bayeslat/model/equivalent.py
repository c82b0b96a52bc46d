"""Equivalent aileron derivatives (the paper's Eqs. 17-19).

A model without the time lags (case II) or without the vortex system at all (case III)
absorbs the steady aileron-vortex terms into its aileron derivatives. With the constants
k8 = S_v/S, k9 = (S_t/S)(ybar_t/b), k10 = (S_v/S)(z_v/b), k11 = (S_v/S)(l_v/b) of the
lateral equations (docs/model.md section 4) the true equivalents are (Eq. 18)

    C''yda = Cyda - k8 a_v (dsig/dda)_ss
    C''lda = Clda - k10 a_v (dsig/dda)_ss - k9 a_t (deps/dalpha)_l,ss alpha_delta
    C''nda = Cnda + k11 a_v (dsig/dda)_ss

and a case III estimate IS an estimate of them, while a case II estimate becomes one
after adding the same offsets (case II and III are one model reparametrised). The
offsets are read off the model itself: the aileron column of the case II coefficient
matrix minus the case III one, so they can never disagree with what the model does.
"""

from __future__ import annotations

import numpy as np

from bayeslat.model.lateral import LateralModel

AILERON_DERIVATIVES = ("Cyda", "Clda", "Cnda")


def aileron_offsets(aircraft, forms=None) -> dict[str, float]:
    """C'' - C for Cyda, Clda, Cnda: the steady aileron-vortex terms (Eq. 18)."""
    case2 = LateralModel(aircraft, "II", forms=forms)
    case3 = LateralModel(aircraft, "III")
    omega = np.array([1.0])
    du = (case2.state_equation(case2.theta0, omega).Cu[0, :, 1]
          - case3.state_equation(case3.theta0, omega).Cu[0, :, 1])
    return dict(zip(AILERON_DERIVATIVES, np.real(du).tolist()))


def equivalent_derivatives(aircraft, forms=None) -> dict[str, float]:
    """The true equivalent aileron derivatives C''yda, C''lda, C''nda (Eq. 18)."""
    model = LateralModel(aircraft, "III")
    offsets = aileron_offsets(model.aircraft, forms)
    return {n: model.aircraft.derivatives[n] + offsets[n] for n in AILERON_DERIVATIVES}


def as_equivalent(estimates: dict[str, float], case: str, offsets: dict[str, float]) -> dict[str, float]:
    """Aileron estimates of a case as equivalent derivatives (case II: add the offsets)."""
    if case == "III":
        return {n: estimates[n] for n in AILERON_DERIVATIVES}
    if case == "II":
        return {n: estimates[n] + offsets[n] for n in AILERON_DERIVATIVES}
    raise ValueError(f"equivalent derivatives compare cases II and III, not {case}")
