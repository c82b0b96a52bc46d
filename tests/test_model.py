"""The frequency-domain lateral model: published modes, batching, output forms."""

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.errors import ModelError
from bayeslat.model.lateral import LateralModel


def _modes(model):
    eig = model.eigenvalues()
    real = np.sort(eig[np.abs(eig.imag) < 1e-9].real)
    return real[0], eig[eig.imag > 1e-9][0], real[1]


def test_navion_modes_match_nelson():
    # Nelson, Flight Stability and Automatic Control, 2nd ed., Example 5.2 (App. B data):
    # roll -8.435, Dutch roll -0.487 +/- 2.335j, spiral -0.0088 1/s.
    roll, dutch, spiral = _modes(LateralModel("navion"))
    assert roll == pytest.approx(-8.435, rel=0.02)
    assert dutch.real == pytest.approx(-0.487, rel=0.02)
    assert dutch.imag == pytest.approx(2.335, rel=0.02)
    # The spiral root is a near-cancellation (~ Lb Nr - Lr Nb): from the non-dimensional
    # App. B derivatives it comes out -0.0082, 2.4 % from the -0.008 asserted here and
    # 7 % from Nelson's -0.0088, which he computed with Nb = 4.49 (qSb Cnb/Iz = 4.55).
    assert spiral == pytest.approx(-0.008, rel=0.03)
    # With Nelson's own rounded dimensional Nb and Yb the model gives his spiral root.
    ac = load_aircraft("navion")
    k = ac.constants()
    nelson = ac.with_derivatives(Cnb=4.49 / k.k5, Cyb=-45.72 * 0.3048 / k.U / k.k1)
    roll, dutch, spiral = _modes(LateralModel(nelson))
    assert spiral == pytest.approx(-0.0088, rel=0.02)
    assert dutch == pytest.approx(-0.487 + 2.335j, rel=0.02)


def test_batched_predict_equals_single_calls():
    model = LateralModel("navion-sweep30")
    omega = np.linspace(0.1, 10.0, 200)
    rng = np.random.default_rng(1)
    theta = model.theta0 * (1 + 0.2 * rng.standard_normal((64, model.theta0.size)))
    batched = model.predict(theta, omega)
    assert batched.shape == (64, 200, 5, 2)
    single = np.stack([model.predict(th, omega) for th in theta])
    np.testing.assert_allclose(batched, single, rtol=1e-13, atol=0)


def test_kinematic_and_side_force_ay_agree():
    # Same physics: beta' obeys its equation, so (U/g)(beta' + r) - phi = qS CY/(mg).
    omega = np.logspace(-1, 1, 50)
    ac = load_aircraft("navion").with_values(alpha0=0.05, theta0=0.03, Ixz=50.0)
    a = LateralModel(ac, ay="side_force")
    b = LateralModel(ac, ay="kinematic")
    np.testing.assert_allclose(a.predict(a.theta0, omega), b.predict(b.theta0, omega),
                               rtol=1e-10, atol=1e-12)


def test_quasi_steady_matches_hand_written_state_space():
    # An independent 4x4 build from the paper's k1..k7 (alpha0 = theta0 = Ixz = 0).
    ac = load_aircraft("navion")
    k, d = ac.constants(), ac.derivatives
    F = np.array([[k.k1 * d["Cyb"], k.k2 * d["Cyp"], k.k2 * d["Cyr"] - 1, k.k7],
                  [k.k3 * d["Clb"], k.k4 * d["Clp"], k.k4 * d["Clr"], 0],
                  [k.k5 * d["Cnb"], k.k6 * d["Cnp"], k.k6 * d["Cnr"], 0],
                  [0, 1, 0, 0]])
    G = np.array([[k.k1 * d["Cydr"], k.k1 * d["Cyda"]], [k.k3 * d["Cldr"], k.k3 * d["Clda"]],
                  [k.k5 * d["Cndr"], k.k5 * d["Cnda"]], [0, 0]])
    omega = np.array([0.3, 1.0, 2.35, 7.0])
    model = LateralModel(ac, ay="kinematic")
    H = model.predict(model.theta0, omega)
    for i, w in enumerate(omega):
        X = np.linalg.solve(1j * w * np.eye(4) - F, G)
        Cay = np.array([1j * w / k.k7, 0, 1 / k.k7, -1])
        np.testing.assert_allclose(H[i, :4], X, rtol=1e-12)
        np.testing.assert_allclose(H[i, 4], Cay @ X, rtol=1e-12)


def test_parameters_named_free_fixed_bounded():
    model = LateralModel("navion-sweep30")
    assert "Cyr" not in model.param_names and len(model.param_names) == 14
    lo, hi = model.parameter_set.bounds
    assert np.all(lo < model.theta0) and np.all(model.theta0 < hi)
    moved = model.with_parameters(Clp={"value": -0.5, "free": False})
    assert "Clp" not in moved.param_names and "Clp" in model.param_names
    with pytest.raises(ModelError, match="Cxx"):
        model.with_parameters(Cxx=1.0)
    with pytest.raises(ModelError, match="14 free"):
        model.predict(np.zeros(3), np.ones(2))


def test_response_jacobian_matches_finite_differences():
    """dY/dtheta and dY/dDx of ``response`` against central differences of Y itself,
    with a boundary term, both ay forms and system and output pieces in the model."""
    from bayeslat.model.effects import compose, make_effect

    rng = np.random.default_rng(3)
    omega = np.array([0.5, 2.0, 7.0])
    U = rng.standard_normal((3, 2)) + 1j * rng.standard_normal((3, 2))
    dx = 0.1 * (rng.standard_normal((3, 4)) + 1j * rng.standard_normal((3, 4)))
    for ay in ("side_force", "kinematic"):
        base = LateralModel("navion", ay=ay)
        effects = [make_effect(n, base.aircraft) for n in
                   ("vane_position:beta", "accelerometer_position:ay", "sensor_delay:r",
                    "input_delay:da", "drift:p")]
        model = compose(base, effects)
        th = model.theta0 + 0.01 * rng.standard_normal(model.theta0.size)
        Y, dY, dYx = model.response(th, omega, U, dx, duration=12.0, jacobian=True)
        np.testing.assert_allclose(Y, model.response(th, omega, U, dx, duration=12.0),
                                   rtol=1e-13)
        h = 1e-6
        for i in range(th.size):
            e = np.zeros_like(th)
            e[i] = h
            fd = (model.response(th + e, omega, U, dx, duration=12.0)
                  - model.response(th - e, omega, U, dx, duration=12.0)) / (2 * h)
            np.testing.assert_allclose(dY[..., i], fd, atol=1e-6 * np.abs(fd).max() + 1e-12)
        for k in range(4):
            e = np.zeros(4)
            e[k] = 1.0
            diff = (model.response(th, omega, U, dx + e, duration=12.0)
                    - model.response(th, omega, U, dx, duration=12.0))   # Y is linear in Dx
            np.testing.assert_allclose(dYx[..., k], diff, atol=1e-10)
