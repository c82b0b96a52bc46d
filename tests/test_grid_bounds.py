"""Bounds on correlated frequency grids: the bin kernel, the sandwich, Monte Carlo."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import assert_posterior_matches_bound

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.grid_bounds import bin_kernel
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import add_noise, simulate_flight

AC = "navion-sweep30"
ZOOM = 0.1257                    # rad/s: SIDPAC's 0.02 Hz, finer than 2 pi/30 = 0.209


def test_bin_kernel_is_the_normalised_transform_of_the_record_window():
    T = 30.0
    t = np.linspace(0.0, T, 30001)
    wa, wb = np.array([0.3, 1.0, 2.2]), np.array([0.35, 1.0, 2.0, 0.3 + 2 * np.pi / T])
    direct = np.trapezoid(np.exp(-1j * (wa[:, None, None] - wb[None, :, None]) * t), t) / T
    np.testing.assert_allclose(bin_kernel(wa, wb, T), direct, atol=1e-6)
    natural = 2 * np.pi * np.arange(1, 8) / T
    np.testing.assert_allclose(bin_kernel(natural, natural, T), np.eye(7), atol=1e-12)


@pytest.fixture(scope="module")
def clean():
    return simulate_flight(AC, input="paper", case="III", noise=0.0, duration=30.0, dt=0.02)


def _monte_carlo(clean, seeds, step):
    model = LateralModel(AC, "III")
    est, crb, bound = [], [], []
    for seed in seeds:
        data = replace(clean, outputs=add_noise(clean.outputs, 0.05, seed))
        L = Likelihood(model, FrequencyData.from_flight(data, (0.1, 10.0), step=step))
        r = fit(L, equation_error_start(L))
        k = L.n_model
        est.append(r.values[:k])
        crb.append(r.crb[:k])
        bound.append(r.bounds[:k])
    sd = np.std(est, axis=0, ddof=1)
    return sd / np.mean(crb, axis=0), sd / np.mean(bound, axis=0), np.mean(est, axis=0) - \
        model.theta0, np.mean(bound, axis=0)


def test_on_the_natural_grid_the_bound_is_the_cramer_rao_bound(clean):
    model = LateralModel(AC, "III")
    data = replace(clean, outputs=add_noise(clean.outputs, 0.05, 0))
    L = Likelihood(model, FrequencyData.from_flight(data, (0.1, 10.0)))
    r = fit(L, equation_error_start(L))
    np.testing.assert_array_equal(r.bounds, r.crb)
    assert "natural grid" in r.bound_method


def test_zoom_grid_bounds_match_the_scatter_ci(clean):
    """24 seeds: the white CRB is optimistic on the zoom grid (mean sd/CRB > 1.15), the
    corrected bound is not (mean sd/bound within 12 %, each parameter within the
    band 24 seeds allow)."""
    sd_crb, sd_bound, _, _ = _monte_carlo(clean, range(24), ZOOM)
    assert np.mean(sd_crb) > 1.15
    assert abs(np.mean(sd_bound) - 1) < 0.12, sd_bound
    assert np.all((sd_bound > 0.5) & (sd_bound < 1.6)), sd_bound


@pytest.mark.slow
def test_zoom_grid_bounds_match_the_scatter_full(clean):
    sd_crb, sd_bound, bias, bound = _monte_carlo(clean, range(100), ZOOM)
    assert np.all((sd_bound >= 0.8) & (sd_bound <= 1.2)), sd_bound
    assert np.all(np.abs(bias) <= 0.5 * bound)


def test_posterior_on_the_zoom_grid_matches_the_corrected_bound(clean):
    from bayeslat.inference.posterior import Posterior
    from bayeslat.inference.sampler import sample

    model = LateralModel(AC, "III")
    data = replace(clean, outputs=add_noise(clean.outputs, 0.05, 3))
    L = Likelihood(model, FrequencyData.from_flight(data, (0.1, 10.0), step=ZOOM))
    r = fit(L, equation_error_start(L))
    post = Posterior(L, r)
    assert post.adjustment is not None
    res = sample(post, walkers=48, steps=1500, burn=300, seed=2)
    assert_posterior_matches_bound(r, res, L.n_model)
