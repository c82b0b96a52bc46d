"""The time-domain simulator (an independent implementation) against the frequency model.

Each input is applied alone; the simulated outputs are Fourier transformed (exact
transform of the cubic-spline interpolant) and compared with ``model.response`` including the record's boundary
term Dx = x(T) e^{-jwT} - x(0). Error measure: per output, the largest deviation over
the 0.1-10 rad/s band relative to that output's largest response in the band.
The simulator holds inputs linear between samples, so their exact transform is that of
the piecewise-linear interpolant (``method="linear"``). a_y carries the input's kinks
(feed-through of Cydr dr), which the spline transform of its samples resolves only to
O(dt^2): on 0.02 s samples that alone costs ~1e-3 at 10 rad/s, so the records here are
sampled at 0.01 s (the simulation itself is exact on any grid).
"""

import math

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from bayeslat.data.fourier import fourier_transform
from bayeslat.sim.inputs import make_input
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate

OMEGA = np.linspace(0.1, 10.0, 120)


def band_error(model, t, u, z):
    """Largest relative deviation of the simulated spectra from the model, per output."""
    T = t[-1] - t[0]
    U = fourier_transform(t, u, OMEGA, method="linear")
    Z = fourier_transform(t, z, OMEGA)
    dx = z[-1, :4][None] * np.exp(-1j * OMEGA * T)[:, None] - z[0, :4][None]
    Y = model.response(model.theta0, OMEGA, U, dx)
    return np.max(np.abs(Z - Y), axis=0) / np.max(np.abs(Y), axis=0)


def single_input(form, t, which):
    u = make_input(form, t)
    keep = np.zeros((1, 2))
    keep[0, which] = 1.0
    if not np.any(u[:, which]):
        pytest.skip(f"form {form} does not move input {which}")
    return u * keep


@pytest.mark.parametrize("form", ["paper", "3211", "multisine"])
@pytest.mark.parametrize("which", [0, 1], ids=["rudder", "aileron"])
@pytest.mark.parametrize("ay", ["side_force", "kinematic"])
@pytest.mark.parametrize("condition", ["paper", "general"])
def test_quasi_steady_time_domain_matches_frequency_domain(form, which, ay, condition):
    ac = load_aircraft("navion-sweep30")
    if condition == "general":  # trim alpha0, theta0 and inertia coupling
        ac = ac.with_values(alpha0=math.radians(4.0), theta0=math.radians(3.0), Ixz=120.0)
    t = np.arange(0, 30.0 + 1e-9, 0.01)
    u = single_input(form, t, which)
    z = simulate(ac, t, u, case="III", ay=ay)
    err = band_error(LateralModel(ac, "III", ay=ay), t, u, z)
    assert np.all(err <= 1e-3), err


def test_record_not_ending_at_trim_needs_the_boundary_term():
    # Cut the record while the airplane is still moving: the boundary term carries it.
    ac = load_aircraft("navion-sweep30")
    t_full = np.arange(0, 30.0 + 1e-9, 0.02)
    keep = t_full <= 6.0
    t, u = t_full[keep], make_input("doublet", t_full)[keep]
    z = simulate(ac, t, u, case="III")
    model = LateralModel(ac, "III")
    assert np.max(np.abs(z[-1, :4])) > 1e-3  # not at trim at the end
    assert np.all(band_error(model, t, u, z) <= 1e-3)
    U = fourier_transform(t, u, OMEGA)
    Z = fourier_transform(t, z, OMEGA)
    Y_no_boundary = model.response(model.theta0, OMEGA, U)
    rel = np.max(np.abs(Z - Y_no_boundary), axis=0) / np.max(np.abs(Y_no_boundary), axis=0)
    assert np.max(rel) > 1e-2


def _case_I_error(which, fin_buildup, substeps):
    # 120 s: the unsteady memory is not a finite state, so the record must end at trim.
    ac = load_aircraft("navion-sweep30")
    t = np.arange(0, 120.0 + 1e-9, 0.01)
    u = single_input("paper", t, which)
    z = simulate(ac, t, u, case="I", fin_buildup=fin_buildup, substeps=substeps)
    return band_error(LateralModel(ac, "I", fin_buildup=fin_buildup), t, u, z)


@pytest.mark.parametrize("fin_buildup", [False, True], ids=["lags", "lags+buildup"])
@pytest.mark.parametrize("which", [0, 1], ids=["rudder", "aileron"])
def test_case_I_duhamel_simulation_matches_frequency_domain(which, fin_buildup):
    # One sub-step per 0.01 s sample (h = 10 and 5 ms, extrapolated): the Duhamel march
    # costs O(n^2) in its steps (full memory of the 1/t^2 sidewash), 16x less than the
    # default 4 sub-steps, and its error is still far below the transform's: the band
    # errors agree with the default's to three digits (largest 7e-5, from a_y), 14x
    # inside the 1e-3 limit. The default sub-steps are the slow test below.
    err = _case_I_error(which, fin_buildup, substeps=1)
    assert np.all(err <= 1e-3), err


@pytest.mark.slow
@pytest.mark.parametrize("fin_buildup", [False, True], ids=["lags", "lags+buildup"])
@pytest.mark.parametrize("which", [0, 1], ids=["rudder", "aileron"])
def test_case_I_duhamel_simulation_matches_frequency_domain_default_substeps(which, fin_buildup):
    err = _case_I_error(which, fin_buildup, substeps=4)
    assert np.all(err <= 1e-3), err


def test_case_II_time_domain_matches_frequency_domain():
    ac = load_aircraft("navion-sweep30")
    t = np.arange(0, 60.0 + 1e-9, 0.01)
    u = make_input("paper", t)
    z = simulate(ac, t, u, case="II")
    assert np.all(band_error(LateralModel(ac, "II"), t, u, z) <= 1e-3)
