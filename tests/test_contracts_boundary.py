"""The boundary term of a record that does not end at trim, on a grid that is not natural.

On omega = 2 pi k / T the factor e^{-j omega T} is 1, and on grids where omega T is a
multiple of pi it is +-1: a sign error in its exponent is invisible there. These tests
use a uniform 0.15 rad/s grid on a 10 s record (omega T = 1.5 k: e^{-j omega T} complex
at nearly every point) and a maneuver cut while the airplane is still moving.

Two independent checks:

- integration by parts: the finite Fourier transform of a time history's derivative is
  j omega X + x(T) e^{-j omega T} - x(0); the derivative comes from the simulator's own
  state equations x' = A x + B u, so the identity is checked on transforms of two
  different time histories, and the likelihood's boundary term must equal
  FT(x') - j omega FT(x);
- noise-free recovery: the MLE with the "ends" boundary parameters recovers the true
  derivatives and both end states of the simulated record.
"""

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.data.fourier import fourier_transform, uniform_grid
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.inputs import make_input
from bayeslat.sim.simulate import simulate, simulate_flight, state_space

AIRCRAFT = "navion-sweep30"
STEP = 0.15
BAND = (0.15, 9.0)


def cut_record(dt=0.005, T=10.0, x0=(0.01, -0.02, 0.015, 0.03)):
    """A doublet record starting off trim and cut 2 s after the aileron doublet ends."""
    ac = load_aircraft(AIRCRAFT)
    t = dt * np.arange(int(round(T / dt)) + 1)
    u = make_input("doublet", t)
    z = simulate(ac, t, u, case="III", x0=np.array(x0))
    return ac, t, u, z


def test_grid_phase_is_complex_and_record_ends_off_trim():
    _, t, _, z = cut_record()
    omega = uniform_grid(BAND, STEP)
    phase = np.exp(-1j * omega * t[-1])
    assert np.mean(np.abs(phase.imag) > 0.1) > 0.9    # complex nearly everywhere
    assert np.min(np.abs(z[-1, :4])) > 1e-3           # every state far from trim at T


def test_transform_of_the_derivative_is_j_omega_X_plus_the_boundary_term():
    ac, t, u, z = cut_record()
    ss = state_space(ac)
    x = z[:, :4]
    xdot = x @ ss.A.T + u @ ss.B.T                    # the simulator's state equations
    omega = uniform_grid(BAND, STEP)
    X = fourier_transform(t, x, omega)
    Xdot = fourier_transform(t, xdot, omega)
    T = t[-1]
    boundary = x[-1][None] * np.exp(-1j * omega * T)[:, None] - x[0][None]
    lhs = Xdot
    rhs = 1j * omega[:, None] * X + boundary
    scale = np.max(np.abs(boundary), axis=0)
    # x' = A x + B u has kinks where the input ramps switch, which the spline transform
    # resolves to O(dt^2): ~4e-3 of the boundary term at 9 rad/s on 0.005 s samples
    tol = 1e-2 * scale
    assert np.all(np.max(np.abs(lhs - rhs), axis=0) <= tol)
    # the flipped exponent misses by 2 |x(T)| |sin(omega T)|: far outside that tolerance
    flipped = 1j * omega[:, None] * X + x[-1][None] * np.exp(1j * omega * T)[:, None] - x[0][None]
    miss = np.max(np.abs(lhs - flipped), axis=0)
    assert np.all(miss > 1.5 * np.abs(x[-1])) and np.all(miss > 10 * tol)


def test_likelihood_boundary_term_equals_transform_of_derivative_minus_j_omega_X():
    ac, t, u, z = cut_record()
    ss = state_space(ac)
    x = z[:, :4]
    xdot = x @ ss.A.T + u @ ss.B.T
    data = simulate_flight(ac, input="doublet", case="III", duration=10.0, dt=0.005)
    # the same maneuver started from trim: simulate_flight gives x(0) = 0; shift it here
    data = type(data)(t=t, outputs=z, inputs=u, metadata=data.metadata, source="cut record")
    fdata = FrequencyData.from_flight(data, BAND, step=STEP)
    assert not fdata.natural
    model = LateralModel(ac, "III")
    L = Likelihood(model, fdata)
    assert L.boundary == "ends"
    omega = fdata.omega
    dx_ref = fourier_transform(t, xdot, omega) - 1j * omega[:, None] * fourier_transform(t, x, omega)
    theta = np.concatenate([model.theta0, x[0], x[-1]])
    Y_likelihood = fdata.Z - L.residuals(theta)
    Y_ref = model.response(model.theta0, omega, fdata.U, dx_ref)
    scale = np.max(np.abs(Y_ref), axis=0)
    assert np.all(np.max(np.abs(Y_likelihood - Y_ref), axis=0) <= 2e-3 * scale)
    # and the measured spectra themselves agree with it (noise-free data, true theta)
    assert np.all(np.max(np.abs(fdata.Z - Y_ref), axis=0) <= 1e-3 * scale)


def test_sensitivities_of_the_end_states_match_finite_differences():
    ac = load_aircraft(AIRCRAFT)
    data = simulate_flight(ac, input="doublet", case="III", duration=10.0, dt=0.02)
    fdata = FrequencyData.from_flight(data, BAND, step=STEP)
    model = LateralModel(ac, "III")
    L = Likelihood(model, fdata)
    theta = np.concatenate([model.theta0, [0.01, -0.02, 0.005, 0.03],
                            data.outputs[-1, :4] + 0.004])
    _, J = L.residuals_and_jacobian(theta)
    h = 1e-6
    for i in range(L.n_model, L.n):
        e = np.zeros(L.n)
        e[i] = h
        fd = -(L.residuals(theta + e) - L.residuals(theta - e)) / (2 * h)
        assert np.max(np.abs(fd - J[..., i])) <= 1e-7 * np.max(np.abs(J[..., i])), L.names[i]


@pytest.mark.parametrize("dt", [0.02, 0.01])
def test_noise_free_cut_record_recovers_derivatives_and_end_states(dt):
    ac = load_aircraft(AIRCRAFT)
    data = simulate_flight(ac, input="doublet", case="III", duration=10.0, dt=dt)
    assert np.min(np.abs(data.outputs[-1, :4])) > 5e-3      # cut mid-motion
    fdata = FrequencyData.from_flight(data, BAND, step=STEP)
    model = LateralModel(ac, "III")
    L = Likelihood(model, fdata)
    assert L.boundary == "ends" and not fdata.natural
    start = np.concatenate([model.theta0 * 1.2 + 0.01, np.zeros(8)])
    result = fit(L, start)
    assert result.converged
    truth = np.concatenate([model.theta0, data.outputs[0, :4], data.outputs[-1, :4]])
    # noise-free: only the Fourier transform's O(dt^4) error separates estimate and truth
    np.testing.assert_allclose(result.values[:L.n_model], truth[:L.n_model],
                               rtol=2e-4, atol=2e-6)
    np.testing.assert_allclose(result.values[L.n_model:], truth[L.n_model:],
                               rtol=0, atol=2e-6 + 1e-4 * np.max(np.abs(truth[L.n_model:])))
