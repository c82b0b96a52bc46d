"""The paper's estimation experiments: Tables 1-3 and Fig. 7, as functions.

Simulated "truth" is always case I (all unsteady terms, time-domain Duhamel simulation).
The estimation models are case I (all unsteady terms), case II (the time lags omitted:
the vortex system acts at its steady value) and case III (the steady vortex system omitted
too). The studies of :mod:`bayeslat.paper.studies` call these functions and show the
tables beside the paper's numbers (:mod:`bayeslat.paper.published`).

Record length. The unsteady memory (the Lorentzian tail of Eq. 1 decays like 1/t^2) is
not a finite state, so the boundary term of a record that ends away from trim cannot
carry it; and the swept-wing airplane's spiral mode (-0.043 1/s) takes ~25 s to fade.
Records are therefore 120 s long by default (the maneuver itself takes the first 9 s):
then noise-free case I recovers every derivative to < 1e-4 (tests/test_paper.py).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from bayeslat.aero.forms import SampledIndicial, UnsteadyForms, steady_value
from bayeslat.aero.indicial import unsteady_forms
from bayeslat.aircraft import load_aircraft
from bayeslat.model.equivalent import (AILERON_DERIVATIVES, aileron_offsets, as_equivalent,
                                       equivalent_derivatives)
from bayeslat.data.record import FlightData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.mle import FitResult, equation_error_start, fit
from bayeslat.model.lateral import LateralModel
from bayeslat.paper.executor import executor_options, run_tasks
from bayeslat.paper.published import TABLE1_CASE2, TABLE1_CASE3
from bayeslat.sim.simulate import add_noise, simulate, simulate_flight

CASES = ("I", "II", "III")


@dataclass(frozen=True)
class StudySettings:
    """What every estimation study shares."""

    aircraft: str = "navion-sweep30"
    band: tuple[float, float] = (0.1, 10.0)
    duration: float = 120.0
    dt: float = 0.02
    input: str = "paper"
    noise_form: str = "diagonal"


@dataclass(frozen=True)
class CaseFit:
    """One estimation: which case, on which data, and its result."""

    case: str
    noise: float
    seed: int
    input: str
    result: FitResult

    def estimates(self) -> dict[str, float]:
        return {n: self.result.value(n) for n in self.result.names[:self.result.n_model]}

    def bounds(self) -> dict[str, float]:
        return {n: self.result.bound(n) for n in self.result.names[:self.result.n_model]}


def simulate_truth(settings: StudySettings, *, noise: float = 0.0, seed: int = 0,
                   input: str | None = None, clean: FlightData | None = None) -> FlightData:
    """Case I data (the paper: "the simulated data always contained the unsteady effects")."""
    if clean is None:
        clean = simulate_flight(settings.aircraft, input=input or settings.input, case="I",
                                noise=0.0, duration=settings.duration, dt=settings.dt)
    if noise == 0:
        return clean
    meta = dict(clean.metadata)
    meta.update(noise=float(noise), seed=int(seed))
    return replace(clean, outputs=add_noise(clean.outputs, noise, seed), metadata=meta)


def estimate_case(data: FlightData, case: str, settings: StudySettings,
                  start: np.ndarray | None = None) -> FitResult:
    """Frequency-domain output-error MLE of one model case on one maneuver."""
    model = LateralModel(settings.aircraft, case)
    fdata = FrequencyData.from_flight(data, settings.band)
    L = Likelihood(model, fdata, noise=settings.noise_form)
    return fit(L, equation_error_start(L) if start is None else start)


@dataclass(frozen=True)
class EstimateTask:
    """One task of an estimation study: simulate a maneuver (its own noise seed),
    estimate one model case.

    The maneuver is ``truth_case`` (the paper's studies: case I) flown with ``input``;
    the estimate is the frequency-domain MLE of model ``case`` on ``band`` (rad/s) with
    the equation-error start (:func:`estimate_case`).
    """

    case: str
    seed: int
    noise: float = 0.05
    input: str = "paper"
    aircraft: str = "navion-sweep30"
    truth_case: str = "I"
    duration: float = 120.0
    dt: float = 0.02
    band: tuple[float, float] = (0.1, 10.0)
    noise_form: str = "diagonal"


@functools.lru_cache(maxsize=8)
def _clean_maneuver(aircraft: str, input: str, case: str, duration: float, dt: float):
    """The noise-free maneuver of a task, simulated once per process."""
    return simulate_flight(aircraft, input=input, case=case, noise=0.0, duration=duration,
                           dt=dt)


def estimate(task: EstimateTask) -> FitResult:
    """Run one :class:`EstimateTask`: the case's :class:`~bayeslat.inference.mle.FitResult`.

    The noisy maneuver equals ``simulate_flight(..., noise=task.noise, seed=task.seed)``
    (the same noise draw on the same clean response), simulated once per process.
    """
    settings = StudySettings(aircraft=task.aircraft, band=tuple(task.band),
                             duration=task.duration, dt=task.dt, input=task.input,
                             noise_form=task.noise_form)
    clean = _clean_maneuver(task.aircraft, task.input, task.truth_case, task.duration, task.dt)
    data = simulate_truth(settings, noise=task.noise, seed=task.seed, clean=clean)
    return estimate_case(data, task.case, settings)


def estimate_tasks(cases: Sequence[str], seeds: Sequence[int], inputs: Sequence[str] = ("paper",),
                   **common) -> list[EstimateTask]:
    """EstimateTasks for inputs x seeds x cases (that order, cases fastest)."""
    return [EstimateTask(case=c, seed=int(s), input=f, **common)
            for f, s, c in itertools.product(inputs, seeds, cases)]


def table1(settings: StudySettings = StudySettings(), noises=(0.0, 0.05, 0.10),
           seed: int = 1) -> list[CaseFit]:
    """Every case at every noise level on the same (case I) maneuver."""
    clean = simulate_truth(settings)
    out = []
    for noise in noises:
        data = simulate_truth(settings, noise=noise, seed=seed, clean=clean)
        for case in CASES:
            out.append(CaseFit(case, float(noise), seed, settings.input,
                               estimate_case(data, case, settings)))
    return out


def truth(settings: StudySettings = StudySettings()) -> dict[str, float]:
    """The true steady derivatives of the study airplane."""
    return dict(load_aircraft(settings.aircraft).derivatives)


def equivalents(settings: StudySettings = StudySettings()) -> dict[str, float]:
    """True equivalent aileron derivatives C'' (Eq. 18) of the study airplane."""
    return equivalent_derivatives(settings.aircraft)


def table2(fits: list[CaseFit], settings: StudySettings = StudySettings(),
           noise: float = 0.0) -> dict[str, dict[str, float]]:
    """True equivalent aileron derivatives vs the case II and III estimates as equivalents."""
    offsets = aileron_offsets(settings.aircraft)
    true_eq = equivalents(settings)
    steady = truth(settings)
    rows = {}
    for name in AILERON_DERIVATIVES:
        row = {"steady": steady[name], "true_equivalent": true_eq[name]}
        for f in fits:
            if f.noise == noise and f.case in ("II", "III"):
                row[f.case] = as_equivalent(f.estimates(), f.case, offsets)[name]
        rows[name] = row
    return rows


def table3(settings: StudySettings = StudySettings(), forms=("paper", "3211"),
           noise: float = 0.05, seeds=(1, 2, 3), **executor) -> dict[str, dict[str, float]]:
    """% change of the estimates between two input forms, per case.

    Each form's estimate is the mean over the given noise seeds, so that the change
    measures the systematic dependence on the input rather than one noise draw. The
    tasks (forms x seeds x cases) run through :func:`bayeslat.paper.executor.run_tasks`:
    ``executor`` takes its ``scheduler``/``dask_workers``/``processes`` (default: the
    environment's, see :func:`bayeslat.paper.executor.executor_options`, else a local pool).
    """
    common = dict(noise=noise, aircraft=settings.aircraft, duration=settings.duration,
                  dt=settings.dt, band=tuple(settings.band), noise_form=settings.noise_form)
    tasks = estimate_tasks(CASES, seeds, forms, **common)
    results = run_tasks(estimate, tasks, **(executor or executor_options()))
    runs: dict[tuple[str, str], list] = {}
    for task, r in zip(tasks, results):
        runs.setdefault((task.input, task.case), []).append(r)
    means = {}
    for key, fits in runs.items():
        names = fits[0].names[:fits[0].n_model]
        means[key] = {n: float(np.mean([r.value(n) for r in fits])) for n in names}
    a, b = forms[0], forms[1]
    out = {}
    for case in CASES:
        out[case] = {n: 100 * abs(means[b, case][n] - means[a, case][n]) /
                     max(abs(means[a, case][n]), 1e-12) for n in means[a, case]}
    return out


def bias_decomposition(settings: StudySettings = StudySettings(), case: str = "II",
                       names=("Cyb", "Cyp", "Clr", "Cnp", "Cnr", "Cyda", "Clda", "Cnda"),
                       clean: FlightData | None = None):
    """Which unsteady term drives each case II/III bias: one lag at a time.

    Data are simulated with all steady vortex terms but only ONE of the three time lags
    (sidewash from beta, Eq. 1; aileron sidewash, Eq. 2; aileron downwash, Eq. 3) and
    fitted with ``case``; the other lags are replaced by their steady values. ``clean``:
    the noise-free case I maneuver (:func:`simulate_truth`), the "all lags" data, if
    already simulated. Returns {variant: {derivative: estimate}} plus "truth".
    """
    ac = load_aircraft(settings.aircraft)
    full = unsteady_forms(ac)

    def steady(indicial):
        ss = steady_value(indicial)
        return SampledIndicial(np.array([0.0, 1.0]), np.array([ss, ss]), ss)

    variants = {
        "all lags": full,
        "sidewash lag from beta (Eq. 1) only": UnsteadyForms(
            full.sidewash_beta, steady(full.sidewash_aileron), steady(full.downwash_aileron)),
        "aileron sidewash lag (Eq. 2) only": UnsteadyForms(
            steady(full.sidewash_beta), full.sidewash_aileron, steady(full.downwash_aileron)),
        "aileron downwash lag (Eq. 3) only": UnsteadyForms(
            steady(full.sidewash_beta), steady(full.sidewash_aileron), full.downwash_aileron),
    }
    out = {"truth": {n: ac.derivatives[n] for n in names}}
    for label, forms in variants.items():
        r = fit_on_forms(settings, forms, case, aircraft=ac,
                         data=clean if forms is full else None)
        out[label] = {n: r.value(n) for n in names}
    return out


def fit_on_forms(settings: StudySettings, forms: UnsteadyForms, case: str, *,
                 input: str | None = None, aircraft=None,
                 data: FlightData | None = None) -> FitResult:
    """Model ``case`` fitted to noise-free case I data simulated with the indicial ``forms``.

    The data: :func:`~bayeslat.sim.simulate.simulate_flight` of ``aircraft`` (default the
    settings') flown with ``input`` (default the settings'), or ``data`` if that maneuver
    is already simulated; the model: ``case`` built on the same forms (cases II and III see
    only their steady values), fitted as :func:`estimate_case` does.
    """
    ac = load_aircraft(settings.aircraft) if aircraft is None else aircraft
    if data is None:
        data = simulate_flight(ac, input=input or settings.input, case="I", forms=forms,
                               duration=settings.duration, dt=settings.dt)
    L = Likelihood(LateralModel(ac, case, forms=forms),
                   FrequencyData.from_flight(data, settings.band), noise=settings.noise_form)
    return fit(L, equation_error_start(L))


def findings(fits: list[CaseFit], settings: StudySettings = StudySettings(),
             noise: float = 0.0) -> list[dict]:
    """The paper's Table 1 findings, each checked on our reconstruction.

    Returns one dict per finding: ``finding``, ``holds`` (bool), ``detail`` (numbers).
    """
    tv = truth(settings)
    eq = equivalents(settings)
    by_case = {f.case: f for f in fits if f.noise == noise}
    rel = {c: {n: (v - tv[n]) / abs(tv[n]) if tv[n] else v - tv[n]
               for n, v in by_case[c].estimates().items()} for c in by_case}
    out = []
    worst = max(abs(r) for n, r in rel["I"].items() if tv[n])
    out.append({"finding": "case I unbiased", "holds": worst < 1e-3,
                "detail": f"largest relative error of case I at noise {noise:g}: {worst:.2e}"})
    paper_est = {"II": TABLE1_CASE2, "III": TABLE1_CASE3}
    for name in ("Clr", "Cnr", "Cnp"):
        shift = {c: by_case[c].result.value(name) - tv[name] for c in ("II", "III")}
        paper_shift = {c: paper_est[c][name][0] - tv[name] for c in ("II", "III")}
        biased = all(abs(shift[c]) > 0.05 * abs(tv[name]) for c in shift)
        same = all(np.sign(shift[c]) == np.sign(paper_shift[c]) for c in shift)
        out.append({
            "finding": f"cases II/III bias {name} (in the paper's direction)",
            "holds": bool(biased and same),
            "detail": (f"{name} true {tv[name]:+.4f}; ours II {by_case['II'].result.value(name):+.4f}, "
                       f"III {by_case['III'].result.value(name):+.4f} (shift "
                       f"{100 * shift['III'] / abs(tv[name]):+.0f} % of |true|); paper II "
                       f"{paper_est['II'][name][0]:+.4f}, III {paper_est['III'][name][0]:+.4f} "
                       f"({100 * paper_shift['III'] / abs(tv[name]):+.0f} %)")})
    c3 = by_case["III"].result.value("Cnda")
    out.append({"finding": "case III flips the sign of Cnda",
                "holds": bool(np.sign(c3) != np.sign(tv["Cnda"])),
                "detail": f"Cnda true {tv['Cnda']:+.4f}, case III {c3:+.4f}, "
                          f"true equivalent C''nda {eq['Cnda']:+.4f}"})
    offsets = aileron_offsets(settings.aircraft)
    for name in AILERON_DERIVATIVES:
        for case in ("II", "III"):
            est = by_case[case].result.value(name) + (offsets[name] if case == "II" else 0.0)
            nearer = abs(est - eq[name]) < abs(est - tv[name])
            out.append({"finding": f"case {case} {name} nearer the equivalent than the steady value",
                        "holds": bool(nearer),
                        "detail": f"as equivalent {est:+.4f}; C'' {eq[name]:+.4f}; steady {tv[name]:+.4f}"})
    return out


@dataclass(frozen=True)
class FrequencyResponses:
    """Yaw-rate frequency responses of the paper's Fig. 6 (r per rudder and per aileron)."""

    omega: np.ndarray
    responses: dict  # label -> (nw, 2) complex r/[dr, da]

    def change(self, a: str, b: str) -> np.ndarray:
        """max over omega of | |H_a| - |H_b| | per input."""
        return np.max(np.abs(np.abs(self.responses[a]) - np.abs(self.responses[b])), axis=0)


FIG6_LABELS = ("build-up included", "build-up omitted", "unsteady effects omitted")


def fig6_responses(settings: StudySettings = StudySettings(), omega=None,
                   forms=None) -> FrequencyResponses:
    """|r/input| with fin build-up included, omitted, and the unsteady terms omitted.

    The paper's finding is that the first two coincide; ``change(FIG6_LABELS[0],
    FIG6_LABELS[1]) / change(FIG6_LABELS[1], FIG6_LABELS[2])`` measures it.
    """
    omega = np.logspace(-1, 1, 400) if omega is None else np.asarray(omega, float)
    ac = load_aircraft(settings.aircraft)
    theta = LateralModel(ac, "III").theta0
    models = {
        FIG6_LABELS[0]: LateralModel(ac, "I", forms=forms, fin_buildup=True),
        FIG6_LABELS[1]: LateralModel(ac, "I", forms=forms),
        FIG6_LABELS[2]: LateralModel(ac, "III"),
    }
    return FrequencyResponses(omega, {k: m.predict(theta, omega)[:, 2, :] for k, m in models.items()})


def fig7_responses(data: FlightData, fits: list[CaseFit], settings: StudySettings = StudySettings(),
                   cases=("II", "III")) -> dict[str, np.ndarray]:
    """Time histories for the paper's Fig. 7: measured outputs and each case's estimated model.

    Each case's estimates are simulated in the time domain on the measured inputs with
    that case's own model structure. Returns {"t", "measured", case: outputs}.
    """
    ac = load_aircraft(settings.aircraft)
    out = {"t": data.t, "measured": data.outputs}
    for f in fits:
        if f.case in cases:
            est = {n: v for n, v in f.estimates().items()}
            out[f.case] = simulate(ac.with_derivatives(**est), data.t, data.inputs, case=f.case)
    return out


def posterior_cases(settings: StudySettings = StudySettings(), *, noise: float = 0.05,
                    seed: int = 1, input: str | None = None, cases=CASES, steps: int = 3000,
                    burn: int = 600, walkers: int | None = None, sampler_seed: int = 0,
                    moves: str = "de", clean: FlightData | None = None,
                    fits: dict | None = None) -> dict:
    """MLE and posterior of each case on one noisy case I maneuver (same data for all).

    ``moves``: the sampler's moves (:func:`bayeslat.inference.sampler.sample`); ``fits``:
    case -> its MLE on these data (:func:`estimate_case`) where already fitted.

    Returns {case: (FitResult, PosteriorResult)} plus "data": the FrequencyData used.
    """
    # emcee, h5py and xarray come with the sampler: imported only when a posterior is asked for
    from bayeslat.inference.posterior import Posterior
    from bayeslat.inference.sampler import sample

    data = simulate_truth(settings, noise=noise, seed=seed, input=input, clean=clean)
    fdata = FrequencyData.from_flight(data, settings.band)
    out: dict = {"data": fdata}
    for case in cases:
        L = Likelihood(LateralModel(settings.aircraft, case), fdata, noise=settings.noise_form)
        mle = fits[case] if fits and case in fits else fit(L, equation_error_start(L))
        post = sample(Posterior(L, mle), steps=steps, burn=burn, walkers=walkers,
                      seed=sampler_seed, moves=moves)
        out[case] = (mle, post)
    return out


def approximation_cost(settings: StudySettings = StudySettings()) -> dict[str, dict[str, float]]:
    """What the Eq. 1-4 approximations cost: data made with the exact (Biot-Savart)
    indicial responses, estimated with case I built on the exact responses and on the
    fitted forms. Returns {"truth", "exact forms", "fitted forms"}: derivative -> value.
    """
    exact = unsteady_forms(settings.aircraft, kind="exact")
    data = simulate_flight(settings.aircraft, input=settings.input, case="I", forms=exact,
                           duration=settings.duration, dt=settings.dt)
    fdata = FrequencyData.from_flight(data, settings.band)
    out = {"truth": truth(settings)}
    for label, forms in (("exact forms", exact), ("fitted forms", None)):
        L = Likelihood(LateralModel(settings.aircraft, "I", forms=forms), fdata,
                       noise=settings.noise_form)
        r = fit(L, equation_error_start(L))
        out[label] = {n: r.value(n) for n in L.model.param_names}
    return out
