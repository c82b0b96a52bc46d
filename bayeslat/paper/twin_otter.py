"""The diagnosis loop on the NASA Twin Otter flight data (maneuvers f1_017 and f1_014)."""

from __future__ import annotations

import math
from pathlib import Path

from bayeslat.data.sidpac import load_twin_otter
from bayeslat.data.frequency import FrequencyData
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.loop.report import LoopResult
from bayeslat.model.lateral import LateralModel


def twin_otter_loop(data_dir, *, band: tuple[float, float] | None = None,
                    step: float | None = None, detrend: bool = True, noise: str = "diagonal",
                    alpha: float = 0.01, progress=None) -> LoopResult:
    """The loop on the NASA Twin Otter: estimate on f1_017, validate on f1_014.

    ``data_dir`` holds SIDPAC's ``totter_f1_017_data.mat`` and ``totter_f1_014_data.mat``.
    Base model: the paper's simple model, i.e. case III with no Ixz inertia coupling,
    alpha0 = theta0 = 0, the kinematic a_y and no biases; Cyp and Cyda held fixed (as in
    SIDPAC's model). Defaults: 0.1-1.5 Hz on the natural grid 2 pi k/T (independent
    Fourier values: honest statistics) with end-point detrending, so no bias or drift
    can be seen (they are not offered). Both fits are replayed in the time domain.
    """
    data_dir = Path(data_dir)
    est, ac = load_twin_otter(data_dir / "totter_f1_017_data.mat")
    val, ac_val = load_twin_otter(data_dir / "totter_f1_014_data.mat")
    simple = dict(Ixz=0.0, alpha0=0.0, theta0=0.0)
    ac, ac_val = ac.with_values(**simple), ac_val.with_values(**simple)
    band = band or (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9)
    model = LateralModel(ac, "III", ay="kinematic")
    fdata = FrequencyData.from_flight(est, band, step=step, detrend=detrend)
    settings = LoopSettings(noise=noise, alpha=alpha, progress=progress)
    return diagnose(model, fdata, settings, flight=est, validate=val, validate_aircraft=ac_val)
