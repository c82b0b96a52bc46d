"""The frequency grids' whole contract, element by element, against a brute-force count.

``natural_grid(T, (lo, hi))``: every multiple 2 pi k / T with k >= 1 and lo <= 2 pi k/T
<= hi (both edges inclusive), nothing else, in increasing order. ``uniform_grid``: lo,
lo + step, ... up to and including hi. The references enumerate candidates one by one
and keep those inside the band (a relative 1e-9 slack at the edges, so an edge that is
a multiple up to rounding counts as inside, as the docstrings promise).
"""

import math

import numpy as np
import pytest

from bayeslat.data.fourier import natural_grid, uniform_grid
from bayeslat.errors import DataError

EDGE = 1e-9


def natural_reference(T, lo, hi):
    d = 2 * math.pi / T
    k = np.arange(1, int(hi / d) + 3)
    inside = (k * d >= lo * (1 - EDGE)) & (k * d <= hi * (1 + EDGE))
    return k[inside]


def uniform_reference(lo, hi, step):
    n = np.arange(0, int((hi - lo) / step) + 3)
    inside = lo + n * step <= hi + EDGE * max(hi, step)
    return n[inside]


def check_natural(T, lo, hi):
    omega = natural_grid(T, (lo, hi))
    d = 2 * math.pi / T
    k_ref = natural_reference(T, lo, hi)
    k = omega / d
    # every element a multiple of 2 pi / T, the multipliers consecutive integers
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-9 * k.max())
    k = np.round(k).astype(int)
    np.testing.assert_array_equal(np.diff(k), 1)
    # nothing missing or extra at either end
    assert k[0] == k_ref[0] and k[-1] == k_ref[-1], (k[[0, -1]], k_ref[[0, -1]])
    np.testing.assert_array_equal(k, k_ref)
    np.testing.assert_allclose(omega, k_ref * d, rtol=1e-14)


@pytest.mark.parametrize("T", [7.3, 10.0, 30.0, 60.02, 120.0])
@pytest.mark.parametrize("band", [(0.1, 10.0), (0.0, 3.0), (0.628, 9.37), (2.0, 2.9)])
def test_natural_grid_is_every_multiple_inside_the_band(T, band):
    check_natural(T, *band)


@pytest.mark.parametrize("T", [10.0, 30.0, 25.6])
@pytest.mark.parametrize("k_lo, k_hi", [(1, 40), (3, 57), (5, 5), (2, 3)])
def test_natural_grid_includes_both_edges_when_they_are_multiples(T, k_lo, k_hi):
    d = 2 * math.pi / T
    lo, hi = k_lo * d, k_hi * d
    if lo == hi:
        hi = hi * (1 + 1e-12)          # a one-point band: lo < hi, both edges on k_lo d
    omega = natural_grid(T, (lo, hi))
    np.testing.assert_allclose(omega / d, np.arange(k_lo, k_hi + 1), rtol=1e-12)
    # nudged just inside the band, the same grid; nudged outside by a fraction of d, one fewer
    assert natural_grid(T, (lo * (1 - 1e-13), hi * (1 + 1e-13))).size == k_hi - k_lo + 1
    if k_hi > k_lo:
        assert natural_grid(T, (lo, hi - 0.01 * d)).size == k_hi - k_lo
        assert natural_grid(T, (lo + 0.01 * d, hi)).size == k_hi - k_lo


def test_natural_grid_random_bands_match_the_count():
    rng = np.random.default_rng(7)
    for _ in range(300):
        T = rng.uniform(2.0, 200.0)
        lo = rng.uniform(0.0, 5.0)
        hi = lo + rng.uniform(2 * math.pi / T, 20.0)
        check_natural(T, lo, hi)


def test_natural_grid_never_holds_zero_and_refuses_an_empty_band():
    assert natural_grid(10.0, (0.0, 1.0))[0] == pytest.approx(2 * math.pi / 10.0, rel=1e-15)
    with pytest.raises(DataError):
        natural_grid(10.0, (0.1, 0.5))          # 2 pi / 10 = 0.628 lies above the band
    with pytest.raises(DataError):
        natural_grid(10.0, (2.0, 1.0))


@pytest.mark.parametrize("lo, hi, step", [(0.15, 9.0, 0.15), (0.1, 10.0, 0.1),
                                          (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9,
                                           2 * math.pi * 0.02),
                                          (0.2, 3.0, 0.7), (0.3, 0.31, 0.05)])
def test_uniform_grid_is_every_step_up_to_and_including_the_top(lo, hi, step):
    omega = uniform_grid((lo, hi), step)
    n_ref = uniform_reference(lo, hi, step)
    assert omega.size == n_ref.size
    assert omega[0] == lo
    np.testing.assert_allclose(np.diff(omega), step, rtol=1e-9)
    np.testing.assert_allclose(omega, lo + step * n_ref, rtol=1e-14)
    assert omega[-1] <= hi * (1 + EDGE) and omega[-1] + step > hi


def test_uniform_grid_keeps_a_top_edge_on_a_step():
    # 0.15 .. 9.0 in 0.15 steps: 60 points, 9.0 itself the last (a rounding-exact edge)
    omega = uniform_grid((0.15, 9.0), 0.15)
    assert omega.size == 60 and omega[-1] == pytest.approx(9.0, rel=1e-14)
    omega = uniform_grid((0.1, 10.0), 0.1)
    assert omega.size == 100 and omega[-1] == pytest.approx(10.0, rel=1e-14)
    assert uniform_grid((0.1, 10.0 - 1e-3), 0.1).size == 99


@pytest.mark.parametrize("band, step", [((0.1, math.inf), 0.1), ((0.0, 1.0), 0.1),
                                        ((0.1, 1.0), 0.0), ((0.1, 1.0), math.inf),
                                        ((1.0, 0.5), 0.1)])
def test_uniform_grid_refuses_bands_and_steps_it_cannot_honour(band, step):
    with pytest.raises(DataError):
        uniform_grid(band, step)


def test_natural_grid_refuses_an_infinite_band_and_keeps_a_one_point_band():
    with pytest.raises(DataError):
        natural_grid(10.0, (0.1, math.inf))
    d = 2 * math.pi / 10.0
    np.testing.assert_allclose(natural_grid(10.0, (0.9 * d, 1.1 * d)), [d], rtol=1e-15)
