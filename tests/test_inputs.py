"""Input forms: zero start, quiet tail, zero-mean doublets, disjoint multisine harmonics."""

import numpy as np
import pytest

from bayeslat.errors import BayeslatError, ModelError
from bayeslat.sim.inputs import INPUT_FORMS, make_input, multisine_harmonics, relative_peak_factor

DT = 0.02
T = DT * np.arange(1501)  # 30 s


@pytest.mark.parametrize("form", sorted(INPUT_FORMS))
def test_form_starts_at_zero_and_ends_quiet(form):
    u = make_input(form, T)
    assert u.shape == (T.size, 2)
    assert np.all(u[0] == 0.0)
    tail = T > 20.0  # every default maneuver ends by 16 s
    assert np.all(u[tail] == 0.0)
    assert np.all(np.abs(u).max(axis=0) > 0.5 * np.deg2rad(3.0))
    assert np.all(np.abs(u) <= np.deg2rad(3.0) * (1 + 1e-12))


@pytest.mark.parametrize("kw", [{}, {"simultaneous": True}, {"first": "da", "width": 0.6}])
def test_doublet_has_zero_mean(kw):
    u = make_input("doublet", T, **kw)
    # Both ends are zero, so the trapezoidal area is the sum of the samples times dt.
    assert np.abs(u.sum(axis=0) * DT).max() < 1e-12
    assert np.abs(make_input("paper", T).sum(axis=0)).max() < 1e-12


def test_sequential_forms_deflect_one_input_at_a_time():
    for form in ("paper", "doublet", "3211"):
        u = make_input(form, T)
        assert not np.any((u[:, 0] != 0) & (u[:, 1] != 0)), form
    u = make_input("paper", T)
    assert np.flatnonzero(u[:, 1])[0] < np.flatnonzero(u[:, 0])[0]  # aileron first


def test_3211_pulse_widths():
    u = make_input("3211", T, unit=0.5, ramp=0.0, first="dr", amplitude_dr=1.0)[:, 0]
    # levels +1 for 1.5 s, -1 for 1 s, +1 for 0.5 s, -1 for 0.5 s, from t = 1 s
    expected = np.select(
        [(T > 1.0) & (T < 2.5), (T > 2.5) & (T < 3.5), (T > 3.5) & (T < 4.0), (T > 4.0) & (T < 4.5)],
        [1.0, -1.0, 1.0, -1.0], 0.0)
    interior = ~np.isin(np.round(T, 9), [1.0, 2.5, 3.5, 4.0, 4.5])
    np.testing.assert_array_equal(u[interior], expected[interior])


def test_multisine_harmonics_disjoint_and_in_band():
    period, start = 15.0, 1.0
    u = make_input("multisine", T, period=period, start=start)
    window = (T >= start - 1e-9) & (T < start + period - 1e-9)  # one period, 750 samples
    spectra = np.abs(np.fft.rfft(u[window], axis=0))
    omega = 2 * np.pi * np.arange(spectra.shape[0]) / period
    active = spectra > 1e-6 * spectra.max(axis=0)
    assert not np.any(active[:, 0] & active[:, 1])
    assert np.all((omega[active[:, 0] | active[:, 1]] >= 0.4) & (omega[active[:, 0] | active[:, 1]] <= 10.0))
    k_dr, k_da = multisine_harmonics(period, (0.4, 10.0))
    np.testing.assert_array_equal(np.flatnonzero(active[:, 0]), k_dr)
    np.testing.assert_array_equal(np.flatnonzero(active[:, 1]), k_da)
    # orthogonal over the period, and a low relative peak factor (Schroeder alone ~1.4)
    assert abs(u[window, 0] @ u[window, 1]) < 1e-10 * np.linalg.norm(u[window, 0]) * np.linalg.norm(u[window, 1])
    assert all(relative_peak_factor(u[window, j]) < 1.15 for j in range(2))


def test_multisine_starts_and_ends_at_zero_continuously():
    u = make_input("multisine", T)
    inside = (T >= 1.0) & (T <= 16.0)
    first, last = np.flatnonzero(inside)[[0, -1]]
    assert np.abs(u[first]).max() < 1e-12 and np.abs(u[last]).max() < 1e-12
    # no jump: the first sample inside is of the order of a slope times dt
    assert np.abs(u[first + 1]).max() < 0.2 * np.deg2rad(3.0)


def test_unknown_form_and_parameter_raise_model_error():
    with pytest.raises(ModelError, match="'sweep'.*paper, doublet, 3211, multisine"):
        make_input("sweep", T)
    with pytest.raises(BayeslatError, match="no parameter.*amplitude_x"):
        make_input("paper", T, amplitude_x=1.0)
    with pytest.raises(ModelError, match="record is only"):
        make_input("paper", T[:200])


def test_descriptions_name_every_form():
    assert set(INPUT_FORMS) == {"paper", "doublet", "3211", "multisine"}
    assert "reconstruction" in INPUT_FORMS["paper"]
