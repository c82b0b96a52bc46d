"""Biot-Savart against closed forms and quadrature; the paper's vortex systems (Fig. 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from bayeslat.aircraft import load_aircraft
from bayeslat.errors import ModelError
from bayeslat.aero.vortex import (
    VortexGeometry,
    aileron_circulation,
    aileron_system,
    induced_velocity,
    sideslip_circulations,
    sideslip_system,
)

GAMMA = 2.7
TOL = 1e-10


def rel(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b))


# ------------------------------------------------------------------ closed forms
@pytest.mark.parametrize("h", [0.01, 1.0, 37.0])
def test_infinite_line(h):
    # two semi-infinite halves from the foot of the perpendicular, and one long segment
    p = np.array([[0.3, h, 0.0]])
    halves = induced_velocity(p, [[0.3, 0, 0], [0.3, 0, 0]], [[1.3, 0, 0], [-0.7, 0, 0]],
                              [GAMMA, -GAMMA], semi_infinite=True)
    # +x line, point at +y: right-hand rule gives +z
    expected = np.array([[0.0, 0.0, GAMMA / (2 * np.pi * h)]])
    assert rel(halves, expected) <= TOL
    long = induced_velocity(p, [[-1e9, 0, 0]], [[1e9, 0, 0]], [GAMMA])
    assert rel(long, expected) <= TOL


@pytest.mark.parametrize("h", [0.05, 2.0])
def test_semi_infinite_line_at_its_end(h):
    # point abeam the start of a semi-infinite line: Gamma / (4 pi h)
    p = np.array([[0.0, 0.0, h]])
    v = induced_velocity(p, [[0.0, 0, 0]], [[0.0, -1.0, 0]], [GAMMA], semi_infinite=True)
    # e = -y, r1 = +z: e x r1 = -y x z = -x
    assert rel(v, [[-GAMMA / (4 * np.pi * h), 0, 0]]) <= TOL


@pytest.mark.parametrize("a", [0.2, 3.0])
def test_square_ring_centre(a):
    c = np.array([[1.0, -2.0, 0.5]])
    corners = c[0] + 0.5 * a * np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    start, end = corners, np.roll(corners, -1, axis=0)
    v = induced_velocity(c, start, end, np.full(4, GAMMA))
    # counter-clockwise seen from +z: velocity through the ring along +z
    assert rel(v, [[0, 0, 2 * math.sqrt(2) * GAMMA / (np.pi * a)]]) <= TOL


def test_right_hand_rule_directions():
    # line along +z through the origin, point on +x: velocity +y
    v = induced_velocity([[2.0, 0, 0]], [[0, 0, -1e8]], [[0, 0, 1e8]], [1.0])
    assert v[0, 1] > 0 and abs(v[0, 0]) < 1e-15 and abs(v[0, 2]) < 1e-15
    # lifting bound vortex along +y (z down): downwash (+z) behind it, upwash ahead
    behind = induced_velocity([[-1.0, 0, 0], [1.0, 0, 0]], [[0, -5, 0]], [[0, 5, 0]], [1.0])
    assert behind[0, 2] > 0 and behind[1, 2] < 0


def test_finite_segment_against_quadrature():
    rng = np.random.default_rng(4)
    a, b = np.array([0.2, -1.0, 0.3]), np.array([1.5, 0.7, -0.4])
    points = rng.normal(size=(5, 3)) * 2
    v = induced_velocity(points, [a], [b], [GAMMA])
    for p, vp in zip(points, v):
        def integrand(s, k):
            x = a + s * (b - a)
            r = p - x
            dl = b - a
            return GAMMA / (4 * np.pi) * np.cross(dl, r)[k] / np.linalg.norm(r) ** 3
        ref = [quad(integrand, 0, 1, args=(k,), epsabs=1e-14, epsrel=1e-13)[0] for k in range(3)]
        assert rel(vp, ref) <= 1e-9


# --------------------------------------------------------------------- core model
@pytest.mark.parametrize("model", ["vatistas", "scully"])
def test_core_finite_at_the_line_and_profile(model):
    rc = 0.1
    h = np.array([0.0, 1e-9, rc, 100 * rc])
    p = np.stack([np.zeros_like(h), h, np.zeros_like(h)], axis=-1)
    v = induced_velocity(p, [[-1e9, 0, 0]], [[1e9, 0, 0]], [GAMMA], core_radius=rc,
                         core_model=model)[:, 2]
    assert np.all(np.isfinite(v))
    assert v[0] == 0 and abs(v[1]) < 1e-6
    if model == "vatistas":   # Gamma/(2 pi) h / sqrt(h^4 + rc^4)
        peak = GAMMA / (2 * np.pi * rc * math.sqrt(2))
    else:                     # Gamma/(2 pi) h / (h^2 + rc^2)
        peak = GAMMA / (4 * np.pi * rc)
    assert abs(v[2] / peak - 1) <= TOL
    singular = GAMMA / (2 * np.pi * h[3])
    assert abs(v[3] / singular - 1) <= (1e-8 if model == "vatistas" else 1.1e-4)


def test_core_on_segment_end_and_zero_length_are_finite():
    v = induced_velocity([[0.0, 0, 0], [1.0, 0, 0]], [[0.0, 0, 0], [2.0, 0, 0]],
                         [[1.0, 0, 0], [2.0, 0, 0]], [1.0, 5.0], core_radius=0.05)
    assert np.all(np.isfinite(v)) and np.all(v == 0)


def test_bad_core_arguments():
    with pytest.raises(ModelError):
        induced_velocity([[0, 1, 0]], [[0, 0, 0]], [[1, 0, 0]], [1.0], core_model="rankine")
    with pytest.raises(ModelError):
        induced_velocity([[0, 1, 0]], [[0, 0, 0]], [[1, 0, 0]], [1.0], core_radius=-1)


def test_batch_over_times_matches_single_evaluations():
    ac = load_aircraft("navion-sweep30")
    pts = VortexGeometry.from_aircraft(ac).control_points
    t = np.array([0.0, 0.05, 0.2, 1.0, np.inf])
    batch = aileron_system(ac, t).induced_velocity(pts, 0.08)
    assert batch.shape == (5, 3, 3)
    for i, ti in enumerate(t):
        single = aileron_system(ac, ti).induced_velocity(pts, 0.08)
        np.testing.assert_allclose(batch[i], single, rtol=1e-13, atol=1e-16)


# ----------------------------------------------------------------- vortex systems
@pytest.fixture(scope="module", params=["navion", "navion-sweep30"])
def aircraft(request):
    return load_aircraft(request.param)


def test_geometry_from_the_file(aircraft):
    geo = VortexGeometry.from_aircraft(aircraft)
    taper = aircraft.c_tip / aircraft.c_root
    y_mac = aircraft.b / 6 * (1 + 2 * taper) / (1 + taper)
    x_cg = y_mac * math.tan(aircraft.sweep_qc) + (aircraft.x_cg_mac - 0.25) * aircraft.cbar
    r1, r2, r3 = geo.control_points
    assert r3 == pytest.approx([-(aircraft.l_v + x_cg), 0.0, -(aircraft.z_v + aircraft.z_cg)])
    assert r1 == pytest.approx([-(aircraft.l_t + x_cg), -aircraft.ybar_t, -aircraft.h_H])
    assert r2 == pytest.approx([-(aircraft.l_t + x_cg), aircraft.ybar_t, -aircraft.h_H])
    # l_H in the file (wing MAC quarter chord to tail) agrees with the vortex geometry
    assert aircraft.l_H == pytest.approx(geo.x_tail - y_mac * math.tan(geo.sweep), abs=0.01)


def test_aileron_system_structure(aircraft):
    vs = aileron_system(aircraft, 0.3)
    ga = aileron_circulation(aircraft)
    assert ga == pytest.approx(aircraft.S * aircraft.CL_delta_a / (2 * aircraft.b))
    # net lift zero: sum of Gamma times spanwise extent of the bound vortices
    bound = [i for i, k in enumerate(vs.kind) if k == "bound"]
    span = vs.end[bound, 1] - vs.start[bound, 1]
    assert np.sum(vs.gamma[bound] * span) == pytest.approx(0.0, abs=1e-12)
    # double-strength centre vortex: the legs on y = 0, oriented downstream, add to 2 Gamma_a
    legs = [i for i, k in enumerate(vs.kind) if k == "trailing"
            and abs(vs.start[i, 1]) < 1e-12]
    downstream = np.sign(vs.start[legs, 0] - vs.end[legs, 0])
    assert np.sum(vs.gamma[legs] * downstream) == pytest.approx(2 * ga)
    # legs are u t / 2 long and end on the starting vortex, parallel to the bound one
    leg_len = np.linalg.norm(vs.end[legs] - vs.start[legs], axis=-1)
    assert leg_len == pytest.approx(0.5 * aircraft.U * 0.3)
    start_v = [i for i, k in enumerate(vs.kind) if k == "starting"]
    np.testing.assert_allclose(
        vs.start[start_v] - vs.end[start_v],
        (vs.end[bound] - vs.start[bound]), atol=1e-12)


def test_aileron_signs(aircraft):
    geo = VortexGeometry.from_aircraft(aircraft)
    v = aileron_system(aircraft, np.inf, 0.1).induced_velocity(geo.control_points)
    # downwash on the LEFT tail panel, upwash on the right, equal and opposite
    assert v[0, 2] > 0 and v[1, 2] == pytest.approx(-v[0, 2], rel=1e-12)
    # sidewash sigma = -v_y at the fin is positive (C''yda < 0 in the paper's Table 2)
    assert -v[2, 1] > 0


def test_aileron_steady_sidewash_closed_form_unswept():
    # Lambda = 0: centre vortex 2 Gamma_a, tips Gamma_a, the bound vortex adds no v_y
    ac = load_aircraft("navion")
    geo = VortexGeometry.from_aircraft(ac)
    ga = aileron_circulation(ac)
    x, h, r_t = geo.x_fin, geo.h_fin, math.hypot(0.5 * ac.b, geo.h_fin)
    sigma = (2 * ga / (4 * np.pi * h) * (1 + x / math.hypot(x, h))
             - 2 * ga / (4 * np.pi * r_t) * (h / r_t) * (1 + x / math.hypot(x, r_t)))
    v = aileron_system(ac, np.inf).induced_velocity(geo.control_points[2:])
    assert -v[0, 1] == pytest.approx(sigma, rel=1e-12)


def test_sideslip_system(aircraft):
    beta = 0.05
    vs = sideslip_system(aircraft, 0.2, beta)
    g_l, g_r = sideslip_circulations(aircraft, beta)
    if aircraft.sweep_qc == 0:
        assert g_l == pytest.approx(g_r)
    else:     # windward (right) panel of a swept-back wing carries more lift
        assert g_r > g_l
    g0 = aircraft.S * aircraft.CL / (2 * aircraft.b)
    d = (g_r - g_l) / (2 * beta * g0)
    assert d == pytest.approx(2 * math.tan(aircraft.sweep_qc), rel=1e-2)
    legs = [i for i, k in enumerate(vs.kind) if k == "trailing"]
    direction = vs.end[legs] - vs.start[legs]
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    np.testing.assert_allclose(direction, np.tile([-math.cos(beta), -math.sin(beta), 0], (4, 1)),
                               atol=1e-14)


def test_nothing_induced_at_the_instant_of_the_step(aircraft):
    pts = VortexGeometry.from_aircraft(aircraft).control_points
    for vs in (sideslip_system(aircraft, 0.0, 0.1), aileron_system(aircraft, 0.0)):
        assert np.max(np.abs(vs.induced_velocity(pts, 0.05))) < 1e-14


def test_steady_is_the_long_time_limit(aircraft):
    pts = VortexGeometry.from_aircraft(aircraft).control_points
    v = aileron_system(aircraft, np.array([60.0, np.inf])).induced_velocity(pts, 0.05)
    np.testing.assert_allclose(v[0], v[1], rtol=1e-6, atol=1e-9)
