"""Control-input forms for simulated lateral maneuvers.

Every form is a function of a time grid ``t`` (s) returning an ``(n, 2)`` array
``[dr, da]`` in rad. Times are measured from ``t[0]``. Each input starts at zero, and
the maneuver ends before the record does, leaving a quiet tail (zero input) in which the
response decays; a form raises :class:`~bayeslat.errors.ModelError` when the record is
too short to hold it.

Pulse forms (``paper``, ``doublet``, ``3211``) switch between levels with a linear ramp
of ``ramp`` seconds that starts at each switch instant, so a pulse train keeps the area
of its ideal square wave (a doublet has exactly zero mean). The simulator joins the
samples linearly; with the defaults every corner falls on a 0.02 s grid.

Defaults suit a light airplane (Navion: Dutch roll 2.3-3.3 rad/s, roll mode ~9 /s): a
doublet half-width of 1 s puts its spectral peak near the Dutch roll (omega ~ 2.3/width),
a 3-2-1-1 unit of 0.7 s does the same for the 3211 (omega ~ 1.6/unit), and the multisine
band 0.4-10 rad/s covers the identification band. Amplitudes default to 3 deg.
"""

from __future__ import annotations

import inspect
from typing import Callable

import numpy as np
from scipy.optimize import minimize_scalar

from bayeslat.errors import ModelError

DEFAULT_AMPLITUDE = float(np.deg2rad(3.0))
_CHANNELS = ("dr", "da")


def _times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ModelError(f"input time grid must be a 1-D array of at least 2 samples, got shape {t.shape}")
    return t - t[0]


def _check_fits(name: str, end: float, tau: np.ndarray) -> None:
    if end > tau[-1]:
        raise ModelError(
            f"input '{name}' lasts until {end:g} s but the record is only {tau[-1]:g} s long; "
            "lengthen the record or shorten the input")


def _pulse_train(tau: np.ndarray, t0: float, widths, levels, ramp: float) -> tuple[np.ndarray, float]:
    """Levels held for ``widths`` from ``t0``, each switch a linear ramp of ``ramp`` s.

    Returns the signal on ``tau`` and the time it is back at zero.
    """
    widths = np.asarray(widths, dtype=float)
    if ramp < 0 or np.any(widths <= ramp):
        raise ModelError(f"pulse widths {widths.tolist()} s must exceed the ramp time {ramp} s (>= 0)")
    if t0 < 0:
        raise ModelError(f"input start {t0} s must be >= 0")
    switch = t0 + np.concatenate(([0.0], np.cumsum(widths)))
    before = np.concatenate(([0.0], levels))
    after = np.concatenate((levels, [0.0]))
    bp_t = np.ravel(np.column_stack((switch, switch + ramp)))
    bp_v = np.ravel(np.column_stack((before, after)))
    end = float(switch[-1] + ramp)
    return np.interp(tau, bp_t, bp_v, left=0.0, right=0.0), end


def _doublet(tau, t0, width, amplitude, ramp):
    return _pulse_train(tau, t0, [width, width], [amplitude, -amplitude], ramp)


def _order(first: str) -> tuple[int, int]:
    if first not in _CHANNELS:
        raise ModelError(f"first = {first!r}: expected 'dr' or 'da'")
    i = _CHANNELS.index(first)
    return i, 1 - i


def paper(t, *, amplitude_dr: float = DEFAULT_AMPLITUDE, amplitude_da: float = DEFAULT_AMPLITUDE,
          start: float = 1.0, width: float = 1.0, gap: float = 3.0, ramp: float = 0.1) -> np.ndarray:
    """Aileron doublet, then rudder doublet: our reconstruction of the paper's Fig. 5.

    The paper's Fig. 5 (its input time history) is lost in the OCR copy; the text says
    only "The control inputs used are as shown in Fig. 5". This form (the project's
    choice, offered beside doublet, 3211 and multisine) is a reconstruction, not the
    paper's input; the timing is ours.

    Parameters
    ----------
    t : array_like
        Time grid in s (measured from ``t[0]``).
    amplitude_dr, amplitude_da : float
        Doublet amplitudes in rad (default 3 deg).
    start : float
        Start of the aileron doublet, s.
    width : float
        Half-width of each doublet (time at +amplitude, then at -amplitude), s.
    gap : float
        Quiet time between the end of the aileron doublet and the rudder doublet, s.
    ramp : float
        Duration of each switch, s.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` array ``[dr, da]`` in rad. With the defaults: aileron 1-3.1 s,
        rudder 6.1-8.2 s.
    """
    return doublet(t, amplitude_dr=amplitude_dr, amplitude_da=amplitude_da, start=start,
                   width=width, gap=gap, ramp=ramp, first="da", name="paper")


def doublet(t, *, amplitude_dr: float = DEFAULT_AMPLITUDE, amplitude_da: float = DEFAULT_AMPLITUDE,
            start: float = 1.0, width: float = 1.0, gap: float = 3.0, ramp: float = 0.1,
            first: str = "dr", simultaneous: bool = False, name: str = "doublet") -> np.ndarray:
    """A doublet on each input: one after the other (default) or both at once.

    Sequential (default): a doublet on ``first`` (default the rudder) from ``start``,
    then, ``gap`` s after it ends, a doublet on the other input. ``simultaneous=True``
    starts both doublets at ``start`` (the inputs are then fully correlated: useful as a
    test, poor for identification). Each doublet has zero mean.

    Parameters
    ----------
    t : array_like
        Time grid in s (measured from ``t[0]``).
    amplitude_dr, amplitude_da : float
        Doublet amplitudes in rad (default 3 deg).
    start : float
        Start of the first doublet, s.
    width : float
        Half-width of each doublet, s.
    gap : float
        Quiet time between the two doublets when sequential, s.
    ramp : float
        Duration of each switch, s.
    first : {"dr", "da"}
        Input deflected first when sequential.
    simultaneous : bool
        Deflect both inputs at once.
    name : str
        The form's name in error messages (``paper`` is this form with ``first="da"``).

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` array ``[dr, da]`` in rad.
    """
    tau = _times(t)
    amplitude = (amplitude_dr, amplitude_da)
    i, j = _order(first)
    u = np.zeros((tau.size, 2))
    u[:, i], end = _doublet(tau, start, width, amplitude[i], ramp)
    second = start if simultaneous else end + gap
    u[:, j], end_j = _doublet(tau, second, width, amplitude[j], ramp)
    _check_fits(name, max(end, end_j), tau)
    return u


def input_3211(t, *, amplitude_dr: float = DEFAULT_AMPLITUDE, amplitude_da: float = DEFAULT_AMPLITUDE,
               start: float = 1.0, unit: float = 0.7, gap: float = 2.0, ramp: float = 0.1,
               first: str = "da") -> np.ndarray:
    """3-2-1-1 (Koehler; Morelli & Klein) on each input in turn.

    Pulses of 3, 2, 1 and 1 ``unit`` s at +, -, +, - amplitude, first on ``first``
    (default the aileron), then on the other input ``gap`` s after the first ends.
    Unlike a doublet a 3211 has a net area of one unit x amplitude, so it excites the
    spiral mode.

    Parameters
    ----------
    t : array_like
        Time grid in s (measured from ``t[0]``).
    amplitude_dr, amplitude_da : float
        Pulse amplitudes in rad (default 3 deg).
    start : float
        Start of the first 3211, s.
    unit : float
        Duration of the shortest pulse, s (default 0.7 s, omega ~ 1.6/unit ~ Dutch roll).
    gap : float
        Quiet time between the two 3211s, s.
    ramp : float
        Duration of each switch, s.
    first : {"dr", "da"}
        Input deflected first.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` array ``[dr, da]`` in rad. With the defaults: aileron 1-6 s,
        rudder 8-13 s.
    """
    tau = _times(t)
    amplitude = (amplitude_dr, amplitude_da)
    i, j = _order(first)
    widths = unit * np.array([3.0, 2.0, 1.0, 1.0])
    signs = np.array([1.0, -1.0, 1.0, -1.0])
    u = np.zeros((tau.size, 2))
    u[:, i], end = _pulse_train(tau, start, widths, amplitude[i] * signs, ramp)
    u[:, j], end = _pulse_train(tau, end + gap, widths, amplitude[j] * signs, ramp)
    _check_fits("3211", end, tau)
    return u


def relative_peak_factor(x: np.ndarray) -> float:
    """Relative peak factor (max - min) / (2 sqrt(2) rms): 1 for a single sinusoid."""
    x = np.asarray(x, dtype=float)
    return float((x.max() - x.min()) / (2 * np.sqrt(2) * np.sqrt(np.mean(x**2))))


def multisine_harmonics(period: float, band: tuple[float, float], n_inputs: int = 2) -> list[np.ndarray]:
    """Harmonic indices k (omega = 2 pi k / period) in ``band`` (rad/s), interleaved.

    Input j gets every ``n_inputs``-th harmonic starting at the j-th, so the inputs'
    frequency sets are disjoint and the inputs orthogonal over one period.
    """
    lo, hi = band
    if not 0 < lo < hi:
        raise ModelError(f"multisine band {band} rad/s: expected 0 < low < high")
    w0 = 2 * np.pi / period
    k = np.arange(max(1, int(np.ceil(lo / w0 - 1e-9))), int(np.floor(hi / w0 + 1e-9)) + 1)
    if k.size < 2 * n_inputs:
        raise ModelError(
            f"multisine band {band} rad/s holds only {k.size} harmonics of 2 pi/{period} s; "
            f"need at least {2 * n_inputs}: widen the band or lengthen the period")
    return [k[j::n_inputs] for j in range(n_inputs)]


def _sines(tau: np.ndarray, k: np.ndarray, phase: np.ndarray, period: float) -> np.ndarray:
    return np.sin(2 * np.pi * np.outer(tau, k) / period + phase).sum(axis=1)


def _optimise_phases(k: np.ndarray, period: float, iterations: int) -> np.ndarray:
    """Schroeder phases, then clipping iterations keeping the lowest relative peak factor.

    Each iteration clips the signal at 80 % of its peak and adopts the phases of the
    clipped signal's Fourier coefficients at the input's own harmonics (amplitudes stay
    flat), which lowers the peak factor (Van der Ouderaa; the RPF criterion is Morelli's).
    """
    n = k.size
    phase = -np.pi * np.arange(n) * (np.arange(n) + 1) / n  # Schroeder, flat spectrum
    m = max(1024, 16 * int(k.max()))
    grid = np.arange(m) * period / m
    best, best_rpf = phase, relative_peak_factor(_sines(grid, k, phase, period))
    for _ in range(iterations):
        x = _sines(grid, k, phase, period)
        level = 0.8 * np.abs(x).max()
        coef = np.fft.rfft(np.clip(x, -level, level))[k]
        phase = np.angle(coef) + np.pi / 2  # sin(w t + phi) has coefficient -j e^{j phi}
        rpf = relative_peak_factor(_sines(grid, k, phase, period))
        if rpf < best_rpf:
            best, best_rpf = phase, rpf
    return best


def _zero_start(k: np.ndarray, phase: np.ndarray, period: float) -> np.ndarray:
    """Shift the periodic signal in time so it starts at an upward zero crossing."""
    m = max(4096, 64 * int(k.max()))
    grid = np.arange(m + 1) * period / m
    x = _sines(grid, k, phase, period)
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    i = up[0]
    lo, hi = grid[i], grid[i + 1]
    for _ in range(60):  # bisection to round-off
        mid = 0.5 * (lo + hi)
        if _sines(np.array([mid]), k, phase, period)[0] < 0:
            lo = mid
        else:
            hi = mid
    shift = 0.5 * (lo + hi)
    return phase + 2 * np.pi * k * shift / period


def _peak(k: np.ndarray, phase: np.ndarray, period: float) -> float:
    """max |sum of sines| over a period: fine grid, then a bounded search at the best sample."""
    m = 64 * int(k.max())
    grid = np.arange(m) * period / m
    i = int(np.argmax(np.abs(_sines(grid, k, phase, period))))
    step = period / m
    found = minimize_scalar(lambda s: -abs(_sines(np.array([s]), k, phase, period)[0]),
                            bounds=(grid[i] - step, grid[i] + step), method="bounded",
                            options={"xatol": 1e-10 * period})
    return float(max(-found.fun, abs(_sines(grid[i:i + 1], k, phase, period)[0])))


def multisine(t, *, amplitude_dr: float = DEFAULT_AMPLITUDE, amplitude_da: float = DEFAULT_AMPLITUDE,
              start: float = 1.0, period: float = 15.0, band: tuple[float, float] = (0.4, 10.0),
              iterations: int = 50) -> np.ndarray:
    """Orthogonal optimised multisines on both inputs at once (Morelli's method).

    The harmonics k of 2 pi/``period`` inside ``band`` are dealt alternately to the
    rudder (k0, k0+2, ...) and the aileron (k0+1, ...), so the inputs share no frequency
    and are orthogonal over a period. Each input is a flat-spectrum sum of sines with
    Schroeder phases improved by ``iterations`` clipping steps to a low relative peak
    factor, then shifted in time to start at zero (a time shift keeps spectrum and peak
    factor); one full period is played from ``start`` and, being periodic, also ends at
    zero. Each input is scaled to a peak of its amplitude.

    Parameters
    ----------
    t : array_like
        Time grid in s (measured from ``t[0]``).
    amplitude_dr, amplitude_da : float
        Peak amplitudes in rad (default 3 deg).
    start : float
        Start of the multisine, s.
    period : float
        Length of the multisine (one period), s; sets the frequency resolution.
    band : (float, float)
        Frequency band in rad/s.
    iterations : int
        Peak-factor iterations.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` array ``[dr, da]`` in rad. Defaults: 1-16 s, harmonics 1-23 of
        0.419 rad/s (12 on the rudder, 11 on the aileron), relative peak factors ~1.1.
    """
    tau = _times(t)
    if period <= 0:
        raise ModelError(f"multisine period {period} s must be positive")
    _check_fits("multisine", start + period, tau)
    inside = (tau >= start) & (tau <= start + period)
    u = np.zeros((tau.size, 2))
    for j, (k, amplitude) in enumerate(zip(multisine_harmonics(period, band), (amplitude_dr, amplitude_da))):
        phase = _zero_start(k, _optimise_phases(k, period, iterations), period)
        peak = _peak(k, phase, period)
        u[inside, j] = amplitude / peak * _sines(tau[inside] - start, k, phase, period)
    return u


_FORMS: dict[str, Callable[..., np.ndarray]] = {
    "paper": paper,
    "doublet": doublet,
    "3211": input_3211,
    "multisine": multisine,
}

#: Input form name -> one-line description (``bayeslat list inputs``).
INPUT_FORMS = {
    "paper": "aileron doublet then rudder doublet (our reconstruction of the paper's lost Fig. 5)",
    "doublet": "a doublet on each input, rudder first then aileron (or simultaneous=True)",
    "3211": "3-2-1-1 pulse train on the aileron, then on the rudder",
    "multisine": "orthogonal optimised multisines on both inputs at once (Morelli), 0.4-10 rad/s",
}


def make_input(form: str, t, **kw) -> np.ndarray:
    """The input ``form`` (a key of :data:`INPUT_FORMS`) on the time grid ``t``.

    Parameters
    ----------
    form : str
        Input form name.
    t : array_like
        Time grid in s.
    **kw
        Keyword parameters of the form (see each form's function).

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` array ``[dr, da]`` in rad.
    """
    if form not in _FORMS:
        raise ModelError(f"unknown input form '{form}'; known forms: {', '.join(_FORMS)}")
    func = _FORMS[form]
    params = [p for p in inspect.signature(func).parameters if p != "t"]
    unknown = sorted(set(kw) - set(params))
    if unknown:
        raise ModelError(
            f"input form '{form}' has no parameter(s) {', '.join(unknown)}; its parameters: {', '.join(params)}")
    return func(t, **kw)
