"""Biot-Savart induced velocities of straight vortex segments, and the paper's vortex systems.

Frame and units (docs/vortex.md). Body axes with the origin at the wing-root quarter chord:
x forward, y right, z down (the package's stability axes at alpha0 = 0). The wing plane
is z = 0; "height above the wing plane" h puts a point at z = -h. Circulations are given
in units of the flight speed U (Gamma / U, metres), so induced velocities come out in
units of U: the sidewash angle at the fin is sigma = -v_y (it adds to beta, the paper's Eq. 13:
C_y = -a_v (beta + sigma)) and the downwash angle at a stabilator panel is eps = +v_z.

A segment runs from ``start`` to ``end``; a positive circulation turns about that
direction by the right-hand rule. A lifting bound vortex (lift up, -z) therefore points
along +y. The finite-segment law with a core model is

    v = Gamma / (4 pi) (e x r1) (cos th1 - cos th2) / K(h),

e the unit direction, r1 = P - start, cos th1 = e.r1/|r1|, cos th2 = e.r2/|r2|
(r2 = P - end; -1 for a semi-infinite segment), h = |e x r1| the distance of P from the
segment's line and K(h) = h^2 for the singular line vortex. Core models (``core_model``):

- ``"vatistas"`` (default; Vatistas, Kozel & Mih 1991, n = 2): K = sqrt(h^4 + r_c^4), the
  swirl of an infinite line is Gamma/(2 pi) h / sqrt(h^4 + r_c^4); peak at h = r_c.
- ``"scully"`` (Scully 1975, = Vatistas n = 1): K = h^2 + r_c^2.
- ``"none"`` (or core_radius = 0): the singular line; on the line itself v is set to 0.

Every function is batched: segment arrays carry leading batch dimensions (e.g. one row per
time), broadcast against the points'; there are no Python loops over points, segments or
times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayeslat.aircraft import Aircraft
from bayeslat.errors import AircraftError, ModelError

__all__ = [
    "CORE_MODELS",
    "VortexGeometry",
    "VortexSystem",
    "aileron_circulation",
    "aileron_system",
    "horseshoe_system",
    "induced_velocity",
    "sideslip_circulations",
    "sideslip_system",
    "wake_length",
]

CORE_MODELS = ("vatistas", "scully", "none")


def _core_denominator(h2: np.ndarray, core_radius: float, core_model: str) -> np.ndarray:
    if core_model not in CORE_MODELS:
        raise ModelError(f"core_model {core_model!r} unknown; expected one of {CORE_MODELS}")
    if core_radius < 0 or not np.isfinite(core_radius):
        raise ModelError(f"core_radius = {core_radius!r} m; expected a finite value >= 0")
    if core_model == "none" or core_radius == 0:
        return h2
    if core_model == "vatistas":
        return np.sqrt(h2**2 + core_radius**4)
    return h2 + core_radius**2


def induced_velocity(points, start, end, gamma, *, semi_infinite=False, core_radius=0.0,
                     core_model="vatistas") -> np.ndarray:
    """Velocity induced at ``points`` by straight vortex segments (Biot-Savart).

    Parameters
    ----------
    points : array_like, shape (..., P, 3)
        Field points.
    start, end : array_like, shape (..., S, 3)
        Segment endpoints. For a semi-infinite segment ``end`` only fixes the direction:
        the line runs from ``start`` through ``end`` to infinity.
    gamma : array_like, shape (..., S)
        Circulations, positive about start -> end by the right-hand rule. The result has
        the units of gamma per length (gamma = Gamma/U in metres gives v/U).
    semi_infinite : bool or array_like of bool, broadcastable to gamma
        Which segments extend to infinity beyond ``end``.
    core_radius : float
        Core radius r_c in the length unit of the points (0: singular line).
    core_model : {"vatistas", "scully", "none"}
        Core regularisation (module docstring).

    Returns
    -------
    numpy.ndarray, shape (..., P, 3)
        Induced velocity; the leading dimensions of points and segments broadcast.
        Zero-length segments contribute nothing.
    """
    points = np.asarray(points, dtype=float)
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    semi = np.broadcast_to(np.asarray(semi_infinite, dtype=bool), gamma.shape)
    r0 = end - start
    length = np.linalg.norm(r0, axis=-1)
    live = length > 0
    e = r0 / np.where(live, length, 1.0)[..., None]
    e = e[..., None, :, :]                                   # (..., 1, S, 3)
    r1 = points[..., :, None, :] - start[..., None, :, :]     # (..., P, S, 3)
    r2 = points[..., :, None, :] - end[..., None, :, :]
    n1 = np.linalg.norm(r1, axis=-1)
    n2 = np.linalg.norm(r2, axis=-1)
    cos1 = np.sum(e * r1, axis=-1) / np.where(n1 > 0, n1, 1.0)
    cos2 = np.where(semi[..., None, :], -1.0,
                    np.sum(e * r2, axis=-1) / np.where(n2 > 0, n2, 1.0))
    perp = np.cross(e, r1)
    denom = _core_denominator(np.sum(perp**2, axis=-1), core_radius, core_model)
    weight = (gamma * live)[..., None, :] / (4 * np.pi)
    factor = np.divide(weight * (cos1 - cos2), denom, out=np.zeros(denom.shape), where=denom > 0)
    return np.sum(perp * factor[..., None], axis=-2)


@dataclass(frozen=True)
class VortexSystem:
    """Straight vortex segments, possibly batched (one row per time).

    ``start``, ``end``: (..., S, 3) in metres (frame of the module docstring); ``gamma``:
    (..., S), Gamma/U in metres; ``semi_infinite``: (..., S) bool; ``kind``: one label per
    segment ("bound", "trailing", "starting"); ``panel``: "left" or "right" per segment.
    """

    start: np.ndarray
    end: np.ndarray
    gamma: np.ndarray
    semi_infinite: np.ndarray
    kind: tuple[str, ...]
    panel: tuple[str, ...]

    def induced_velocity(self, points, core_radius: float = 0.0,
                         core_model: str = "vatistas") -> np.ndarray:
        """Velocity / U induced at ``points`` (shape (P, 3)): shape (..., P, 3)."""
        return induced_velocity(points, self.start, self.end, self.gamma,
                                semi_infinite=self.semi_infinite, core_radius=core_radius,
                                core_model=core_model)

    def select(self, *kinds: str) -> "VortexSystem":
        """The segments of the given kinds ("bound", "trailing", "starting") only."""
        unknown = set(kinds) - set(self.kind)
        if unknown:
            raise ModelError(f"no segments of kind {sorted(unknown)}; "
                             f"have {sorted(set(self.kind))}")
        keep = np.array([k in kinds for k in self.kind])
        return VortexSystem(start=self.start[..., keep, :], end=self.end[..., keep, :],
                            gamma=self.gamma[..., keep],
                            semi_infinite=self.semi_infinite[..., keep],
                            kind=tuple(k for k, m in zip(self.kind, keep) if m),
                            panel=tuple(p for p, m in zip(self.panel, keep) if m))


@dataclass(frozen=True)
class VortexGeometry:
    """The vortex-model geometry of one airplane, metres and radians.

    Wing: span ``b``, quarter-chord sweep ``sweep``, root/tip chords; bound vortices on the
    quarter-chord line, flat in the wing plane (dihedral ignored). ``x_cg``: c.g. aft of
    the wing-root quarter chord, ``z_cg``: c.g. height above the wing plane (both derived
    from the aircraft file, docs/vortex.md). Control points, as distances from the
    wing-root quarter chord: the fin a.c. R3 ``x_fin`` behind, ``h_fin`` above the wing
    plane; the stabilator panel a.c.s R1 (left), R2 (right) ``x_tail`` behind, ``h_tail``
    above, at y = -/+ ``ybar_t``. The equations of motion keep their own moment arms
    (z_v, l_v from the c.g.).
    """

    S: float
    b: float
    sweep: float
    c_root: float
    c_tip: float
    cbar: float
    x_cg: float
    z_cg: float
    x_fin: float
    h_fin: float
    x_tail: float
    h_tail: float
    ybar_t: float

    @classmethod
    def from_aircraft(cls, ac: Aircraft) -> "VortexGeometry":
        """Build from an aircraft file (needs wing, tail and c.g. geometry)."""
        ac.require("c_root", "c_tip", "S_v", "z_v", "l_v", "l_t", "ybar_t", "h_H",
                   "x_cg_mac", "z_cg")
        sweep = ac.sweep_qc if ac.has("sweep_qc") else 0.0
        taper = ac.c_tip / ac.c_root
        y_mac = ac.b / 6 * (1 + 2 * taper) / (1 + taper)
        x_cg = float(y_mac * np.tan(sweep) + (ac.x_cg_mac - 0.25) * ac.cbar)
        geo = cls(S=ac.S, b=ac.b, sweep=sweep, c_root=ac.c_root, c_tip=ac.c_tip, cbar=ac.cbar,
                  x_cg=x_cg, z_cg=ac.z_cg,
                  x_fin=ac.l_v + x_cg, h_fin=ac.z_v + ac.z_cg,
                  x_tail=ac.l_t + x_cg, h_tail=ac.h_H, ybar_t=ac.ybar_t)
        if min(geo.x_fin, geo.x_tail, geo.h_fin, geo.h_tail, geo.ybar_t) <= 0:
            raise AircraftError(
                f"aircraft '{ac.name}' ({ac.path or 'built-in'}): tail control points must lie "
                f"behind and above the wing (x_fin={geo.x_fin:.3g} m, h_fin={geo.h_fin:.3g} m, "
                f"x_tail={geo.x_tail:.3g} m, h_H={geo.h_tail:.3g} m, ybar_t={geo.ybar_t:.3g} m)")
        return geo

    @property
    def y_mac(self) -> float:
        """Spanwise station of the mean aerodynamic chord, m."""
        taper = self.c_tip / self.c_root
        return self.b / 6 * (1 + 2 * taper) / (1 + taper)

    @property
    def control_points(self) -> np.ndarray:
        """R1 (left stabilator), R2 (right stabilator), R3 (fin): shape (3, 3)."""
        return np.array([
            [-self.x_tail, -self.ybar_t, -self.h_tail],
            [-self.x_tail, self.ybar_t, -self.h_tail],
            [-self.x_fin, 0.0, -self.h_fin],
        ])

    @property
    def bound_vertices(self) -> np.ndarray:
        """Left tip, root, right tip of the quarter-chord line: shape (3, 3)."""
        back = 0.5 * self.b * np.tan(self.sweep)
        return np.array([[-back, -0.5 * self.b, 0.0], [0.0, 0.0, 0.0],
                         [-back, 0.5 * self.b, 0.0]])

    def tail_passage_distance(self) -> float:
        """Distance aft of the root quarter chord at which the starting vortex passes R1, m.

        The starting vortex is the bound vortex moved back by the wake length, so at the
        panel station ybar_t it is ybar_t tan(sweep) further back than at the root.
        """
        return self.x_tail - self.ybar_t * np.tan(self.sweep)


def wake_length(aircraft: Aircraft, t) -> np.ndarray:
    """Length u t / 2 of the trailing legs t seconds after a step (inf stays inf), m."""
    return 0.5 * aircraft.U * np.asarray(t, dtype=float)


def horseshoe_system(geometry: VortexGeometry, gamma_left, gamma_right, length,
                     direction) -> VortexSystem:
    """One horseshoe per wing panel, closed by a starting vortex at ``length`` downstream.

    Per panel (bound A -> B along +y for positive lift): bound A -> B, trailing legs from B
    and (reversed, -Gamma) from A running ``length`` along ``direction``, and the starting
    vortex B' -> A'. ``length`` = inf gives semi-infinite legs and no starting vortex.

    Parameters
    ----------
    geometry : VortexGeometry
    gamma_left, gamma_right : float
        Panel circulations Gamma/U, m (positive = lift up).
    length : array_like, shape (T,) or scalar
        Wake length(s), m.
    direction : array_like, shape (3,)
        Downstream direction of the trailing legs (normalised here).

    Returns
    -------
    VortexSystem
        Batched with shape (T, 8, 3) (or (8, 3) for a scalar length).
    """
    length = np.asarray(length, dtype=float)
    if np.any(length < 0) or np.any(np.isnan(length)):
        raise ModelError("wake length must be >= 0 (t >= 0)")
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    tip_l, root, tip_r = geometry.bound_vertices
    ends_a = np.array([tip_l, root])      # per panel: A (left end), B (right end)
    ends_b = np.array([root, tip_r])
    gam = np.array([gamma_left, gamma_right], dtype=float)
    reach = np.where(np.isinf(length), 1.0, length)[..., None, None] * d   # (..., 1, 3)
    a = np.broadcast_to(ends_a, length.shape + (2, 3))
    bb = np.broadcast_to(ends_b, length.shape + (2, 3))
    a_far, b_far = a + reach, bb + reach
    starts = np.concatenate([a, bb, a, b_far], axis=-2)
    ends = np.concatenate([bb, b_far, a_far, a_far], axis=-2)
    inf_rows = np.isinf(length)[..., None]
    g_start = np.where(inf_rows, 0.0, gam)
    gammas = np.concatenate([np.broadcast_to(gam, length.shape + (2,)),
                             np.broadcast_to(gam, length.shape + (2,)),
                             np.broadcast_to(-gam, length.shape + (2,)), g_start], axis=-1)
    legs = np.broadcast_to(inf_rows, length.shape + (2,))
    semi = np.concatenate([np.zeros(length.shape + (2,), bool), legs, legs,
                           np.zeros(length.shape + (2,), bool)], axis=-1)
    kind = ("bound",) * 2 + ("trailing",) * 4 + ("starting",) * 2
    panel = ("left", "right") * 4
    return VortexSystem(start=starts, end=ends, gamma=gammas, semi_infinite=semi,
                        kind=kind, panel=panel)


def sideslip_circulations(aircraft: Aircraft, beta: float) -> tuple[float, float]:
    """Panel circulations Gamma/U (left, right) of the trimmed wing in sideslip, m.

    Gamma0/U = S C_L / (2 b) (lift q S C_L = rho U Gamma0 b). Simple sweep theory: a
    panel's lift per span scales with the square of the velocity normal to its quarter-
    chord line, cos^2(Lambda +/- beta) / cos^2(Lambda): the windward (right, beta > 0)
    panel of a swept-back wing gains lift. Its rolling moment, -C_L tan(Lambda) beta / 2,
    reproduces the paper's Clb difference between the swept and unswept airplane
    (docs/vortex.md). Symmetric for Lambda = 0.
    """
    aircraft.require("CL")
    sweep = aircraft.sweep_qc if aircraft.has("sweep_qc") else 0.0
    gamma0 = aircraft.S * aircraft.CL / (2 * aircraft.b)
    scale = 1.0 / np.cos(sweep) ** 2
    return (gamma0 * np.cos(sweep + beta) ** 2 * scale,
            gamma0 * np.cos(sweep - beta) ** 2 * scale)


def aileron_circulation(aircraft: Aircraft, delta_a: float = 1.0) -> float:
    """Gamma_a/U of the left-panel horseshoe for an aileron deflection delta_a (rad), m.

    Each panel carries the lift q S C_L_delta_a delta_a / 2 (the panel's lift coefficient,
    referred to the wing area S, is C_L_delta_a delta_a / 2), uniformly over the semispan:
    rho U Gamma_a b/2 = q S C_L_delta_a delta_a / 2, so Gamma_a/U = S C_L_delta_a delta_a/(2b).
    Positive delta_a lifts the left panel (+Gamma_a) and loads the right one with -Gamma_a.
    """
    aircraft.require("CL_delta_a")
    return aircraft.S * aircraft.CL_delta_a * delta_a / (2 * aircraft.b)


def sideslip_system(aircraft: Aircraft, t, beta: float) -> VortexSystem:
    """Seed Fig. 1a at times ``t`` (s) after the wing starts at sideslip ``beta`` (rad).

    Both horseshoes trail along the relative wind, at angle beta to -X (toward -y for
    beta > 0, wind from the right), the central legs parallel to the tip legs. The panels
    carry :func:`sideslip_circulations`. t = inf gives the steady system.
    """
    geo = VortexGeometry.from_aircraft(aircraft)
    g_left, g_right = sideslip_circulations(aircraft, beta)
    direction = (-np.cos(beta), -np.sin(beta), 0.0)
    return horseshoe_system(geo, g_left, g_right, wake_length(aircraft, t), direction)


def aileron_system(aircraft: Aircraft, t, delta_a: float = 1.0) -> VortexSystem:
    """Seed Fig. 1b at times ``t`` (s) after a step of full-span aileron ``delta_a`` (rad).

    Left panel +Gamma_a, right panel -Gamma_a (:func:`aileron_circulation`), trailing
    along -X; the two central legs add to a double-strength vortex on the centreline.
    """
    geo = VortexGeometry.from_aircraft(aircraft)
    gamma_a = aileron_circulation(aircraft, delta_a)
    return horseshoe_system(geo, gamma_a, -gamma_a, wake_length(aircraft, t), (-1.0, 0.0, 0.0))
