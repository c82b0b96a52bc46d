"""Benchmark figures (``bayeslat bench``), each beside a baseline measured in the same run.

:func:`run_benchmarks` returns one JSON-ready dict. The figures:

* ``loglike_evals_per_s``: log-likelihood evaluations per second (one evaluation = one
  walker's ln p at the MLE's plug-in S, as the posterior calls it) for case I, 64
  walkers x 100 frequencies, through ``Likelihood.loglike`` on the whole batch
  (``_cpu``, ``_median_wall``: the same from the median CPU and wall times).
  Baselines: ``loglike_loop_evals_per_s``, a per-walker, per-frequency loop that builds
  A, B, C, Cd, D from the model's workspace for one walker and one frequency at a time
  and calls ``np.linalg.solve`` on each 4 x 4 system (the ratio is
  ``loglike_speedup_vs_loop``); ``loglike_loop_grid_workspace_evals_per_s``, the same
  loop with one workspace per walker on the whole grid (a kinder loop: only the solve and
  output map run per frequency); ``loglike_numpy_solve_evals_per_s``, the batched
  workspace with ``np.linalg.solve`` over the batch and dense output matrices (the hot
  path before the entry-by-entry LU). ``loglike_max_rel_difference`` checks that all four
  give the same numbers.
* ``twin_otter_mle_s``: wall time of the Twin Otter f1_017 MLE (equation-error start +
  ``mle.fit``, SIDPAC weighting, 13 parameters, 71 frequencies, from the spectra),
  fastest of 15 runs (median and CPU time beside); baseline
  ``sidpac_fdoe_reference_s`` (2.7 s: SIDPAC's fdoe on this problem under GNU Octave on a
  2-core machine, a quoted figure, not measured by this run).
* ``twin_otter_process_s``: the README's Twin Otter command (``bayeslat estimate
  totter_f1_017_data.mat --model III -o FIT.json``, default options, the data check
  included) as a whole process, cold Python start to FIT.json, fastest of 7 runs, of a
  copy of the package with its bytecode compiled (as ``pip install`` leaves it);
  ``twin_otter_process_no_bytecode_s`` the same with every bayeslat module compiled in
  the process (a checkout run with PYTHONDONTWRITEBYTECODE set), and
  ``twin_otter_process_first_run_s`` the run that writes the caches; baselines in the
  same run ``python_start_s`` (a bare ``python -c pass``) and
  ``import_numpy_s`` (``python -c "import numpy"``), and
  ``sidpac_fdoe_process_reference_s`` (2.87 s: SIDPAC's fdoe as a whole GNU Octave
  process on the same data, a quoted figure) with the ratio to it.
* ``process_noise_cost_ratio``: the process-noise log-likelihood (one gust channel, noise
  model fixed, no gradients) against the white one on the same 64 walkers x 100
  frequencies (target <= 2).
* ``ess1000_s``: seconds to 1000 effective samples of the slowest parameter of the case I
  posterior (18 parameters: 14 derivatives, 4 boundary terms) with the sampler's default
  moves and walkers (what ``bayeslat sample`` runs), one core (a child process pinned to
  one CPU, BLAS at one thread): burn-in time plus 1000 / (ESS per second of the kept
  chain), the ESS of each parameter the smaller of arviz's bulk ESS and
  steps x walkers / tau; ``ess1000_cpu_s`` the same from the child's CPU time (what the
  core would take if no other process shared it). Baselines ``ess1000_numpy_solve_s``:
  the same chain (same seed) on the numpy-solve likelihood; ``ess1000_de_s``: the
  differential-evolution moves alone.
* ``exponent_frequencies``, ``exponent_walkers``: slopes of log-log least-squares fits of
  the cost (median CPU time) of one batched evaluation against the number of frequencies
  (25-800, 64 walkers) and of walkers (8-256, 100 frequencies); ``_wall`` the same fit of
  the fastest wall times (equal on an idle machine; on a busy one a call of several ms is
  rarely left to run uninterrupted, which steepens it). The times per size are listed,
  and the same exponents of the numpy-solve path as baselines.
* ``peak_memory_mb``: ru_maxrss of a child process running ``bayeslat study paper
  --fast`` (Linux semantics: the largest single process of its tree), beside
  ``peak_memory_import_mb``, a child that only imports bayeslat and its dependencies.
  None, with ``peak_memory_error``, if the study does not run.

Every timing records the fastest call (the ``timeit`` convention: the cost when no other
process interrupts it), the median wall time and the median CPU time (``*_timings_s``);
``machine`` records cores, CPU affinity, the load averages at start and end, numpy, BLAS
and its thread count, so a figure taken on a busy machine can be read as such.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from bayeslat.data.frequency import FrequencyData
from bayeslat.bench_baselines import NumpySolveLikelihood, loop_loglike
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.process_noise import NoiseState, ProcessNoiseLikelihood
from bayeslat.datasets.twin_otter import data_folder
from bayeslat.names import DEFAULT_MOVES

#: the case I problem of the log-likelihood and ESS figures
CASE_I = {"aircraft": "navion-sweep30", "duration": 60.0, "band": (0.1, 10.5),
          "noise": 0.05, "seed": 7, "input": "paper"}
SIDPAC_FDOE_REFERENCE_S = 2.7
SIDPAC_FDOE_PROCESS_REFERENCE_S = 2.87
TARGETS = {"loglike_evals_per_s": 80000.0, "loglike_speedup_vs_loop": 30.0,
           "twin_otter_mle_s": 0.25, "ess1000_s": 3.0, "exponent_frequencies": 1.1,
           "exponent_walkers": 1.1, "process_noise_cost_ratio": 2.0,
           "twin_otter_process_s": 0.25}


# ----------------------------------------------------------------------------- entry
def run_benchmarks(quick: bool = False) -> dict:
    """Measure every figure of the module docstring; ``quick`` uses smaller sizes.

    Returns a dict of numbers, lists and strings (JSON-ready). A figure that cannot be
    measured here is None with a ``<figure>_error`` entry saying why.
    """
    t0 = time.perf_counter()
    out: dict = {"quick": bool(quick), "machine": machine_info()}
    out["machine"]["load_average_start"] = list(os.getloadavg())
    likelihood, fit_result = case_one()
    out.update(_loglike_figures(likelihood, fit_result, quick))
    out.update(_exponents(likelihood, fit_result, quick))
    out.update(_process_noise_figures(likelihood, fit_result, quick))
    out.update(_twin_otter(quick))
    out.update(_twin_otter_process(quick))
    out.update(_ess_figures(quick))
    out.update(_peak_memory(quick))
    out["targets"] = dict(TARGETS, peak_memory_mb=None)
    out["machine"]["load_average_end"] = list(os.getloadavg())
    out["benchmark_wall_s"] = time.perf_counter() - t0
    return out


def machine_info() -> dict:
    """Cores, CPU affinity, Python, numpy and BLAS (with its thread count)."""
    blas = {}
    try:
        config = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas = {"name": config.get("name"), "version": config.get("version")}
    except (TypeError, KeyError):      # numpy without show_config(mode=...)
        pass
    return {"cores": os.cpu_count(), "affinity": len(os.sched_getaffinity(0)),
            "python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "numpy": np.__version__, "blas": blas, "blas_threads": _blas_threads(),
            "thread_env": {k: os.environ[k] for k in ("OMP_NUM_THREADS",
                                                        "OPENBLAS_NUM_THREADS",
                                                        "MKL_NUM_THREADS") if k in os.environ}}


def _blas_threads() -> int | None:
    """OpenBLAS's thread count (threadpoolctl if installed, else numpy's bundled library)."""
    try:
        from threadpoolctl import threadpool_info

        counts = [i["num_threads"] for i in threadpool_info() if i.get("user_api") == "blas"]
        return counts[0] if counts else None
    except ImportError:
        from bayeslat.paper.executor import openblas_controls

        controls = openblas_controls()
        return int(controls[0][0]()) if controls else None


# ----------------------------------------------------------------------------- problems
def case_one(n_frequencies: int | None = None):
    """The case I likelihood on simulated 5 % noise data, and its MLE.

    A 60 s paper-input maneuver (case I truth, Duhamel simulation) transformed on the
    natural grid 2 pi k / 60 s over 0.1-10.5 rad/s: 100 frequencies, boundary term as 4
    nuisance parameters. ``n_frequencies`` other than 100 widens or narrows the band
    (same spacing).
    """
    from bayeslat.paper import experiments as paper
    from bayeslat.inference.mle import fit
    from bayeslat.model.lateral import LateralModel

    c = CASE_I
    band = c["band"]
    if n_frequencies is not None:
        band = (band[0], 2 * math.pi * (n_frequencies + 0.5) / c["duration"])
    settings = paper.StudySettings(aircraft=c["aircraft"], duration=c["duration"],
                                   input=c["input"])
    data = paper.simulate_truth(settings, noise=c["noise"], seed=c["seed"])
    likelihood = Likelihood(LateralModel(c["aircraft"], "I"), FrequencyData.from_flight(data, band))
    return likelihood, fit(likelihood, likelihood.theta0)


def walkers(fit_result, n: int, seed: int = 0) -> np.ndarray:
    """``n`` parameter vectors around the MLE (1 CRB Gaussian ball), as emcee holds them."""
    rng = np.random.default_rng(seed)
    return fit_result.values + fit_result.crb * rng.standard_normal((n, fit_result.values.size))


@dataclass(frozen=True)
class Timing:
    """Seconds per call: ``best`` (the fastest call: the cost when nothing else holds the
    CPU, as ``timeit`` reports), ``median`` wall time and ``cpu`` (median thread CPU time,
    which excludes waiting for a busy CPU)."""

    best: float
    median: float
    cpu: float
    calls: int


def time_calls(fn, min_time: float, min_calls: int = 3) -> tuple[Timing, object]:
    """Call ``fn`` (after one warm-up call) for ``min_time`` s and ``min_calls`` at least."""
    result = fn()
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < min_calls or time.perf_counter() - start < min_time:
        t, c = time.perf_counter(), time.thread_time()
        result = fn()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - t)
    return Timing(float(np.min(wall)), float(np.median(wall)), float(np.median(cpu)),
                  len(wall)), result


# ----------------------------------------------------------------------------- figures
def _process_noise_figures(likelihood: Likelihood, fit_result, quick: bool) -> dict:
    """Cost of the process-noise log-likelihood (one gust channel, noise model fixed, no
    gradients) against the white one, same walkers and frequencies."""
    R = np.real(np.diagonal(fit_result.noise_covariance)).copy()
    state = NoiseState(("beta_gust",), R, np.array([1e-5]), np.array([3.0]))
    P = ProcessNoiseLikelihood(likelihood, state.channels)
    S = fit_result.noise_covariance
    batch = walkers(fit_result, 64)
    min_time = 0.5 if quick else 3.0
    white, _ = time_calls(lambda: likelihood.loglike(batch, S), min_time, 20)
    gust, _ = time_calls(lambda: P.batch_per_frequency(batch, state).sum(-1), min_time, 20)
    return {"process_noise_loglike_evals_per_s": batch.shape[0] / gust.best,
            "process_noise_cost_ratio": gust.best / white.best,
            "process_noise_problem": {"disturbances": list(state.channels), "walkers": 64,
                                      "frequencies": int(likelihood.data.m),
                                      "baseline": "white plug-in log-likelihood, same batch"}}


def _loglike_figures(likelihood: Likelihood, fit_result, quick: bool) -> dict:
    S = fit_result.noise_covariance
    batch = walkers(fit_result, 64)
    old = NumpySolveLikelihood(likelihood.model, likelihood.data)
    min_time = 0.5 if quick else 3.0
    batched, reference = time_calls(lambda: likelihood.loglike(batch, S), min_time, 20)
    numpy_solve, old_values = time_calls(lambda: old.loglike(batch, S), min_time, 20)
    n_loop = 4 if quick else batch.shape[0]
    sub = batch[:n_loop]
    loop, loop_values = time_calls(lambda: loop_loglike(likelihood, sub, S), 0.0,
                                   1 if quick else 2)
    loop_grid, grid_values = time_calls(
        lambda: loop_loglike(likelihood, sub, S, grid_workspace=True), 0.0, 1 if quick else 3)
    diffs = [old_values - reference, loop_values - reference[:n_loop],
             grid_values - reference[:n_loop]]
    rel = max(float(np.max(np.abs(d) / np.abs(reference[:d.size]))) for d in diffs)
    nb = batch.shape[0]
    rate, loop_rate = nb / batched.best, n_loop / loop.best
    return {
        "loglike_evals_per_s": rate,
        "loglike_speedup_vs_loop": rate / loop_rate,
        "loglike_loop_evals_per_s": loop_rate,
        "loglike_loop_grid_workspace_evals_per_s": n_loop / loop_grid.best,
        "loglike_speedup_vs_loop_grid_workspace": rate * loop_grid.best / n_loop,
        "loglike_numpy_solve_evals_per_s": nb / numpy_solve.best,
        "loglike_speedup_vs_numpy_solve": numpy_solve.best / batched.best,
        "loglike_evals_per_s_cpu": nb / batched.cpu,
        "loglike_evals_per_s_median_wall": nb / batched.median,
        "loglike_timings_s": {"batched": asdict(batched), "numpy_solve": asdict(numpy_solve),
                              "loop": asdict(loop), "loop_grid_workspace": asdict(loop_grid)},
        "loglike_max_rel_difference": rel,
        "loglike_problem": {"case": "I", "walkers": int(nb),
                            "frequencies": int(likelihood.data.m),
                            "parameters": int(likelihood.n), "noise": "plug-in S (MLE)",
                            "loop_walkers_timed": n_loop},
    }


def _exponent(sizes, times) -> float:
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def _exponents(likelihood: Likelihood, fit_result, quick: bool) -> dict:
    S = fit_result.noise_covariance
    min_time = 0.2 if quick else 1.0
    freq_sizes = (25, 50, 100, 200) if quick else (25, 50, 100, 200, 400, 800)
    walker_sizes = (8, 16, 32, 64) if quick else (8, 16, 32, 64, 128, 256)
    out: dict = {}
    for label, cls in (("", Likelihood), ("_numpy_solve", NumpySolveLikelihood)):
        t_freq, t_walk = [], []
        for n in freq_sizes:
            L = cls(likelihood.model, _resized(likelihood.data, n))
            batch = walkers(fit_result, 64)
            t_freq.append(time_calls(lambda: L.loglike(batch, S), min_time, 5)[0])
        L = cls(likelihood.model, likelihood.data)
        for n in walker_sizes:
            batch = walkers(fit_result, n)
            t_walk.append(time_calls(lambda: L.loglike(batch, S), min_time, 5)[0])
        for axis, sizes, times in (("frequencies", freq_sizes, t_freq),
                                   ("walkers", walker_sizes, t_walk)):
            out[f"exponent_{axis}{label}"] = _exponent(sizes, [t.cpu for t in times])
            out[f"exponent_{axis}{label}_wall"] = _exponent(sizes, [t.best for t in times])
            out[f"exponent_{axis}{label}_ms"] = {
                str(n): {"cpu": 1e3 * t.cpu, "best_wall": 1e3 * t.best}
                for n, t in zip(sizes, times)}
    out["exponent_settings"] = ("log-log fit of the median CPU time of one call (_wall: of "
                                "the fastest wall time); frequencies at 64 walkers, walkers "
                                "at 100 frequencies")
    return out


def _resized(data: FrequencyData, n: int) -> FrequencyData:
    """The case I spectra tiled or cut to ``n`` frequencies on the same spacing."""
    reps = math.ceil(n / data.m)
    step = data.omega[1] - data.omega[0]
    omega = data.omega[0] + step * np.arange(n)
    return FrequencyData(omega=omega, Z=np.tile(data.Z, (reps, 1))[:n],
                         U=np.tile(data.U, (reps, 1))[:n], duration=data.duration,
                         natural=data.natural, detrended=data.detrended,
                         x_start=data.x_start, x_end=data.x_end,
                         band=(float(omega[0]), float(omega[-1])), source=data.source)


def _twin_otter(quick: bool) -> dict:
    from bayeslat.data.sidpac import load_twin_otter
    from bayeslat.inference.mle import equation_error_start, fit
    from bayeslat.model.lateral import LateralModel

    folder = data_folder()
    mat, ref = folder / "totter_f1_017_data.mat", folder / "reference.json"
    if not (mat.is_file() and ref.is_file()):
        return {"twin_otter_mle_s": None, "sidpac_fdoe_reference_s": SIDPAC_FDOE_REFERENCE_S,
                "twin_otter_mle_error": f"Twin Otter data not found in {folder} "
                                        "(set BAYESLAT_DATA)"}
    data, aircraft = load_twin_otter(mat)
    band = (2 * math.pi * 0.1, 2 * math.pi * 1.5 + 1e-9)
    fdata = FrequencyData.from_flight(data, band, step=2 * math.pi * 0.02, detrend=True)
    L = Likelihood(LateralModel(aircraft, "III"), fdata, noise="sidpac")
    timing, r = time_calls(lambda: fit(L, equation_error_start(L)), 0.0, 3 if quick else 15)
    reference = json.loads(ref.read_text())["frequency_domain_output_error"]
    sign = {"Clda": -1.0, "Cnda": -1.0}     # bayeslat's aileron sign is SIDPAC's negated
    dev = {n: abs(sign.get(n, 1.0) * r.value(n) - v) / reference["cramer_rao"][n]
           for n, v in reference["estimate"].items()}
    return {
        "twin_otter_mle_s": timing.best,
        "sidpac_fdoe_reference_s": SIDPAC_FDOE_REFERENCE_S,
        "twin_otter_speedup_vs_sidpac": SIDPAC_FDOE_REFERENCE_S / timing.best,
        "twin_otter_timings_s": {"bayeslat": asdict(timing)},
        "twin_otter_problem": {"parameters": len(r.names), "frequencies": int(fdata.m),
                               "noise": "sidpac", "iterations": int(r.iterations),
                               "converged": bool(r.converged)},
        "twin_otter_estimates": {n: r.value(n) for n in r.names},
        "twin_otter_max_deviation_in_published_bounds": max(dev.values()),
    }


def _twin_otter_process(quick: bool) -> dict:
    """Wall time of ``bayeslat estimate`` on the Twin Otter .mat as a fresh process.

    The package is copied (without bytecode) to a temporary folder and run from there:
    first with no bytecode cache (every bayeslat module compiled in the process), then,
    after one run has written the caches, as an installed package runs (pip compiles the
    bytecode at install time). The installed case is the figure.
    """
    mat = data_folder() / "totter_f1_017_data.mat"
    if not mat.is_file():
        return {"twin_otter_process_s": None,
                "twin_otter_process_error": f"{mat} not found (set BAYESLAT_DATA)"}
    runs = 3 if quick else 7
    with tempfile.TemporaryDirectory(prefix="bayeslat-bench-") as tmp:
        package = Path(tmp) / "site"
        shutil.copytree(Path(__file__).parent, package / "bayeslat",
                        ignore=shutil.ignore_patterns("__pycache__"))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(package)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
        no_cache = dict(env, PYTHONDONTWRITEBYTECODE="1")
        cached = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}
        fit_json = str(Path(tmp) / "fit.json")
        estimate = [sys.executable, "-c", "import sys; from bayeslat.cli import main; "
                    "sys.exit(main(sys.argv[1:]))", "estimate", str(mat), "--model", "III",
                    "-o", fit_json, "--force"]
        # run in the temporary folder: ``python -c`` puts the working folder first on the
        # path, and a checkout there would be imported instead of the copy
        where = subprocess.run([sys.executable, "-c", "import bayeslat; print(bayeslat.__file__)"],
                               env=no_cache, capture_output=True, text=True, cwd=tmp).stdout.strip()
        timings = {"no_bytecode": _process_seconds(estimate, runs, no_cache, tmp)}
        first = _process_seconds(estimate, 1, cached, tmp)          # writes the caches
        timings.update(estimate=_process_seconds(estimate, runs, cached, tmp),
                       python_start=_process_seconds([sys.executable, "-c", "pass"], runs),
                       import_numpy=_process_seconds([sys.executable, "-c", "import numpy"],
                                                     runs))
        copied = Path(where).is_relative_to(package)
    if not copied:
        return {"twin_otter_process_s": None,
                "twin_otter_process_error": f"the copy was not imported ({where})"}
    if None in (timings["estimate"], timings["no_bytecode"], first):
        return {"twin_otter_process_s": None,
                "twin_otter_process_error": "bayeslat estimate failed on the Twin Otter data"}
    best = timings["estimate"]
    return {"twin_otter_process_s": best,
            "twin_otter_process_no_bytecode_s": timings["no_bytecode"],
            "twin_otter_process_first_run_s": first,
            "twin_otter_process_package": where,
            "python_start_s": timings["python_start"],
            "import_numpy_s": timings["import_numpy"],
            "sidpac_fdoe_process_reference_s": SIDPAC_FDOE_PROCESS_REFERENCE_S,
            "twin_otter_process_ratio_to_sidpac": best / SIDPAC_FDOE_PROCESS_REFERENCE_S,
            "twin_otter_process_command": "bayeslat estimate totter_f1_017_data.mat "
                                          "--model III -o FIT.json"}


def _process_seconds(cmd, runs: int, env: dict | None = None, cwd=None) -> float | None:
    """Fastest wall time of ``runs`` runs of ``cmd`` (None if one fails)."""
    best = math.inf
    for _ in range(runs):
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, env=env, cwd=cwd)
        elapsed = time.perf_counter() - t
        if proc.returncode != 0:
            return None
        best = min(best, elapsed)
    return best


# ----------------------------------------------------------------------------- ESS
def _ess_figures(quick: bool) -> dict:
    """Run :func:`ess_on_one_core` in a child pinned to one CPU with one BLAS thread."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    code = ("import json, sys; from bayeslat.bench import ess_on_one_core; "
            "print(json.dumps(ess_on_one_core(quick=sys.argv[1] == '1')))")
    try:
        proc = subprocess.run([sys.executable, "-c", code, "1" if quick else "0"], env=env,
                              capture_output=True, text=True, timeout=3600)
    except subprocess.TimeoutExpired:
        return {"ess1000_s": None, "ess1000_error": "timed out after 3600 s"}
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        return {"ess1000_s": None, "ess1000_error": f"child failed: {tail[0]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def ess_on_one_core(quick: bool = False) -> dict:
    """Time to 1000 effective samples of every parameter of the case I posterior, sampled
    as ``bayeslat sample`` does it: the sampler's default moves and walkers.

    Pins the process to one CPU. A pilot run gives the largest autocorrelation time tau;
    the measured run discards ceil(10 tau) steps (the walkers start from a draw of
    N(MLE, covariance), the posterior's Gaussian approximation, so the burn-in only has
    to forget the difference between the two, which takes a few tau) and keeps
    max(100 tau, 1.2 x 1000 tau / walkers) steps: at least 50 tau even if the pilot
    underestimated tau twofold, so that tau itself is reliable (quick: 50 tau).
    ESS per parameter = min(arviz bulk ESS, kept steps x walkers / tau); time to 1000 =
    burn-in time + 1000 / (slowest ESS per second of the kept chain). Baselines (not
    quick): the measured run repeated (same seed) on the numpy-solve likelihood
    (``_numpy_solve``), and the same measurement with differential-evolution moves alone
    (``_de``, its own pilot).
    """
    from bayeslat.inference.posterior import Posterior  # as the sampler: only in the child

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    likelihood, fit_result = case_one()
    posterior = Posterior(likelihood, fit_result)
    figures, plan = _ess_run(posterior, DEFAULT_MOVES, quick, "")
    out = {"ess_problem": {"case": "I", "parameters": posterior.n,
                           "frequencies": int(likelihood.data.m), "noise": "plug-in S (MLE)",
                           "cpus": len(os.sched_getaffinity(0)), **plan}, **figures}
    if not quick:
        out.update(_ess_run(Posterior(NumpySolveLikelihood(likelihood.model, likelihood.data),
                                      fit_result), DEFAULT_MOVES, quick, "_numpy_solve",
                            plan)[0])
        de, out["ess_problem_de"] = _ess_run(posterior, "de", quick, "_de")
        out.update(de)
    return out


def _ess_run(posterior, moves: str, quick: bool, label: str, plan: dict | None = None):
    """The measured run with ``moves`` and the default walkers, its burn-in and kept steps
    from ``plan`` or else from a pilot run (see :func:`ess_on_one_core`): the figures under
    keys with ``label``, and the plan."""
    from bayeslat.inference.sampler import sample  # emcee and arviz: only in the child

    if plan is None:
        pilot = sample(posterior, steps=300 if quick else 1000, burn=100 if quick else 300,
                       seed=11, moves=moves)
        tau, walkers = float(np.nanmax(pilot.autocorr_time)), int(pilot.settings["walkers"])
        plan = {"moves": moves, "walkers": walkers, "pilot_tau_max": tau,
                "burn": math.ceil(10 * tau),
                "kept_steps": math.ceil(max(1.2 * 1000 / walkers, 50 if quick else 100) * tau)}
    burn, kept = plan["burn"], plan["kept_steps"]
    cpu0 = time.process_time()
    res = sample(posterior, steps=burn + kept, burn=burn, seed=12, moves=moves)
    cpu = time.process_time() - cpu0
    ess = np.minimum(res.ess, res.ess_tau)
    out: dict = {}
    for suffix, seconds in (("", res.elapsed_s), ("_cpu", cpu)):
        rate = float(np.min(ess)) / (seconds * kept / (burn + kept))
        out[f"ess1000{label}{suffix}_s"] = seconds * burn / (burn + kept) + 1000 / rate
        out[f"ess_per_s{label}{suffix}"] = rate
    out[f"ess_run{label}"] = {
        "wall_s": res.elapsed_s, "cpu_s": cpu, "min_ess": float(np.min(ess)),
        "slowest": res.names[int(np.argmin(ess))],
        "tau_max": float(np.nanmax(res.autocorr_time)),
        "mean_acceptance": float(np.mean(res.acceptance_fraction)),
        "converged": bool(res.converged), "warnings": list(res.warnings)}
    return out, plan


# ----------------------------------------------------------------------------- memory
def _peak_memory(quick: bool) -> dict:
    """ru_maxrss of a child running ``bayeslat study paper --fast``, and of a bare import."""
    imports = ("import bayeslat.cli, bayeslat.inference.sampler, bayeslat.inference.compare, "
               "bayeslat.inference.mle, bayeslat.sim.simulate")
    base, _, _ = _child_rss([sys.executable, "-c", imports], timeout=600)
    out = {"peak_memory_mb": None, "peak_memory_import_mb": base}
    if quick:
        out["peak_memory_error"] = "not measured in quick mode"
        return out
    with tempfile.TemporaryDirectory(prefix="bayeslat-bench-") as tmp:
        cmd = [sys.executable, "-c", "import sys; from bayeslat.cli import main; "
               "sys.exit(main(sys.argv[1:]))", "study", "paper", "--fast", "-o",
               str(Path(tmp) / "report")]
        rss, code, err = _child_rss(cmd, timeout=3600)
    if code != 0:
        out["peak_memory_error"] = (f"'bayeslat study paper --fast' exited with {code}: "
                                    f"{err}")
        return out
    out["peak_memory_mb"] = rss
    out["peak_memory_command"] = "bayeslat study paper --fast"
    return out


def _child_rss(cmd, timeout: float) -> tuple[float | None, int | None, str]:
    """(ru_maxrss in MB, exit code, last stderr line) of one child process."""
    with tempfile.TemporaryFile() as errfile:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errfile)
        deadline = time.monotonic() + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                proc.kill()
                _, status, usage = os.wait4(proc.pid, 0)
                proc.returncode = -9
                return None, None, f"timed out after {timeout:g} s"
            time.sleep(0.2)
        proc.returncode = os.waitstatus_to_exitcode(status)
        errfile.seek(0)
        lines = errfile.read().decode(errors="replace").strip().splitlines()
    # Linux reports ru_maxrss in kilobytes
    return usage.ru_maxrss / 1024, proc.returncode, (lines[-1] if lines else "")
