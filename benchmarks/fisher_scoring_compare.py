"""Anderson-accelerated against plain Fisher scoring of the process-noise likelihood.

    python benchmarks/fisher_scoring_compare.py [N_SEEDS]

For each seed: a 30 s paper maneuver of navion-sweep30 with a first-order Dryden sideslip
gust (0.003 rad, 533 ft) and 2 % noise, generated with the case III model, and with the
case I model plus white roll process noise (model error and an undeclared disturbance);
the case III model is fitted with one gust channel and with three (beta_gust, r_gust,
p_process) from the white fit's noise. Prints, per fit, ln L, the convergence flag and the
iterations of both, and their difference in ln L and in bounds.
"""
import sys

import numpy as np

from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.estimate import white_state
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import equation_error_start, fit
from bayeslat.inference.process_noise import ProcessNoiseLikelihood
from bayeslat.model.lateral import LateralModel
from bayeslat.sim.simulate import simulate_flight
from bayeslat.sim.turbulence import Turbulence

AC = "navion-sweep30"
GUST = Turbulence("beta_gust", 0.003, L=533 * 0.3048)
ROLL = Turbulence("p_process", 0.3, spectrum="white")
CHANNELS = (("beta_gust",), ("beta_gust", "r_gust", "p_process"))

seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 10
for seed in range(seeds):
    for case, turbulence in (("III", [GUST]), ("I", [GUST, ROLL])):
        record = simulate_flight(AC, input="paper", case=case, noise=0.02, seed=seed,
                                 duration=30.0, dt=0.02, turbulence=turbulence,
                                 turbulence_seed=seed)
        L = Likelihood(LateralModel(AC, "III"), FrequencyData.from_flight(record, (0.1, 10.0)))
        white = fit(L, equation_error_start(L))
        for channels in CHANNELS:
            P = ProcessNoiseLikelihood(L, channels)
            lower, upper = P.bounds()
            start = P.start(white.values, white_state(L, white.noise_covariance))
            runs = {}
            for depth in (5, 0):
                P.anderson_depth = depth
                runs[depth] = P.fit(start, lower, upper)
            (psi, ll, F, ok, it), (psi0, ll0, F0, ok0, it0) = runs[5], runs[0]
            with np.errstate(all="ignore"):
                bound = np.sqrt(np.diag(np.linalg.pinv(F0)))
            apart = np.nanmax(np.abs(psi - psi0) / np.where(bound > 0, bound, np.inf))
            print(f"seed {seed} data {case:3s} channels {len(channels)}: accelerated "
                  f"ln L {ll:.6f} {'converged' if ok else 'NOT converged'} in {it:3d} | plain "
                  f"{ll0:.6f} {'converged' if ok0 else 'NOT converged'} in {it0:3d} | "
                  f"d ln L {ll - ll0:+.2e}, apart {apart:.1e} bounds", flush=True)
