"""The transfer from unmeasured disturbances (gusts, process noise) to the outputs."""

import numpy as np
import pytest

from bayeslat.model.lateral import LateralModel
from bayeslat.names import DISTURBANCES

OMEGA = np.array([0.3, 1.1, 2.5, 6.0])


def _dense_reference(model, theta, channels):
    """G from the dense state-space matrices: a gust's column is the aerodynamic part
    of A's column of that state, Q Cx[:, c] = (s M - F_kin - A)[:3, c]."""
    ss = model.matrices(theta, OMEGA)
    A, C, Cd, D = ss.A[0], ss.C[0], ss.Cd[0], ss.D[0]
    s = 1j * OMEGA[:, None, None]
    kin = s * model.M - model.F_kin
    k = model.constants
    gain = k.qbar * k.S / (k.mass * k.g)
    G = []
    for name in channels:
        state, kind = name.split("_")
        c = ("beta", "p", "r").index(state)
        b = np.zeros((OMEGA.size, 4), complex)
        d = np.zeros((OMEGA.size, 5), complex)
        if kind == "gust":
            b[:, :3] = (kin - A)[:, :3, c]
            if state == "beta":
                d[:, 0] = 1.0
            if model.ay == "side_force":
                d[:, 4] = gain * b[:, 0] / model.Q[0]
        else:
            b[:, c] = 1.0
        X = np.linalg.solve(A, b[..., None])
        G.append(((C + s * Cd) @ X)[..., 0] + d)
    return np.stack(G, axis=-1)


@pytest.mark.parametrize("case, ay", [("III", "side_force"), ("I", "side_force"),
                                      ("II", "kinematic")])
def test_disturbance_transfer_matches_dense_state_space(case, ay):
    model = LateralModel("navion-sweep30", case, ay=ay)
    theta = model.theta0
    U = np.ones((OMEGA.size, 2))
    Y, _, _, G, _ = model.response_and_disturbances(theta, OMEGA, U, None, DISTURBANCES)
    np.testing.assert_allclose(G, _dense_reference(model, theta, DISTURBANCES), rtol=1e-10,
                               atol=1e-14)
    # the control inputs' response is unchanged by the extra columns
    np.testing.assert_allclose(Y, model.response(theta, OMEGA, U), rtol=1e-13)


def test_disturbance_sensitivities_match_finite_differences():
    model = LateralModel("navion-sweep30", "I")
    theta = model.theta0
    U = np.ones((OMEGA.size, 2))
    channels = ("beta_gust", "r_process")
    _, _, _, G, dG = model.response_and_disturbances(theta, OMEGA, U, None, channels,
                                                      jacobian=True)
    h = 1e-6
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = h
        Gp = model.response_and_disturbances(theta + e, OMEGA, U, None, channels)[3]
        Gm = model.response_and_disturbances(theta - e, OMEGA, U, None, channels)[3]
        fd = (Gp - Gm) / (2 * h)
        np.testing.assert_allclose(dG[..., i], fd, atol=1e-6 * np.abs(fd).max() + 1e-12)


def test_unknown_disturbance_is_refused():
    from bayeslat.errors import ModelError

    model = LateralModel("navion", "III")
    with pytest.raises(ModelError, match="q_gust"):
        model.response_and_disturbances(model.theta0, OMEGA, np.ones((4, 2)), None, ("q_gust",))
