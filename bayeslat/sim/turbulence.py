"""Atmospheric turbulence and process noise for the simulator: seeded stationary disturbances.

Channels (:data:`bayeslat.names.DISTURBANCES`) and their units: ``beta_gust`` the lateral
gust sideslip beta_g = v_g/U (rad), ``p_gust`` and ``r_gust`` gust gradients entering the
aerodynamic roll and yaw rates (rad/s), ``p_process`` and ``r_process`` angular
accelerations added to the roll and yaw equations (rad/s^2).

Each channel is a stationary Gaussian process of standard deviation sigma with a chosen
two-sided power spectral density Phi(omega) per rad/s, sigma^2 = (1/2 pi) int Phi domega,
and time constant tau = L/U (or given directly):

- ``"dryden1"`` (first-order Dryden): autocorrelation sigma^2 exp(-|t|/tau),
  Phi = sigma^2 2 tau / (1 + (omega tau)^2); shaping filter sigma sqrt(2 tau)/(1 + tau s);
- ``"dryden2"`` (Dryden lateral form): autocorrelation sigma^2 exp(-|t|/tau)(1 - |t|/(2 tau)),
  Phi = sigma^2 tau (1 + 3 (omega tau)^2) / (1 + (omega tau)^2)^2; shaping filter
  sigma sqrt(tau) (1 + sqrt(3) tau s)/(1 + tau s)^2;
- ``"white"``: independent samples of variance sigma^2, i.e. white noise band-limited to
  the sample rate, Phi = sigma^2 dt for |omega| < pi/dt (sigma depends on dt).

Generation is exact at the samples. The shaping filter x' = A x + B xi, y = C x, driven by
unit white noise (E xi(t) xi(t') = delta(t - t')), is discretised on the sample interval:
x_{k+1} = e^{A dt} x_k + w_k with w_k ~ N(0, Q), Q = P - e^{A dt} P e^{A' dt} and P the
stationary covariance (A P + P A' + B B' = 0); x_0 ~ N(0, P), so the record is stationary
from its first sample. For one state this is the AR(1) y_{k+1} = a y_k + sigma
sqrt(1 - a^2) n_k, a = exp(-dt/tau).

Between samples the simulator holds every input, disturbances included, linear. The
continuous disturbance it integrates is therefore the piecewise-linear interpolant of the
exact samples, whose spectrum is sinc^4(omega dt/2) sum_m Phi(omega + 2 pi m/dt)
(sinc x = sin x / x). Relative to Phi the hold removes (omega dt)^2/6 and the aliases
add (omega dt)^2/12 where omega tau >> 1, (dt/tau)^2/12 (dryden1) or (dt/tau)^2/4
(dryden2) where omega tau << 1, and nothing for white noise. At dt = 0.02 s and 10 rad/s
that is -0.3 % for the Dryden forms and -0.7 % for white noise; with tau >= 1 s it stays
within 1e-4 below 1 rad/s.

Seeds: channel ``c`` draws from ``SeedSequence(seed, spawn_key=(i,))``, i its index in
DISTURBANCES, so one channel's history depends only on the seed, its own specification
and the grid (adding a channel leaves the others unchanged), and never on global state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from bayeslat.errors import ModelError
from bayeslat.names import DISTURBANCES

#: power spectral densities offered
SPECTRA = ("dryden1", "dryden2", "white")
#: units of each channel, as written in metadata keys
DISTURBANCE_UNITS = {"beta_gust": "rad", "p_gust": "rad_s", "r_gust": "rad_s",
                     "p_process": "rad_s2", "r_process": "rad_s2"}


@dataclass(frozen=True)
class Turbulence:
    """One disturbance channel: a stationary Gaussian process (see module doc).

    Parameters
    ----------
    channel : str
        One of :data:`bayeslat.names.DISTURBANCES`.
    sigma : float
        Standard deviation in the channel's unit (rad, rad/s or rad/s^2), >= 0.
    tau_s : float, optional
        Correlation time tau, s (Dryden spectra; give this or ``L``).
    L : float, optional
        Scale length, m: tau = L/U at the airspeed U of the simulation.
    spectrum : {"dryden1", "dryden2", "white"}
        Power spectral density; white noise takes neither ``tau_s`` nor ``L``.
    """

    channel: str
    sigma: float
    tau_s: float | None = None
    L: float | None = None
    spectrum: str = "dryden1"

    def __post_init__(self):
        if self.channel not in DISTURBANCES:
            raise ModelError(f"unknown disturbance channel {self.channel!r}; expected one of "
                             f"{', '.join(DISTURBANCES)}")
        if self.spectrum not in SPECTRA:
            raise ModelError(f"{self.channel}: unknown spectrum {self.spectrum!r}; expected one "
                             f"of {', '.join(SPECTRA)}")
        if not 0 <= _number(self.sigma) < math.inf:
            raise ModelError(f"{self.channel}: sigma = {self.sigma!r}; expected a finite "
                             f"number >= 0 in {DISTURBANCE_UNITS[self.channel]}")
        given = [(name, v) for name, v in (("tau_s", self.tau_s), ("L", self.L)) if v is not None]
        if self.spectrum == "white":
            if given:
                raise ModelError(f"{self.channel}: white noise has no time scale; got "
                                 f"{given[0][0]} = {given[0][1]!r}")
            return
        if len(given) != 1:
            raise ModelError(f"{self.channel}: spectrum {self.spectrum} needs exactly one of "
                             "tau_s (s) and L (m)")
        name, value = given[0]
        if not 0 < _number(value) < math.inf:
            raise ModelError(f"{self.channel}: {name} = {value!r}; expected a positive finite "
                             f"number in {'s' if name == 'tau_s' else 'm'}")

    def tau(self, U: float) -> float | None:
        """Correlation time in s at airspeed ``U`` (m/s); None for white noise."""
        if self.spectrum == "white":
            return None
        return float(self.tau_s) if self.tau_s is not None else float(self.L) / float(U)

    def psd(self, omega, U: float, dt: float | None = None) -> np.ndarray:
        """Two-sided power spectral density Phi(omega) per rad/s (``dt`` for white noise)."""
        w = np.abs(np.asarray(omega, dtype=float))
        s2 = float(self.sigma) ** 2
        if self.spectrum == "white":
            if dt is None:
                raise ModelError(f"{self.channel}: the white-noise density needs the sample interval")
            return np.where(w < math.pi / dt, s2 * dt, 0.0)
        x = w * self.tau(U)
        if self.spectrum == "dryden1":
            return s2 * 2 * self.tau(U) / (1 + x**2)
        return s2 * self.tau(U) * (1 + 3 * x**2) / (1 + x**2) ** 2

    def sample(self, n: int, dt: float, U: float, rng: np.random.Generator,
               batch: tuple[int, ...] = ()) -> np.ndarray:
        """``n`` samples at interval ``dt`` of the stationary process: ``(*batch, n)``."""
        if self.spectrum == "white":
            return float(self.sigma) * rng.standard_normal(batch + (n,))
        A, B, C = self._shaping_filter(U)
        P = solve_continuous_lyapunov(A, -np.outer(B, B))
        step = expm(A * dt)
        Q = P - step @ P @ step.T
        z = rng.standard_normal(batch + (n, A.shape[0]))
        x = np.empty_like(z)
        x[..., 0, :] = z[..., 0, :] @ _square_root(P).T
        drive = z[..., 1:, :] @ _square_root(Q).T
        for k in range(1, n):
            x[..., k, :] = x[..., k - 1, :] @ step.T + drive[..., k - 1, :]
        return x @ C

    def _shaping_filter(self, U: float):
        """(A, B, C) of the filter whose output under unit white noise has this spectrum."""
        a = 1.0 / self.tau(U)
        sigma = float(self.sigma)
        if self.spectrum == "dryden1":
            return np.array([[-a]]), np.array([1.0]), np.array([sigma * math.sqrt(2 * a)])
        A = np.array([[0.0, 1.0], [-a * a, -2 * a]])       # 1/(s + a)^2, controllable form
        C = sigma * math.sqrt(1 / a) * np.array([a * a, math.sqrt(3) * a])
        return A, np.array([0.0, 1.0]), C

    def metadata(self, U: float) -> dict:
        """Metadata entries describing this disturbance (keys name the unit)."""
        key = f"turbulence_{self.channel}"
        out = {f"{key}_spectrum": self.spectrum,
               f"{key}_sigma_{DISTURBANCE_UNITS[self.channel]}": float(self.sigma)}
        if self.spectrum != "white":
            out[f"{key}_tau_s"] = self.tau(U)
        if self.L is not None:
            out[f"{key}_L_m"] = float(self.L)
        return out


def _number(value) -> float:
    """``value`` as a float, or NaN if it is not a real number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _square_root(P: np.ndarray) -> np.ndarray:
    """A factor F with F F' = P of a symmetric positive semi-definite P (round-off clipped)."""
    values, vectors = np.linalg.eigh(0.5 * (P + P.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def check_channels(turbulence: Sequence[Turbulence]) -> None:
    """Refuse anything but Turbulence items, and a channel given twice."""
    seen = set()
    for item in turbulence:
        if not isinstance(item, Turbulence):
            raise ModelError(f"turbulence item {item!r}: expected a Turbulence")
        if item.channel in seen:
            raise ModelError(f"disturbance channel {item.channel} given twice; expected each "
                             "channel at most once")
        seen.add(item.channel)


def histories(turbulence: Sequence[Turbulence], t: np.ndarray, U: float,
              seed: int | np.random.SeedSequence = 0) -> dict[str, np.ndarray]:
    """The disturbances' time histories on the uniform grid ``t``, by channel.

    Parameters
    ----------
    turbulence : sequence of Turbulence
        The channels (each at most once).
    t : array_like
        Uniform time grid, s.
    U : float
        Airspeed, m/s (tau = L/U).
    seed : int or numpy.random.SeedSequence
        Root of the channels' random streams (see module doc).
    """
    check_channels(turbulence)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ModelError(f"time grid of shape {t.shape}: expected 1-D with at least 2 samples")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if isinstance(seed, np.random.SeedSequence):
        root = seed
    elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        root = np.random.SeedSequence(int(seed))
    else:
        raise ModelError(f"turbulence seed {seed!r}: expected an integer >= 0 or a SeedSequence")
    out = {}
    for item in turbulence:
        stream = np.random.SeedSequence(root.entropy, spawn_key=tuple(root.spawn_key)
                                        + (DISTURBANCES.index(item.channel),))
        out[item.channel] = item.sample(t.size, dt, U, np.random.default_rng(stream))
    return out
