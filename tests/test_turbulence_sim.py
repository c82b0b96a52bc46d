"""Turbulence and process noise in the simulator, against independent references.

- The generated processes: their variance, lag covariances and averaged periodograms
  against sigma^2, the autocorrelations and the spectra Phi written out here (the
  periodogram of samples has the aliased spectrum sum_m Phi(omega + 2 pi m/dt), summed
  numerically), over fixed seeds, within a few Monte Carlo standard errors.
- The simulator's response to a known disturbance history against the frequency-domain
  model: Z(omega) = G(omega) D(omega) (+ the record's boundary term), with G from
  ``LateralModel.response_and_disturbances`` and D the exact transform of the
  piecewise-linear disturbance, as tests/test_time_vs_frequency.py does for the inputs.
- Seeds, zero sigma, metadata and the command line.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from bayeslat.aircraft import load_aircraft
from conftest import run_cli
from bayeslat.data.csv import read_csv
from bayeslat.data.fourier import fourier_transform
from bayeslat.errors import BayeslatError, ModelError
from bayeslat.model.lateral import LateralModel
from bayeslat.names import DISTURBANCES
from bayeslat.sim.simulate import simulate, simulate_flight
from bayeslat.sim.turbulence import Turbulence, histories

SWEEP = load_aircraft("navion-sweep30")
GENERAL = SWEEP.with_values(alpha0=math.radians(4.0), theta0=math.radians(3.0), Ixz=120.0)
OMEGA = np.linspace(0.1, 10.0, 120)


# ------------------------------------------------------------ the spectra, written out
def phi_dryden1(omega, sigma, tau):
    return sigma**2 * 2 * tau / (1 + (omega * tau) ** 2)


def phi_dryden2(omega, sigma, tau):
    x = omega * tau
    return sigma**2 * tau * (1 + 3 * x**2) / (1 + x**2) ** 2


def autocorrelation(spectrum, lag, sigma, tau):
    a = np.abs(lag) / tau
    if spectrum == "dryden1":
        return sigma**2 * np.exp(-a)
    return sigma**2 * np.exp(-a) * (1 - a / 2)


PHI = {"dryden1": phi_dryden1, "dryden2": phi_dryden2}


@pytest.mark.parametrize("spectrum", ["dryden1", "dryden2"])
def test_psd_is_the_written_out_spectrum_and_integrates_to_the_variance(spectrum):
    from scipy.integrate import quad

    spec = Turbulence("r_gust", 0.3, L=250.0, spectrum=spectrum)
    U = 50.0
    assert spec.tau(U) == pytest.approx(5.0)
    omega = np.linspace(0.0, 20.0, 41)
    np.testing.assert_allclose(spec.psd(omega, U), PHI[spectrum](omega, 0.3, 5.0), rtol=1e-14)
    total = 2 * quad(lambda w: float(spec.psd(w, U)), 0, np.inf, limit=200)[0] / (2 * np.pi)
    assert total == pytest.approx(0.09, rel=1e-8)
    # the autocorrelation is the inverse transform of Phi
    for lag in (0.5, 3.0, 9.0):
        r = quad(lambda w: float(spec.psd(w, U)), 0, np.inf, weight="cos", wvar=lag)[0] / np.pi
        assert r == pytest.approx(autocorrelation(spectrum, lag, 0.3, 5.0), abs=1e-10)


def _aliased(phi, omega, dt, terms=3000):
    m = np.arange(-terms, terms + 1)
    return phi(omega[:, None] + 2 * np.pi * m[None] / dt).sum(axis=1)


@pytest.mark.parametrize("spectrum", ["dryden1", "dryden2", "white"])
def test_variance_and_averaged_periodogram_match_sigma_and_phi(spectrum):
    sigma, tau, dt, n, seeds = 0.02, 1.0, 0.05, 2048, 128
    spec = (Turbulence("beta_gust", sigma, spectrum="white") if spectrum == "white"
            else Turbulence("beta_gust", sigma, tau_s=tau, spectrum=spectrum))
    t = dt * np.arange(n)
    y = np.array([histories([spec], t, 50.0, seed)["beta_gust"] for seed in range(seeds)])
    # variance: per record mean(y^2), the mean over seeds within 4 standard errors
    v = np.mean(y**2, axis=1)
    se = np.std(v, ddof=1) / np.sqrt(seeds)
    assert 4 * se < 0.1 * sigma**2
    assert abs(v.mean() - sigma**2) < 4 * se
    # Hann-windowed periodogram at omega_k = 2 pi k/(n dt), averaged in bands of bins
    window = np.hanning(n)
    P = dt * np.abs(np.fft.rfft(y * window, axis=1)) ** 2 / np.sum(window**2)
    k = np.arange(1, n // 2)
    omega = 2 * np.pi * k / (n * dt)
    if spectrum == "white":
        reference = np.full(k.size, sigma**2 * dt)
    else:
        reference = _aliased(lambda w: PHI[spectrum](w, sigma, tau), omega, dt)
    bands = np.array_split(np.arange(k.size), 32)
    per_seed = np.array([P[:, k[b]].mean(axis=1) for b in bands])       # (bands, seeds)
    ref = np.array([reference[b].mean() for b in bands])
    rel = per_seed.mean(axis=1) / ref - 1
    rel_se = per_seed.std(axis=1, ddof=1) / np.sqrt(seeds) / ref
    assert np.all(rel_se < 0.03)
    assert np.all(np.abs(rel) < 4 * rel_se), (rel, rel_se)
    if spectrum != "white":     # the samples carry the aliases: at Nyquist far above Phi
        assert reference[-1] > 1.5 * PHI[spectrum](omega[-1], sigma, tau)


@pytest.mark.parametrize("spectrum", ["dryden1", "dryden2"])
def test_the_process_is_stationary_from_the_first_sample(spectrum):
    sigma, tau, dt, m = 1.0, 0.4, 0.1, 40000
    spec = Turbulence("p_process", sigma, tau_s=tau, spectrum=spectrum)
    y = spec.sample(4, dt, 50.0, np.random.default_rng(11), batch=(m,))
    for i, j in ((0, 0), (3, 3), (0, 1), (0, 2), (1, 3)):
        prod = y[:, i] * y[:, j]
        expected = autocorrelation(spectrum, (j - i) * dt, sigma, tau)
        assert abs(prod.mean() - expected) < 4 * prod.std() / np.sqrt(m), (i, j)


def test_channels_draw_from_their_own_streams_without_global_state():
    t = 0.02 * np.arange(500)
    gust = Turbulence("beta_gust", 0.01, L=300.0)
    state = np.random.get_state()[1].copy()
    alone = histories([gust], t, 50.0, seed=5)
    both = histories([Turbulence("r_process", 0.1, spectrum="white"), gust], t, 50.0, seed=5)
    np.testing.assert_array_equal(alone["beta_gust"], both["beta_gust"])
    assert not np.array_equal(alone["beta_gust"], histories([gust], t, 50.0, seed=6)["beta_gust"])
    np.testing.assert_array_equal(
        alone["beta_gust"], histories([gust], t, 50.0, np.random.SeedSequence(5))["beta_gust"])
    np.testing.assert_array_equal(np.random.get_state()[1], state)


# ------------------------------------------------ the simulator against the frequency model
#: pulse heights (rad, rad/s, rad/s^2)
HEIGHT = {"beta_gust": 0.02, "p_gust": 0.05, "r_gust": 0.05, "p_process": 0.2, "r_process": 0.1}


def disturbance_error(ac, case, channel, *, ay="side_force", fin_buildup=False,
                      duration=40.0, dt=0.02):
    """Largest deviation over 0.1-10 rad/s of the simulated spectra from G D, per output,
    relative to that output's largest response in the band.

    The disturbance is a smooth pulse at t = 2 s: a Gaussian bump for the gust sideslip,
    its derivative (net zero, so the slow spiral mode is hardly excited and the record ends
    at trim: the case I sidewash memory is not a state the boundary term carries) for the
    rates and the process noise. Being smooth, its samples' spline transform and the
    linear transform of the simulator's piecewise-linear version agree where it has energy,
    so 0.02 s samples suffice.
    """
    t = np.arange(0, duration + 1e-9, dt)
    x = (t - 2.0) / 0.3
    d = HEIGHT[channel] * np.exp(-0.5 * x**2) * (1.0 if channel == "beta_gust" else x)
    z, used = simulate(ac, t, np.zeros((t.size, 2)), case=case, ay=ay, fin_buildup=fin_buildup,
                       disturbances={channel: d}, return_disturbances=True)
    np.testing.assert_array_equal(used[channel], d)
    model = LateralModel(ac, case, ay=ay, fin_buildup=fin_buildup)
    D = fourier_transform(t, d, OMEGA, method="linear")
    Z = fourier_transform(t, z, OMEGA)
    dx = z[-1, :4][None] * np.exp(-1j * OMEGA * (t[-1] - t[0]))[:, None] - z[0, :4][None]
    Y, _, _, G, _ = model.response_and_disturbances(model.theta0, OMEGA, np.zeros((OMEGA.size, 2)),
                                                    dx, (channel,))
    Y = Y + G[..., 0] * D[:, None]
    return np.max(np.abs(Z - Y), axis=0) / np.max(np.abs(Y), axis=0)


@pytest.mark.parametrize("channel", DISTURBANCES)
@pytest.mark.parametrize("ay", ["side_force", "kinematic"])
def test_quasi_steady_response_to_a_disturbance_is_g_times_d(channel, ay):
    # trim angles and inertia coupling: process noise enters before the Ixz coupling
    err = disturbance_error(GENERAL, "III", channel, ay=ay)
    assert np.all(err <= 1e-3), err


@pytest.mark.parametrize("channel", ["beta_gust", "p_process"])
def test_case_II_response_to_a_disturbance_is_g_times_d(channel):
    assert np.all(disturbance_error(GENERAL, "II", channel) <= 1e-3)


@pytest.mark.parametrize("channel, fin_buildup", [
    ("beta_gust", False), ("p_process", False), ("r_gust", False), ("beta_gust", True)],
    ids=["beta_gust", "p_process", "r_gust", "beta_gust+buildup"])
def test_case_I_response_to_a_disturbance_is_g_times_d(channel, fin_buildup):
    # the gust enters the sidewash convolution (and the fin angle of the build-up)
    err = disturbance_error(SWEEP, "I", channel, fin_buildup=fin_buildup)
    assert np.all(err <= 1e-3), err


# ------------------------------------------------------------- seeds, zero sigma, metadata
TURBULENCE = (Turbulence("beta_gust", 0.01, L=533.0), Turbulence("p_process", 0.05, spectrum="white"),
              Turbulence("r_gust", 0.002, tau_s=4.0, spectrum="dryden2"))


@pytest.mark.parametrize("case", ["III", "I"])
def test_same_seed_same_record_and_zero_sigma_is_no_turbulence(case):
    kw = dict(input="doublet", case=case, duration=12.0, noise=0.02, seed=1)
    a = simulate_flight(SWEEP, turbulence=TURBULENCE, turbulence_seed=7, **kw)
    b = simulate_flight(SWEEP, turbulence=TURBULENCE, turbulence_seed=7, **kw)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    other = simulate_flight(SWEEP, turbulence=TURBULENCE, turbulence_seed=8, **kw)
    assert not np.array_equal(a.outputs, other.outputs)
    plain = simulate_flight(SWEEP, **kw)
    assert not np.array_equal(a.outputs, plain.outputs)
    calm = [replace(s, sigma=0.0) for s in TURBULENCE]
    np.testing.assert_array_equal(simulate_flight(SWEEP, turbulence=calm, **kw).outputs,
                                  plain.outputs)


def test_random_disturbances_are_the_given_histories_they_return():
    t = 0.02 * np.arange(601)
    u = np.zeros((t.size, 2))
    z, used = simulate(SWEEP, t, u, disturbances=TURBULENCE, seed=3, return_disturbances=True)
    assert set(used) == {s.channel for s in TURBULENCE}
    np.testing.assert_array_equal(z, simulate(SWEEP, t, u, disturbances=used))
    # the vane reads beta + beta_g: at t = 0 the airplane is still at trim
    assert z[0, 0] == used["beta_gust"][0] and np.all(z[0, 1:4] == 0)


def test_metadata_lists_the_disturbances_and_histories_are_kept_on_request(tmp_path):
    data = simulate_flight(SWEEP, input="doublet", case="III", duration=12.0,
                           turbulence=TURBULENCE, turbulence_seed=2, keep_disturbances=True)
    md = data.metadata
    assert md["turbulence"] == "beta_gust,p_process,r_gust" and md["turbulence_seed"] == 2
    assert md["turbulence_beta_gust_spectrum"] == "dryden1"
    assert md["turbulence_beta_gust_sigma_rad"] == 0.01
    assert md["turbulence_beta_gust_tau_s"] == pytest.approx(533.0 / SWEEP.U)
    assert md["turbulence_beta_gust_L_m"] == 533.0
    assert md["turbulence_p_process_spectrum"] == "white"
    assert md["turbulence_p_process_sigma_rad_s2"] == 0.05
    assert "turbulence_p_process_tau_s" not in md
    assert md["turbulence_r_gust_tau_s"] == 4.0 and md["turbulence_r_gust_sigma_rad_s"] == 0.002
    expected = histories(TURBULENCE, data.t, SWEEP.U, 2)
    assert list(data.extra) == list(expected)
    for name, values in expected.items():
        np.testing.assert_array_equal(data.extra[name], values)
    assert "turbulence" not in simulate_flight(SWEEP, case="III").metadata
    assert not simulate_flight(SWEEP, case="III", turbulence=TURBULENCE).extra


def test_bad_disturbances_raise_errors():
    t = 0.02 * np.arange(101)
    u = np.zeros((t.size, 2))
    for bad in (dict(channel="wind", sigma=0.1, L=100.0), dict(channel="beta_gust", sigma=-1.0, L=1.0),
                dict(channel="beta_gust", sigma=0.1), dict(channel="beta_gust", sigma=0.1, L=1.0, tau_s=1.0),
                dict(channel="beta_gust", sigma=0.1, tau_s=0.0),
                dict(channel="p_process", sigma=0.1, L=10.0, spectrum="white"),
                dict(channel="beta_gust", sigma=0.1, L=10.0, spectrum="karman")):
        with pytest.raises(ModelError):
            Turbulence(**bad)
    gust = Turbulence("beta_gust", 0.1, L=100.0)
    with pytest.raises(ModelError, match="twice"):
        simulate(SWEEP, t, u, disturbances=[gust, gust])
    with pytest.raises(ModelError, match="seed"):
        simulate(SWEEP, t, u, disturbances=[gust], seed=-1)
    with pytest.raises(ModelError, match="channel"):
        simulate(SWEEP, t, u, disturbances={"wind": np.zeros(t.size)})
    with pytest.raises(BayeslatError, match="101 finite samples"):
        simulate(SWEEP, t, u, disturbances={"beta_gust": np.zeros(50)})


# ----------------------------------------------------------------------- command line
run = run_cli


def test_cli_simulate_with_turbulence_writes_it_and_its_metadata(tmp_path, capsys):
    path = tmp_path / "gusty.csv"
    code, _, err = run(capsys, "simulate", "--aircraft", "navion", "--case", "III",
                       "--duration", "10", "--turbulence", "beta_gust:0.01:533",
                       "--turbulence", "p_process:0.05::white", "--turbulence-seed", "4",
                       "--keep-disturbances", "-o", path)
    assert code == 0, err
    data = read_csv(path)
    assert data.metadata["turbulence"] == "beta_gust,p_process"
    assert data.metadata["turbulence_seed"] == 4
    assert data.metadata["turbulence_beta_gust_L_m"] == 533.0
    same = simulate_flight("navion", case="III", duration=10.0, turbulence_seed=4,
                           turbulence=[Turbulence("beta_gust", 0.01, L=533.0),
                                       Turbulence("p_process", 0.05, spectrum="white")])
    np.testing.assert_allclose(data.outputs, same.outputs, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(data.channel("beta_gust"),
                               histories([Turbulence("beta_gust", 0.01, L=533.0)], same.t,
                                         same.metadata["U"], 4)["beta_gust"], rtol=1e-12)


@pytest.mark.parametrize("value, words", [
    ("beta_gust:abc:100", ["numbers"]), ("wind:0.1:100", ["wind", "beta_gust"]),
    ("beta_gust:-1:100", ["sigma"]), ("beta_gust:0.1:0", ["L"]),
    ("beta_gust:0.1:100:karman", ["spectrum", "dryden1"]),
    ("p_process:0.1:100:white", ["white"]), ("beta_gust:0.1", ["CHANNEL:SIGMA:L_M"])])
def test_cli_simulate_bad_turbulence_exits_2_with_one_line(tmp_path, capsys, value, words):
    path = tmp_path / "never.csv"
    code, _, err = run(capsys, "simulate", "--aircraft", "navion", "--case", "III",
                       "--turbulence", value, "-o", path)
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--turbulence" in lines[0], err
    for w in words:
        assert w in lines[0], lines[0]
    assert not path.exists()


def test_cli_simulate_repeated_channel_or_bad_seed_exits_2(tmp_path, capsys):
    path = tmp_path / "never.csv"
    for extra in (["--turbulence", "beta_gust:0.1:100", "--turbulence", "beta_gust:0.2:100"],
                  ["--turbulence", "beta_gust:0.1:100", "--turbulence-seed", "-3"]):
        code, _, err = run(capsys, "simulate", "--aircraft", "navion", "--case", "III",
                           "--duration", "10", *extra, "-o", path)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert not path.exists()
