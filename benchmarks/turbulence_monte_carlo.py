"""Monte Carlo of the bounds under time-domain turbulence: prints sd/CRB, sd/bound, bias/bound.

    python benchmarks/turbulence_monte_carlo.py FIRST_SEED N_SEEDS [SPECTRUM CHANNEL SIGMA]

Defaults: a first-order Dryden gust in beta, 0.003 rad rms, 533 ft, 2 % noise, model III,
30 s records of the paper's maneuver, the noise model chosen by evidence.
"""
import numpy as np, sys, time
from bayeslat.model.lateral import LateralModel
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.estimate import estimate
from bayeslat.sim.simulate import simulate_flight
from bayeslat.sim.turbulence import Turbulence
n0, n = int(sys.argv[1]), int(sys.argv[2])
spec = sys.argv[3] if len(sys.argv) > 3 else "dryden1"
chan = sys.argv[4] if len(sys.argv) > 4 else "beta_gust"
sigma = float(sys.argv[5]) if len(sys.argv) > 5 else 0.003
turb = [Turbulence(chan, sigma, L=533*0.3048, spectrum=spec)] if spec != "white" else [Turbulence(chan, sigma, spectrum="white")]
model = LateralModel("navion-sweep30", "III")
est, crb, rec, dec = [], [], [], []
t0 = time.time()
for seed in range(n0, n0+n):
    d = simulate_flight("navion-sweep30", input="paper", case="III", noise=0.02, seed=seed, duration=30.0, dt=0.02, turbulence=turb, turbulence_seed=seed)
    L = Likelihood(model, FrequencyData.from_flight(d, (0.1, 10.0)))
    r = estimate(L, process_noise="auto")
    k = L.n_model
    est.append(r.values[:k]); crb.append(r.crb[:k]); rec.append(r.bounds[:k])
    dec.append(tuple(t["disturbance"] for t in r.noise_model.get("tests", []) if t["accepted"]))
est, crb, rec = map(np.array, (est, crb, rec))
sd = est.std(0, ddof=1); bias = est.mean(0) - model.theta0
for i, nme in enumerate(model.param_names):
    print(f"{nme:6s} sd/crb {sd[i]/crb[:,i].mean():.2f}  sd/bound {sd[i]/rec[:,i].mean():.2f} bias/bound {bias[i]/rec[:,i].mean():+.2f}")
from collections import Counter
print(Counter(dec)); print("time", time.time()-t0)
