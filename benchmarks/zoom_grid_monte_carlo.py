"""Monte Carlo of the bounds on a zoom grid (0.1257 rad/s on a 30 s record, 5 % white noise).

    python benchmarks/zoom_grid_monte_carlo.py N_SEEDS
"""
import numpy as np, sys
from dataclasses import replace
from bayeslat.model.lateral import LateralModel
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit, equation_error_start
from bayeslat.sim.simulate import simulate_flight, add_noise
n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
clean = simulate_flight("navion-sweep30", input="paper", case="III", noise=0.0, duration=30.0, dt=0.02)
model = LateralModel("navion-sweep30", "III")
est, crb, rec = [], [], []
for seed in range(n):
    d = replace(clean, outputs=add_noise(clean.outputs, 0.05, seed))
    fd = FrequencyData.from_flight(d, (0.1, 10.0), step=0.1257)
    L = Likelihood(model, fd)
    r = fit(L, equation_error_start(L))
    est.append(r.values[:L.n_model]); crb.append(r.crb[:L.n_model]); rec.append(r.bounds[:L.n_model])
est, crb, rec = map(np.array, (est, crb, rec))
sd = est.std(0, ddof=1)
for i, nme in enumerate(model.param_names):
    print(f"{nme:6s} sd/crb {sd[i]/crb[:,i].mean():.2f}  sd/bound {sd[i]/rec[:,i].mean():.2f}")
print("mean sd/crb", np.mean(sd/crb.mean(0)), "mean sd/bound", np.mean(sd/rec.mean(0)))
print(r.bound_method)
