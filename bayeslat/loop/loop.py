"""Closing the loop: residual -> the effect the model lacks -> refit -> error before and after.

:func:`diagnose` fits the base model (with the sensor values its airplane file declares,
:func:`~bayeslat.model.effects.with_declared_sensors`), tests its residuals
(:mod:`bayeslat.loop.residual_tests`), ranks the candidate effects of the catalogue by
their score statistic, groups the candidates that are equivalent at the fit
(:mod:`bayeslat.loop.groups`), refits the best few groups, every member of each, and
accepts one effect at a time by the likelihood-ratio test with the backward check
(:mod:`bayeslat.loop.selection`) — of an equivalent group its first passing member in
catalogue order, reported with the others and what would separate them — until nothing
significant is left; it then reports log-likelihood, residual RMS in the frequency and
time domains (replayed with initial state and biases fitted, :mod:`bayeslat.loop.replay`),
parameter shifts with bounds, the prediction error on a second maneuver
(:mod:`bayeslat.loop.validation`), the verdict, and where unexplained structure remains
(in frequency and in time) (:class:`~bayeslat.loop.report.LoopResult`).

Given several maneuvers, every fit, score, equivalence and likelihood ratio of the run is
of their joint likelihood, and each maneuver's residual is analysed on its own
(:mod:`bayeslat.loop.segments`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

from scipy import stats

from bayeslat.data.record import FlightData
from bayeslat.errors import DataError
from bayeslat.data.frequency import FrequencyData
from bayeslat.loop.groups import effect_tangent, equivalence_classes, member_report, separation
from bayeslat.loop.replay import fit_of_state
from bayeslat.loop.report import LoopResult
from bayeslat.loop.residual_tests import ResidualAnalysis
from bayeslat.loop.segments import analyse, segment_states
from bayeslat.loop.selection import (Candidate, FitState, Selection, coloured_ratio,
                                     effect_estimate, finite_or_none, vuong_statistic)
from bayeslat.loop.validation import on_the_same_grid, validation_report
from bayeslat.model.effects import candidate_effects, make_effect, with_declared_sensors
from bayeslat.model.pieces import Piece
from bayeslat.model.lateral import LateralModel


@dataclass(frozen=True)
class LoopSettings:
    """How :func:`diagnose` searches; every field has the default shown."""

    #: noise covariance form of the likelihood: "diagonal" (independent output noise),
    #: "full" (the Hermitian cross-spectral matrix) or "sidpac" (SIDPAC's weighting)
    noise: str = "diagonal"
    #: turbulence in the noise model ("auto": chosen by evidence at the base model, then
    #: carried, refitted, by every fit of the run; "on": the lateral gust at least;
    #: "off": white measurement noise only). Needs the "diagonal" noise form.
    process_noise: str = "auto"
    #: catalogue kinds to consider (None: all kinds of :mod:`bayeslat.model.effects`)
    kinds: tuple[str, ...] | None = None
    #: explicit effect names instead of the catalogue's (None: the catalogue's offer)
    candidates: tuple[str, ...] | None = None
    #: family-wise false-alarm level per step, and of the residual-structure tests
    alpha: float = 0.01
    #: candidates refitted per step (those with the smallest score p-values)
    n_refit: int = 3
    #: at most this many effects are added
    max_effects: int = 4
    #: effects refitted at every step they are testable, besides the n_refit best (e.g.
    #: what the data-compatibility check points to: :func:`hints_from_check`)
    hints: tuple[str, ...] = ()
    #: called with one line of text per step (e.g. a print to stderr); None: silent
    progress: Callable[[str], None] | None = field(default=None, compare=False)

    def __post_init__(self):
        for name in ("kinds", "candidates", "hints"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(value))


def diagnose(model: LateralModel | Sequence[LateralModel],
             data: FrequencyData | Sequence[FrequencyData],
             settings: LoopSettings = LoopSettings(), *,
             flight: FlightData | Sequence[FlightData] | None = None,
             validate: FlightData | None = None, validate_aircraft=None,
             labels: Sequence[str] | None = None) -> LoopResult:
    """Residual -> effect -> refit -> before/after, on one maneuver or several (module
    docstring).

    Parameters
    ----------
    model : LateralModel, or a sequence of them
        The base model (its case, a_y form, held-fixed derivatives...); one per maneuver
        (each at its own flight condition, with the same free parameters) for several.
    data : FrequencyData, or a sequence of them
        The maneuver(s) to analyse, transformed (:meth:`FrequencyData.from_flight`); the
        effects' pieces are made for the first maneuver's airplane.
    settings : LoopSettings
        How to search (noise form, candidates, alpha, refits per step, effects at most).
    flight : FlightData, or a sequence of them, optional
        The record(s) ``data`` was transformed from. Given, the fits are also replayed in
        the time domain: residual RMS on this record, and prediction error on ``validate``.
    validate : FlightData, optional
        A second maneuver: its prediction error before and after is reported, on the
        band, grid and transform of ``data`` (one maneuver only).
    validate_aircraft : Aircraft or str, optional
        The airplane at the second maneuver's flight condition (default: the same).
    labels : sequence of str, optional
        The maneuvers' labels (default s1, s2, ...).
    """
    models, datas = _as_list(model), _as_list(data)
    flights = [None] * len(datas) if flight is None else _as_list(flight)
    if not len(models) == len(datas) == len(flights):
        raise DataError(f"{len(models)} models, {len(datas)} frequency data and "
                        f"{len(flights)} flight records: expected one of each per maneuver")
    if validate is not None and len(datas) > 1:
        raise DataError("a second maneuver for validation is offered with one analysed "
                        "maneuver only (several are fitted together)")
    for rec, fd in zip(flights, datas):
        if rec is not None and float(rec.t[-1] - rec.t[0]) != fd.duration:
            raise DataError(f"{rec.source}: the flight record lasts "
                            f"{float(rec.t[-1] - rec.t[0]):g} s but the frequency data "
                            f"{fd.source} were transformed from {fd.duration:g} s")
    say = settings.progress or (lambda text: None)
    declared_models = [with_declared_sensors(m) for m in models]
    model, declared = declared_models[0]
    data = datas[0]
    sel = Selection(model, data, settings.noise, settings.alpha,
                    others=tuple((m, d) for (m, _), d in zip(declared_models[1:], datas[1:])),
                    labels=None if labels is None else tuple(labels))
    base, sel = sel.with_noise_model(settings.process_noise)
    if settings.candidates is None:
        names, skipped = candidate_effects(model, data, kinds=settings.kinds)
    else:
        names, skipped = list(settings.candidates), {}
    pool = {n: make_effect(n, model.aircraft, base_case=model.case, forms=model.forms)
            for n in names}
    say(f"base model {base.label}: ln L = {base.log_likelihood:.2f}"
        + (f"; turbulence in the noise model: {', '.join(sel.process_noise.channels)}"
           if sel.coloured else ""))
    analysis_base = analyse(base, settings.alpha)
    state = base
    records: list[Candidate] = []
    history: list[str] = []
    for step_no in range(1, settings.max_effects + 1):
        present = {e.name for e in state.effects}
        scored = []
        for name in names:
            if name in present:
                continue
            eff = pool[name]
            lm, p, note = sel.score(state, eff)
            rec = Candidate(name, step_no, len(eff.parameters), lm, p, not note, note)
            records.append(rec)
            scored.append(rec)
        # rank by log p-value: large statistics underflow p to 0 and would tie
        testable = sorted((r for r in scored if r.identifiable),
                          key=lambda r: float(stats.chi2.logsf(r.statistic, r.n_parameters)))
        if not testable:
            break
        n_tests = len(testable)
        analysis_now = analyse(state, settings.alpha)
        tangents = {r.effect: effect_tangent(state, pool[r.effect]) for r in testable}
        classes = equivalence_classes([n for n in names if n in tangents], tangents)
        trials = {}
        for rec in _to_refit(testable, classes, settings.n_refit, settings.hints):
            trials[rec.effect] = (rec,) + _refit(sel, state, pool[rec.effect], rec, n_tests,
                                                 analysis_now)
        # an equivalent group competes once, by its first passing member in catalogue order
        heads = [(rec, trial) for rec, trial, passes in trials.values() if passes and
                 rec.effect == next(m for m in classes[rec.effect]
                                    if m in trials and trials[m][2])]
        best = max(heads, key=lambda h: h[0].lr_statistic - h[0].threshold, default=None)
        if best is None:
            say(f"step {step_no}: nothing significant (best score {testable[0].effect}, "
                f"p = {testable[0].p_value:.2g})")
            break
        rec, chosen = best
        _relate(rec, chosen, state, trials, classes[rec.effect], pool,
                stats.norm.isf(settings.alpha / 2))
        state = chosen
        rec.accepted = True
        history.append(f"step {step_no}: added {rec.effect} (2 dlnL = {rec.lr_statistic:.1f} "
                       f"> {rec.threshold:.1f})" + "".join(
                           f"; indistinguishable from {a['effect']} (Vuong z = {a['vuong_z']:.2f})"
                           for a in rec.alternatives) + (
                           f"; stands for the equivalent group {', '.join(classes[rec.effect])}"
                           f" (the first in catalogue order): {rec.separate_by}"
                           if rec.group else ""))
        say(history[-1])
        state, dropped = sel.backward(state, n_tests)
        for line in dropped:
            history.append(line)
            say(line)
    analysis_final = analyse(state, settings.alpha)
    final_names = {e.name for e in state.effects}
    for rec in records:
        rec.accepted = rec.accepted and rec.effect in final_names
    verdict, unexplained = _verdict(state, analysis_final)
    groups = [f"{rec.effect} stands for the equivalent group "
              f"{', '.join(m['effect'] for m in rec.group)}: {rec.separate_by}"
              for rec in records if rec.accepted and rec.group]
    time_before = time_after = None
    if flight is not None:
        time_before, time_after = _replay(base, flights), _replay(state, flights)
    validation = None
    if validate is not None:
        validation = validation_report({"before": base, "after": state}, validate,
                                       on_the_same_grid(validate, data), validate_aircraft,
                                       settings.noise, flight is not None)
    return LoopResult(base, state, analysis_base, analysis_final, tuple(records), verdict,
                      unexplained, time_before, time_after, validation,
                      _settings_report(sel, settings, names), skipped, tuple(history),
                      _noise_report(base, state), declared, "; ".join(groups) or None)


def _as_list(x) -> list:
    """``x`` as a list: itself if a list or tuple, else the one-entry list."""
    return list(x) if isinstance(x, (list, tuple)) else [x]


def _replay(state: FitState, flights: list[FlightData]):
    """The time-domain replay (:func:`fit_of_state`) of a fit on its record, or of each
    maneuver of a joint fit on its own ({label: replay})."""
    replays = [fit_of_state(s, f) for s, f in zip(segment_states(state), flights)]
    if not state.joint:
        return replays[0]
    return dict(zip(state.likelihood.labels, replays))


def _noise_report(base: FitState, final: FitState) -> dict:
    """LOOP.json ``noise_model``: how the base fit chose it, and its estimates before and
    after (intensities, time constants and measurement noise with their bounds)."""
    chosen = dict(base.result.noise_model or {"decision": "off", "mode": "off"})
    out = {key: chosen[key] for key in ("decision", "mode", "tests", "test", "reason")
           if key in chosen}
    for label, state in (("before", base), ("after", final)):
        nm = state.result.noise_model or {}
        out[label] = {key: nm[key] for key in ("measurement_noise", "spectrum", "disturbances",
                                               "channels", "segments") if key in nm} or None
    return out


def _to_refit(testable: list[Candidate], classes: dict[str, tuple[str, ...]],
             n_refit: int, hints: tuple[str, ...] = ()) -> list[Candidate]:
    """The candidates of the ``n_refit`` best equivalence classes (by their best score)
    and of the classes of ``hints``, every member of each, in score order."""
    chosen: list[tuple[str, ...]] = []
    for rec in testable:
        if len(chosen) == n_refit:
            break
        if classes[rec.effect] not in chosen:
            chosen.append(classes[rec.effect])
    chosen += [classes[rec.effect] for rec in testable
               if rec.effect in hints and classes[rec.effect] not in chosen]
    return [rec for rec in testable if classes[rec.effect] in chosen]


def hints_from_check(check) -> dict[str, str]:
    """The catalogue effects a data-compatibility check
    (:class:`bayeslat.data.check.CheckResult`) points to, with the finding: a channel
    recorded late (skew > 0 beyond its bound) -> its ``sensor_delay``, a bias ->
    ``bias``. Scale factors have no catalogue effect and stay the check's report."""
    out = {}
    for c in check.channels.values():
        findings = c.verdict.split("+")
        if "skew" in findings and c.skew_s is not None and c.skew_s > 0:
            out[f"sensor_delay:{c.name}"] = f"the check finds {c.name} late by {c.skew_s:.3f} s"
        if "bias" in findings and c.bias is not None:
            out[f"bias:{c.name}"] = f"the check finds a bias {c.bias:.3g} on {c.name}"
    return out


def _relate(rec: Candidate, chosen: FitState, state: FitState, trials: dict,
            members: tuple[str, ...], pool: dict[str, Piece], z_crit: float) -> None:
    """Fill the accepted ``rec``'s equivalent group, competitors and (for passing
    competitors the data cannot tell from it by Vuong's test) alternatives."""
    for other, trial, passes in trials.values():
        if other is rec:
            continue
        report = member_report(other, trial, state, pool[other.effect]) | {"passes": passes}
        if other.effect in members:
            rec.group.append(report)
            continue
        z = vuong_statistic(chosen, trial)
        if passes and abs(z) < z_crit:
            rec.alternatives.append({"effect": other.effect, "vuong_z": z})
        if abs(z) < z_crit or abs(rec.lr_statistic - other.lr_statistic) < rec.threshold:
            rec.competing.append(report | {"vuong_z": z})
    if rec.group:
        rec.group.insert(0, member_report(rec, chosen, state, pool[rec.effect])
                         | {"passes": True})
        rec.separate_by = separation(members)


def _refit(sel: Selection, state: FitState, eff: Piece, rec: Candidate, n_tests: int,
           analysis_now: ResidualAnalysis) -> tuple[FitState, bool]:
    """Refit ``state`` + ``eff`` and fill ``rec``; the refit, and whether it passes the LR
    test.

    The LR is scaled by min(1, coloured ratio) when the refit leaves residual structure
    (white residuals after the refit: the ratio is only estimation noise), and must also
    pass without the flagged bands when localised structure persists before and after —
    unless the noise model carries turbulence: then the null already has the residual
    colour, and masking would drop the bands where the candidate acts.
    """
    alpha = sel.alpha
    trial = sel.fit(state.effects + (eff,), state.values)
    rec.refit = True
    rec.delta_log_likelihood = float(trial.log_likelihood - state.log_likelihood)
    trial_analysis = analyse(trial, alpha)
    ratio = coloured_ratio(trial, [p.name for p in eff.parameters])
    rec.coloured_ratio = float(ratio)
    factor = min(1.0, ratio) if trial_analysis.structured else 1.0
    rec.lr_statistic = sel.lr_statistic(trial, state, factor)
    rec.threshold = sel.threshold(rec.n_parameters, n_tests)
    rec.estimate = {k: [v, finite_or_none(c)]
                    for k, (v, c) in effect_estimate(trial.result, eff).items()}
    passes = rec.lr_statistic > rec.threshold
    if passes and analysis_now.bands and trial_analysis.bands and not sel.coloured:
        passes, masked = sel.passes_without_bands(state, trial, trial_analysis, rec.threshold)
        rec.masked_lr_statistic = masked
    return trial, bool(passes)


def _verdict(state: FitState, analysis: ResidualAnalysis) -> tuple[str, tuple[dict, ...]]:
    """The verdict of the final fit and where unexplained structure remains."""
    if analysis.anything_left:
        return "unexplained structure remains", tuple(analysis.unexplained())
    if state.effects:
        return "explained", ()
    return "no significant residual structure", ()


def _settings_report(sel: Selection, settings: LoopSettings, names: list[str]) -> dict:
    """LOOP.json ``settings``: the grid, noise form, levels and candidates of the run."""
    data = sel.data
    several = {} if not sel.others else {"segments": [
        {"label": label, "source": str(d.source), "band_rad_s": [float(d.band[0]),
                                                                  float(d.band[1])],
         "n_frequencies": int(d.m), "duration_s": float(d.duration)}
        for label, (_, d) in zip(sel.segment_labels, sel.segments)]}
    return {**several, "band_rad_s": [float(data.band[0]), float(data.band[1])],
            "n_frequencies": int(data.m),
            "grid": ("natural 2*pi*k/T" if data.natural
                     else f"uniform step {data.settings['step_rad_s']} rad/s"),
            "detrended": bool(data.detrended), "noise_form": settings.noise,
            "process_noise": settings.process_noise,
            "correlation_factor": sel.correlation_factor, "alpha": settings.alpha,
            "n_refit": settings.n_refit, "hints": list(settings.hints),
            "acceptance": "2 dlnL > max(k ln n, chi2_k^-1(1 - alpha/N)), n = "
                          f"{sel.n_observations:.0f} real observations, "
                          "N identifiable candidates",
            "candidates": names}
