"""The approximate indicial forms of the paper (Eqs. 1-4), with dimensionless constants.

Reading chosen (docs/decisions.md): every constant is dimensionless in the travel
variable tau = 2 u t / c_r (twice the root chords travelled by the free stream), so the
constants do not depend on speed. The starting vortex, which moves at u/2, is then
tau/4 root chords behind the bound vortex. Geometry enters in root chords:

- ``x_fin`` = fin a.c. distance behind the wing-root bound vortex / c_r (the paper's l_v/c_r
  in Eq. 1), ``h_fin`` = fin a.c. height above the wing plane / c_r (the paper's z_v);
- ``x_tail`` = (l - ybar tan Lambda)/c_r of Eq. 3: with q = x_tail - 1 - tau/4 the pole
  q = 0 falls where the starting vortex passes the stabilator panel a.c., so x_tail is
  that a.c.'s distance behind the bound vortex in root chords PLUS one (the paper's
  "- c_r"; see docs/vortex.md).

Eq1  d_sigma1 = ss [1 - D e^{-E tau^2}] - F tan(L) / [(x_fin - G - tau/4)^2 + (H h_fin)^2]
Eq2  d_sigma2 = ss [1 - I e^{-J tau^2 - K x_fin tau}]
Eq3  d_eps    = ss alpha_delta [1 - L q/(q^2 + h^2) - M e^{-N tau}],  q = x_tail - 1 - tau/4
     (the paper's L/q, regularised with a finite passing height h in chords; h -> 0 gives
     the printed form, whose transform exists only as a principal value, and whose time
     response to a step diverges like ln|t - t*|)
Eq4  dC_y     = -a_v [1 - y e^{-z tau_v}],  tau_v = 2 u t / c_v

Each form evaluates in physical time t (s) and gives the time-domain constants that the
Laplace transforms (``bayeslat.aero.transforms``) need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SidewashBetaForm:
    """Eq. 1: indicial sidewash at the fin for a unit step in sideslip."""

    ss: float          # (d sigma / d beta)_ss
    D: float
    E: float
    F: float
    G: float
    H: float
    sweep: float       # wing quarter-chord sweep Lambda, rad
    x_fin: float       # fin a.c. behind the bound vortex, root chords
    h_fin: float       # fin a.c. above the wing plane, root chords
    c_r: float         # root chord, m
    u: float           # speed, m/s

    @property
    def time_constants(self) -> dict[str, float]:
        """a, b, d, g of P1 = a_v [ss D s Gauss(s) + s g Lor(s)] (``bayeslat.aero.transforms``).

        The two terms of Eq. 1 in seconds: e^{-a t^2} and g / ((t - b)^2 + d^2).
        """
        k = 2 * self.u / self.c_r
        scale = 4 / k  # x_fin - G - tau/4 = (k/4) (b - t)
        return {
            "a": self.E * k**2,
            "b": (self.x_fin - self.G) * scale,
            "d": self.H * self.h_fin * scale,
            "g": self.F * np.tan(self.sweep) * scale**2,
        }

    def __call__(self, t: np.ndarray) -> np.ndarray:
        tau = 2 * self.u * np.asarray(t, dtype=float) / self.c_r
        lor = (self.x_fin - self.G - tau / 4) ** 2 + (self.H * self.h_fin) ** 2
        return self.ss * (1 - self.D * np.exp(-self.E * tau**2)) - self.F * np.tan(self.sweep) / lor


@dataclass(frozen=True)
class SidewashAileronForm:
    """Eq. 2: indicial sidewash at the fin for a unit step in aileron."""

    ss: float          # (d sigma / d delta_a)_ss
    I: float  # noqa: E741 - the paper's name
    J: float
    K: float
    x_fin: float
    c_r: float
    u: float

    @property
    def time_constants(self) -> dict[str, float]:
        """f, h of Eq. 2 in seconds: e^{-f t^2 - h t}."""
        k = 2 * self.u / self.c_r
        return {"f": self.J * k**2, "h": self.K * self.x_fin * k}

    def __call__(self, t: np.ndarray) -> np.ndarray:
        tau = 2 * self.u * np.asarray(t, dtype=float) / self.c_r
        return self.ss * (1 - self.I * np.exp(-self.J * tau**2 - self.K * self.x_fin * tau))


@dataclass(frozen=True)
class DownwashAileronForm:
    """Eq. 3: indicial down/upwash at a stabilator panel for a unit step in aileron."""

    ss: float          # (d eps / d alpha)_{l,ss}
    alpha_delta: float
    L: float
    M: float
    N: float
    x_tail: float      # (l - ybar tan Lambda) / c_r: tail distance / c_r + 1
    h_pass: float      # regularising passing height, root chords (0: principal value)
    c_r: float
    u: float

    @property
    def time_constants(self) -> dict[str, float]:
        """t_star, h, n, ell: L q/(q^2+h^2) = ell (t*-t)/((t-t*)^2 + h_t^2), e^{-n t}."""
        k = 2 * self.u / self.c_r
        scale = 4 / k  # q = (k/4) (t* - t)
        return {
            "t_star": (self.x_tail - 1) * scale,
            "h": self.h_pass * scale,
            "ell": self.L * scale,
            "n": self.N * k,
        }

    def __call__(self, t: np.ndarray) -> np.ndarray:
        tau = 2 * self.u * np.asarray(t, dtype=float) / self.c_r
        q = self.x_tail - 1 - tau / 4
        if self.h_pass == 0:
            with np.errstate(divide="ignore"):
                pole = 1.0 / q
        else:
            pole = q / (q**2 + self.h_pass**2)
        return self.ss * self.alpha_delta * (1 - self.L * pole - self.M * np.exp(-self.N * tau))


@dataclass(frozen=True)
class FinBuildupForm:
    """Eq. 4: indicial side force build-up of the fin, per unit step of its angle."""

    a_v: float
    y: float
    z: float
    c_v: float
    u: float

    @property
    def rate(self) -> float:
        """Decay rate 2 z u / c_v in 1/s."""
        return 2 * self.z * self.u / self.c_v

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return -self.a_v * (1 - self.y * np.exp(-self.rate * t))


@dataclass(frozen=True)
class SampledIndicial:
    """An indicial response known only at samples (e.g. the "exact" Biot-Savart one).

    Linear interpolation between samples; beyond the last sample it equals ``ss``, the
    steady value it tends to (the record must be long enough for that to hold).
    """

    t: np.ndarray
    values: np.ndarray
    ss: float

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, dtype=float), self.t, self.values, right=self.ss)


@dataclass(frozen=True)
class UnsteadyForms:
    """The indicial functions of one airplane: what cases I and II need.

    Each slot holds a callable indicial function of time with an ``ss`` attribute (a
    fitted form above or a :class:`SampledIndicial`). ``downwash_aileron`` includes
    alpha_delta (its steady value is ``ss * alpha_delta`` for the form). The frequency-
    domain terms follow generically (docs/model.md section 4):
    P1 = a_v (sigma_beta_ss - s L{d_sigma1}), P2 = a_v s L{d_sigma2}, P3 = a_t s L{d_eps}.
    """

    sidewash_beta: object
    sidewash_aileron: object
    downwash_aileron: object
    fin_buildup: FinBuildupForm | None = None


def steady_value(indicial: object) -> float:
    """The t -> infinity value of an indicial function (alpha_delta included for Eq. 3)."""
    if isinstance(indicial, DownwashAileronForm):
        return indicial.ss * indicial.alpha_delta
    if isinstance(indicial, FinBuildupForm):
        return -indicial.a_v
    return float(indicial.ss)
