"""Data compatibility: per-channel bias, scale factor and time skew from the kinematics.

Before estimating, the measured channels must agree with each other through the
kinematics alone, whatever the aerodynamics. With the package's state equations (SI,
rad; a_y in g; alpha0, theta0 and U of the flight condition)::

    phi'  = p + tan(theta0) r                                           (roll)
    beta' = (g/U) a_y + sin(alpha0) p - cos(alpha0) r + (g cos(theta0)/U) phi   (sideslip)

the second being the beta row of the lateral model with q S CY/(m U) = g a_y / U. Each
channel is modelled as recorded = s x(t - tau) + b about its true signal x. Both
equations are homogeneous, so only ratios of scale factors and differences of skews are
seen: the roll equation gives s_phi/s_p and tau_p - tau_phi, the sideslip equation
s_beta/s_c and tau_c - tau_beta for c = a_y, r, phi. The five channels' values follow
with one gauge, chosen so that most channels are right (the median of the five log
scales and of the five skews is zero, then the mean over the channels that agree with
it): one wrong channel stands out against the other four.

Method: equation error in the time domain. Every channel is smoothed with the same
Savitzky-Golay filter (a linear filter applied to both sides keeps the equations) and
differentiated consistently (:func:`_smoothed`), the ends are dropped, and each equation is a linear regression of the
left side's derivative on the right side's signals, their derivatives (skew: x(t + tau)
= x + tau x') and a constant (bias). The fit is iterated: the channels are corrected by
the current calibration (scaled, shifted by a cubic spline, offset) and refitted until
the corrections vanish, so large errors (degrees for radians, a flipped sign) and skews
of several samples are found exactly. Standard errors are Newey-West (Bartlett weights),
which keep them honest for the coloured residuals of smoothing, turbulence and the vane's
gust reading. Biases: the roll equation's constant is the roll-rate gyro's bias; the
sideslip equation's constant is reported as the a_y bias (a yaw-rate or bank-angle offset
is indistinguishable from it); beta, r and phi offsets are not seen (null). Skews: a_y's
is not estimated (null; taken as beta's): a_y carries a small share of beta' for most
airplanes (5 % for the Navion), its derivative is noise-dominated, and a sideslip gust
reaches both the vane and the side force, so its timing and, under a sideslip gust
comparable to the maneuver, its scale factor are poorly determined.

Verdicts: a scale factor within its bound of a unit factor (180/pi: degrees or deg/s
given for rad or rad/s; pi/180; 9.81 or 32.17: m/s^2 or ft/s^2 given for g; their
inverses) and far from 1 is a unit error, a negative one a sign error; both make the
data unusable (:meth:`CheckResult.refusal`). Other scale factors, skews and biases
outside both their bound and a practical tolerance are reported only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from bayeslat.aircraft import Aircraft
from bayeslat.data.record import UNITS, FlightData, median
from bayeslat.data.spline import spline_values
from bayeslat.errors import DataError
from bayeslat.names import OUTPUT_NAMES

G0 = 9.80665
#: recorded/true factors that name a unit error, per channel: (verdict label, factor)
UNIT_FACTORS = {
    "beta": (("deg", 180 / math.pi), ("pi/180", math.pi / 180)),
    "phi": (("deg", 180 / math.pi), ("pi/180", math.pi / 180)),
    "p": (("deg/s", 180 / math.pi), ("pi/180", math.pi / 180)),
    "r": (("deg/s", 180 / math.pi), ("pi/180", math.pi / 180)),
    "ay": (("m/s^2", G0), ("ft/s^2", G0 / 0.3048), ("1/9.81", 1 / G0),
           ("1/32.17", 0.3048 / G0)),
}
#: what each unit label means, for messages
_CAUSE = {"deg": "degrees given for rad", "deg/s": "deg/s given for rad/s",
          "pi/180": "57.3 times too small (converted to rad twice?)",
          "m/s^2": "m/s^2 given for g", "ft/s^2": "ft/s^2 given for g",
          "1/9.81": "9.81 times too small (divided by g twice?)",
          "1/32.17": "32.2 times too small"}
#: findings need both significance (this many standard errors) and a practical size
SIGNIFICANCE = 4.0
#: how close (relative, or within 3 sd) a scale factor must come to a unit factor
UNIT_TOLERANCE = 0.15
SCALE_TOLERANCE = 0.1
SKEW_TOLERANCE_S = 0.05
#: skews are sought within this many seconds
MAX_SKEW_S = 1.0
#: biases worth reporting, in the channel's expected unit (0.2 deg/s; 0.01 g)
BIAS_TOLERANCE = {"p": math.radians(0.2), "ay": 0.01}
#: sideslip-equation channels whose skew is estimated: a_y carries a small share of beta'
#: and its derivative is noise-dominated and shares the gust with the vane (see module doc)
_TIMED = ("r", "phi")
#: channels whose bias the kinematics see (see module doc)
_BIASED = ("p", "ay")


@dataclass(frozen=True)
class ChannelCheck:
    """One channel: recorded = scale x(t - skew_s) + bias, each with its standard error.

    ``bias`` is in the channel's recorded unit (None where the kinematics do not see
    it; ``skew_s`` likewise, for a_y); ``verdict`` is ``"ok"`` or findings joined by ``+``: ``unit:LABEL``
    (:data:`UNIT_FACTORS`), ``sign``, ``scale``, ``skew``, ``bias``.
    """

    name: str
    bias: float | None
    bias_sd: float | None
    scale: float
    scale_sd: float
    skew_s: float | None
    skew_sd: float | None
    verdict: str
    cause: str

    @property
    def refused(self) -> bool:
        """Whether the channel has a unit or sign error."""
        return any(f == "sign" or f.startswith("unit:") for f in self.verdict.split("+"))


@dataclass(frozen=True)
class CheckResult:
    """The compatibility check of one or more records (one calibration for all)."""

    channels: dict[str, ChannelCheck]
    sources: tuple[str, ...]
    iterations: int
    residual_rms: dict[str, float]
    window_s: float

    def as_dict(self) -> dict:
        """The CHECK.json document."""
        return {
            "channels": {c.name: {"bias": [c.bias, c.bias_sd], "scale": [c.scale, c.scale_sd],
                                  "skew_s": [c.skew_s, c.skew_sd], "verdict": c.verdict,
                                  "cause": c.cause, "unit": UNITS[c.name]}
                         for c in self.channels.values()},
            "sources": list(self.sources), "iterations": self.iterations,
            "residual_rms": self.residual_rms, "window_s": self.window_s,
            "equations": ["phi' = p + tan(theta0) r",
                          "beta' = (g/U) ay + sin(alpha0) p - cos(alpha0) r "
                          "+ (g cos(theta0)/U) phi"],
            "refused": self.refusal(),
        }

    def refusal(self) -> str | None:
        """One line naming the first channel with a unit or sign error, or None."""
        for c in self.channels.values():
            if c.refused:
                return (f"data check: channel '{c.name}' scale factor {c.scale:.4g} +- "
                        f"{c.scale_sd:.2g} against the kinematics: {c.cause} (fix the "
                        "channel or pass --no-check)")
        return None

    def notes(self) -> list[str]:
        """The findings that do not refuse the data, one short phrase each."""
        return [f"{c.name} {c.cause}" for c in self.channels.values()
                if c.verdict != "ok" and not c.refused]

    def table(self) -> str:
        """A printable table of the channels."""
        lines = [f"{'channel':8s} {'bias':>20s} {'scale':>18s} {'skew s':>18s}  verdict"]
        for c in self.channels.values():
            bias = "-" if c.bias is None else f"{c.bias:.3g} +- {c.bias_sd:.2g}"
            skew = "-" if c.skew_s is None else f"{c.skew_s:.3f} +- {c.skew_sd:<6.2g}"
            lines.append(f"{c.name:8s} {bias:>20s} {c.scale:>8.4g} +- {c.scale_sd:<6.2g} "
                         f"{skew:>18s}  {c.verdict}")
        return "\n".join(lines)


@dataclass(frozen=True)
class _Kinematics:
    U: float
    g: float
    alpha0: float
    theta0: float


def check(records: FlightData | Sequence[FlightData], aircraft: Aircraft | Sequence[Aircraft],
          *, window_s: float = 1.2, max_iterations: int = 10) -> CheckResult:
    """Check the channels of ``records`` against the kinematics (see module doc).

    Parameters
    ----------
    records : FlightData or sequence of FlightData
        One maneuver or several of the same airplane and sensors (one calibration).
    aircraft : Aircraft or sequence of Aircraft
        The airplane at each record's flight condition (U, g, alpha0, theta0 are used).
    window_s : float
        Length of the Savitzky-Golay smoothing and differentiating window, s.
    max_iterations : int
        Most refits of the calibration.

    Returns
    -------
    CheckResult

    Raises
    ------
    DataError
        If a record is too short for the smoothing window.
    """
    records = [records] if isinstance(records, FlightData) else list(records)
    aircraft = [aircraft] * len(records) if isinstance(aircraft, Aircraft) else list(aircraft)
    kin = [_Kinematics(k.U, k.g, k.alpha0, k.theta0) for k in (a.constants() for a in aircraft)]
    n = len(OUTPUT_NAMES)
    log_scale, sign, skew, bias = np.zeros(n), np.ones(n), np.zeros(n), np.zeros(n)
    for iteration in range(1, max_iterations + 1):
        cal = {c: (sign[k] * math.exp(log_scale[k]), bias[k], skew[k])
               for k, c in enumerate(OUTPUT_NAMES)}
        fits = [_fit(*system) for system in _equations(records, kin, cal, window_s)]
        step = _calibration_step(*fits)
        bias += np.abs(np.exp(log_scale)) * sign * step["bias"]
        new_log, log_sd = _gauged(log_scale + step["log"], step["log_cov"],
                                  math.log(1 + SCALE_TOLERANCE))
        new_skew, skew_sd = _gauged(skew + step["skew"], step["skew_cov"], SKEW_TOLERANCE_S)
        new_skew = np.clip(new_skew, -MAX_SKEW_S, MAX_SKEW_S)
        sign = sign * step["sign"]
        sign = sign * (1.0 if sign.sum() > 0 else -1.0)
        change = max(np.max(np.abs(new_log - log_scale)), np.max(np.abs(new_skew - skew)))
        log_scale, skew = new_log, new_skew
        if change < 1e-5:
            break
    channels = {}
    for k, c in enumerate(OUTPUT_NAMES):
        scale = sign[k] * math.exp(log_scale[k])
        seen = c in _BIASED
        timed = c != "ay"
        channels[c] = _verdict(c, scale, abs(scale) * log_sd[k], skew[k] if timed else None,
                               skew_sd[k] if timed else None,
                               bias[k] if seen else None,
                               abs(scale) * step["bias_sd"][k] if seen else None)
    rms = {eq: float(np.sqrt(np.mean(fit[3] ** 2))) for eq, fit in zip(("roll", "sideslip"), fits)}
    return CheckResult(channels, tuple(r.source for r in records), iteration, rms, window_s)


def savgol_cubic(x: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay smoothing of ``x`` by cubics over an odd ``window`` of samples.

    Every sample is replaced by the value at its centre of the least-squares cubic through
    the ``window`` samples around it; the first and last ``window // 2`` samples by the
    values of the cubic fitted to the first and last window (``scipy.signal.savgol_filter``
    with ``polyorder=3``, ``mode="interp"``, written here to keep scipy.signal out of
    the estimate's start-up).
    """
    half = window // 2
    offsets = np.arange(-half, half + 1, dtype=float)
    vander = np.vander(offsets, 4)
    hat = vander @ np.linalg.pinv(vander)      # projection of a window onto cubics
    out = np.lib.stride_tricks.sliding_window_view(x, window) @ hat[half]
    return np.concatenate([hat[:half] @ x[:window], out, hat[half + 1:] @ x[-window:]])


def _smoothed(data: FlightData, cal: dict, window: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per channel the corrected (scaled, shifted, offset) signal and its derivative.

    The signal is smoothed (Savitzky-Golay, cubic), then differentiated by the central
    difference (x[n+1] - x[n-1])/(2 dt) and averaged by Simpson's weights (1, 4, 1)/6,
    the integral of the derivative over the same two steps: x' = p holds between the two
    to fourth order in omega dt, where a Savitzky-Golay derivative against its own
    smoothing differs at second order in omega times the window.
    """
    t, dt = data.t, data.dt
    out = {}
    for c in OUTPUT_NAMES:
        scale, bias, skew = cal[c]
        recorded = data.channel(c)
        if skew:
            recorded = spline_values(t, recorded, np.clip(t + skew, t[0], t[-1]))
        x = savgol_cubic((recorded - bias) / scale, window)
        mean, slope = np.zeros_like(x), np.zeros_like(x)
        mean[1:-1] = (x[:-2] + 4 * x[1:-1] + x[2:]) / 6
        slope[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
        out[c] = (mean, slope)
    return out


def _equations(records, kin, cal, window_s):
    """The stacked regressions (y, X, record boundaries) of the roll and sideslip equations."""
    rows = {"roll": ([], []), "sideslip": ([], [])}
    reach = max(abs(cal[c][2]) for c in OUTPUT_NAMES)
    for data, k in zip(records, kin):
        window = 2 * int(round(window_s / data.dt / 2)) + 1
        trim = window // 2 + int(math.ceil(reach / data.dt)) + 1
        if data.t.size <= 2 * trim + 20:
            raise DataError(f"{data.source}: {data.t.size} samples are too few for the data "
                            f"check's {window_s:g} s window; expected more than {2 * trim + 20}")
        s = _smoothed(data, cal, window)
        y = s["phi"][1] - math.tan(k.theta0) * s["r"][0]
        roll = [s["p"][0], s["p"][1], np.ones_like(y)]
        gain = {"ay": k.g / k.U, "r": -math.cos(k.alpha0), "phi": k.g * math.cos(k.theta0) / k.U}
        sideslip = ([gain[c] * s[c][0] for c in gain] + [gain[c] * s[c][1] for c in _TIMED]
                    + [np.full_like(y, gain["ay"])])
        for name, lhs, cols in (("roll", y, roll),
                                ("sideslip", s["beta"][1] - math.sin(k.alpha0) * s["p"][0], sideslip)):
            rows[name][0].append(lhs[trim:-trim])
            rows[name][1].append(np.column_stack(cols)[trim:-trim])
    for ys, xs in rows.values():
        yield np.concatenate(ys), np.vstack(xs), np.cumsum([0] + [y.size for y in ys])


def _fit(y, X, bounds):
    """Least squares with Newey-West covariance: (coefficients, covariance, bounds, residual)."""
    scale = np.sqrt(np.sum(X**2, axis=0))
    scale[scale == 0] = 1.0
    Xs = X / scale
    coef_s, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    e = y - Xs @ coef_s
    bread = np.linalg.pinv(Xs.T @ Xs)
    meat = np.zeros((X.shape[1], X.shape[1]))
    for a, b in zip(bounds[:-1], bounds[1:]):
        u = Xs[a:b] * e[a:b, None]
        lags = max(1, int(round(4 * (b - a) ** (1 / 3))))
        meat += u.T @ u
        for lag in range(1, min(lags, b - a - 1) + 1):
            gamma = u[lag:].T @ u[:-lag]
            meat += (1 - lag / (lags + 1)) * (gamma + gamma.T)
    cov = bread @ meat @ bread
    return coef_s / scale, cov / np.outer(scale, scale), bounds, e


def _calibration_step(roll, sideslip) -> dict[str, np.ndarray]:
    """The calibration's corrections from the two fits, per channel relative to beta.

    ``log``, ``skew`` (offsets of log|scale| and skew, beta's zero) with covariances
    ``log_cov``, ``skew_cov``; ``sign``; ``bias`` and ``bias_sd`` in the corrected unit.
    """
    (cr, Vr, *_), (cs, Vs, *_) = roll, sideslip
    # roll columns: p, p', 1; sideslip columns: ay, r, phi, r', phi', constant.
    # Per term [ay, r, phi, p]: the coefficient c (the ratio of scales) and e = c tau
    # (a_y untimed: tau = 0).
    fits = [(cs, Vs, 0, None), (cs, Vs, 1, 3), (cs, Vs, 2, 4), (cr, Vr, 0, 1)]
    log_var, skew_var, tau = [], [], []
    for c, V, i, j in fits:
        log_var.append(V[i, i] / c[i] ** 2)
        if j is None:
            tau.append(0.0)
            skew_var.append(0.0)
            continue
        g = np.array([-c[j] / c[i] ** 2, 1 / c[i]])
        tau.append(c[j] / c[i])
        skew_var.append(float(g @ V[np.ix_([i, j], [i, j])] @ g))
    ratio = np.array([c[i] for c, _, i, _ in fits])
    tau = np.array(tau)
    # channels (beta, p, r, phi, ay) as sums of the terms: p's goes through phi
    A = np.array([[0, 0, 0, 0], [0, 0, 1, 1], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0.0]])
    with np.errstate(divide="ignore"):
        log_ratio = np.log(np.abs(ratio))
    bias = np.zeros(len(OUTPUT_NAMES))
    bias_sd = np.zeros(len(OUTPUT_NAMES))
    p, ay = OUTPUT_NAMES.index("p"), OUTPUT_NAMES.index("ay")
    bias[p], bias_sd[p] = -cr[2] / cr[0], math.sqrt(Vr[2, 2]) / abs(cr[0])
    bias[ay], bias_sd[ay] = -cs[5] / cs[0], math.sqrt(Vs[5, 5]) / abs(cs[0])
    return {"log": -A @ log_ratio, "log_cov": A @ np.diag(log_var) @ A.T,
            "skew": A @ tau, "skew_cov": A @ np.diag(skew_var) @ A.T,
            "sign": np.prod(np.where(A > 0, np.sign(ratio), 1.0), axis=1),
            "bias": bias, "bias_sd": bias_sd}


def _gauged(offsets, cov, tolerance):
    """Offsets minus the gauge: the mean of those that agree with the median; and sds."""
    if not np.all(np.isfinite(offsets)):
        return np.zeros_like(offsets), np.full_like(offsets, np.inf)
    sd = np.sqrt(np.diag(cov))
    centred = offsets - median(offsets)
    agree = np.abs(centred) <= np.maximum(SIGNIFICANCE * sd, tolerance)
    weights = np.where(agree, 1.0, 0.0)
    weights /= weights.sum()
    G = np.eye(offsets.size) - np.outer(np.ones(offsets.size), weights)
    return G @ offsets, np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0.0))


def _verdict(name, scale, scale_sd, skew, skew_sd, bias, bias_sd) -> ChannelCheck:
    """The findings of one channel (see module doc)."""
    findings, causes = [], []
    size, log_sd = abs(scale), scale_sd / abs(scale) if scale else math.inf
    off_one = abs(math.log(size)) > max(SIGNIFICANCE * log_sd, math.log(1 + SCALE_TOLERANCE))
    if scale < 0 and abs(scale) > SIGNIFICANCE * scale_sd:
        findings.append("sign")
        causes.append("sign flipped")
    for label, factor in UNIT_FACTORS[name]:
        if off_one and abs(math.log(size / factor)) <= max(3 * log_sd, UNIT_TOLERANCE):
            findings.append(f"unit:{label}")
            causes.append(f"scale {scale:.4g} looks like {_CAUSE[label]}")
            break
    else:
        if off_one:
            findings.append("scale")
            causes.append(f"scale factor {scale:.3g} +- {scale_sd:.2g}")
    if skew is not None and abs(skew) > max(SIGNIFICANCE * skew_sd, SKEW_TOLERANCE_S):
        findings.append("skew")
        causes.append(f"{'lags' if skew > 0 else 'leads'} the other channels by "
                      f"{abs(skew):.3f} +- {skew_sd:.2g} s")
    if bias is not None:
        expected = bias / scale
        if abs(bias) > SIGNIFICANCE * bias_sd and abs(expected) > BIAS_TOLERANCE[name]:
            findings.append("bias")
            causes.append(f"bias {bias:.3g} +- {bias_sd:.2g} {UNITS[name]}")
    return ChannelCheck(name, bias, bias_sd, float(scale), float(scale_sd),
                        None if skew is None else float(skew),
                        None if skew is None else float(skew_sd), "+".join(findings) or "ok",
                        "; ".join(causes) or "consistent with the kinematics")
