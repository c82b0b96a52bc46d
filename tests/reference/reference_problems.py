"""The estimation problems whose results the behaviour-equality test stores.

Each entry: a likelihood (model + frequency data + noise form) and a function that fits it
from the package's own start. The Twin Otter problem is the top-level README.md's (f1_017, model III,
SIDPAC weighting, 0.1-1.5 Hz in 0.02 Hz steps); the Table 1 problems are cases I, II and
III on the paper's 5 %-noise maneuver (seed 1) with a 60 s record, shorter than the
paper's 120 s to keep the test fast.
"""

import math

from bayeslat.datasets.twin_otter import data_folder

TWIN_OTTER = data_folder() / "totter_f1_017_data.mat"


def problems():
    from bayeslat.data.sidpac import load_twin_otter
    from bayeslat.inference.likelihood import Likelihood
    from bayeslat.data.frequency import FrequencyData
    from bayeslat.inference.mle import equation_error_start, fit
    from bayeslat.model.lateral import LateralModel
    from bayeslat.paper.experiments import StudySettings, simulate_truth

    out = {}
    if TWIN_OTTER.exists():
        data, aircraft = load_twin_otter(TWIN_OTTER)
        band = (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9)
        fdata = FrequencyData.from_flight(data, band, step=2 * math.pi * 0.02, detrend=True)
        L = Likelihood(LateralModel(aircraft, "III"), fdata, noise="sidpac")
        out["twin_otter"] = (L, lambda L=L: fit(L, equation_error_start(L)))
    settings = StudySettings(duration=60.0)
    data = simulate_truth(settings, noise=0.05, seed=1)
    fdata = FrequencyData.from_flight(data, settings.band)
    for case in ("I", "II", "III"):
        L = Likelihood(LateralModel(settings.aircraft, case), fdata, noise=settings.noise_form)
        out[f"table1_case_{case}"] = (L, lambda L=L: fit(L, equation_error_start(L)))
    return out
