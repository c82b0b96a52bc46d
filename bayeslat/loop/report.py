"""The report of one loop run (:class:`LoopResult`) and its LOOP.json document.

LOOP.json: ``before`` and ``after`` (model label, log-likelihood, per-output residual RMS
in the frequency and time domains, ``time_fit`` the replay's fitted initial state, biases
and relative error, parameters, convergence, warnings, residual analysis;
``after`` also the base-model parameter shifts with bounds), ``candidates`` (effect,
statistic, p-value, delta log-likelihood, accepted, ...), ``added`` (effect, parameters
with "crb", description), ``validation`` (prediction error on a second maneuver, or null),
``noise_model`` (turbulence in the noise: how it was chosen, its estimates before and
after; never an entry of ``added``), ``verdict``, ``verdict_note`` (what would separate
an accepted equivalent group, or null), ``declared`` (the airplane file's sensor values
against what the fit found), ``unexplained`` (output, omega_rad_s, t_s, note), ``settings``,
``not_offered`` and ``history``. An ``added`` entry that stands for an equivalent group
(:mod:`bayeslat.loop.groups`) also has ``group`` (every member: effect, parameters
[value, bound], LR, derivative changes) and ``separate_by``; one with competitors
``competing`` (the same, with Vuong's z).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from bayeslat.loop.residual_tests import ResidualAnalysis, per_output
from bayeslat.loop.selection import Candidate, FitState, effect_estimate, finite_or_none

if TYPE_CHECKING:                 # held, never called here: the replay imports nothing of this
    from bayeslat.loop.replay import TimeFit


def verdict_line(verdict: str, unexplained) -> str:
    """The verdict, then where structure remains (output, band, time span) in brackets."""
    where = []
    for entry in unexplained:
        lo, hi = entry["omega_rad_s"]
        text = f"{entry['output']} {lo:.3g}-{hi:.3g} rad/s"
        if entry.get("t_s") is not None:
            text += f" at {entry['t_s'][0]:.1f}-{entry['t_s'][1]:.1f} s"
        if entry.get("segment") is not None:
            text = f"{entry['segment']}: {text}"
        if text not in where:
            where.append(text)
    return verdict + (f" ({'; '.join(where)})" if where else "")


def summary_line(doc: dict) -> str:
    """One line of a LOOP.json document: :func:`verdict_line` and, when the record was
    replayed, the time-domain residual RMS before -> after (initial state and biases
    fitted) as % of each output's RMS (of several maneuvers, each's by its label)."""
    line = verdict_line(doc.get("verdict", ""), doc.get("unexplained", []))
    fits = [(doc.get(key) or {}).get("time_fit") for key in ("before", "after")]
    if all(fits):
        several = "relative_error" not in fits[0]
        pairs = ([(f"{label}: ", fits[0][label], fits[1][label]) for label in fits[0]]
                 if several else [("", fits[0], fits[1])])
        line += "; time-domain residual RMS, % of signal (x0, biases fitted): " + "; ".join(
            prefix + ", ".join(f"{n} {100 * b['relative_error'][n]:.1f}->"
                               f"{100 * a['relative_error'][n]:.1f}"
                               for n in b["relative_error"])
            for prefix, b, a in pairs)
    return line


def _per_maneuver(replay, convert):
    """``convert`` of a replay, of each maneuver's ({label: replay}), or None."""
    if replay is None:
        return None
    if isinstance(replay, dict):
        return {label: convert(r) for label, r in replay.items()}
    return convert(replay)


@dataclass(frozen=True)
class LoopResult:
    """What the diagnosis loop found; ``to_json()`` is the LOOP.json document.

    ``before`` the base fit and ``after`` the final one, each with its residual analysis;
    ``candidates`` every candidate scored at every step; ``verdict`` one of "explained",
    "unexplained structure remains" and "no significant residual structure", and
    ``unexplained`` where structure remains (output, band, time span, note);
    ``time_before`` and ``time_after`` the time-domain replays of the record with initial
    state and biases fitted (:class:`~bayeslat.loop.replay.TimeFit`; None without the
    flight record); ``validation`` the prediction error on a second maneuver (None without one);
    ``settings`` the settings the run used; ``skipped`` the catalogue effects not offered on
    these data, with the reason; ``history`` one line per accepted or dropped effect;
    ``noise_model`` the LOOP.json section on turbulence in the noise model.
    """

    before: FitState
    after: FitState
    analysis_before: ResidualAnalysis
    analysis_after: ResidualAnalysis
    candidates: tuple[Candidate, ...]
    verdict: str
    unexplained: tuple[dict, ...]
    time_before: TimeFit | None
    time_after: TimeFit | None
    validation: dict | None
    settings: dict
    skipped: dict = field(default_factory=dict)
    history: tuple[str, ...] = ()
    noise_model: dict = field(default_factory=dict)
    #: the sensor values the airplane file declared (:func:`bayeslat.model.effects.
    #: with_declared_sensors`), in the base model from the start
    declared: tuple[dict, ...] = ()
    #: what would separate the members of an accepted equivalent group (None: no group)
    verdict_note: str | None = None

    @property
    def time_rms_before(self) -> np.ndarray | None:
        """Per-output time-domain residual RMS of the base fit (None without the record)."""
        return None if self.time_before is None else self.time_before.rms

    @property
    def time_rms_after(self) -> np.ndarray | None:
        """Per-output time-domain residual RMS of the final fit (None without the record)."""
        return None if self.time_after is None else self.time_after.rms

    def verdict_line(self) -> str:
        """The verdict and where structure remains: output, band and time span."""
        return verdict_line(self.verdict, self.unexplained)

    @property
    def alternatives(self) -> dict[str, list[str]]:
        """For each added effect, the refitted candidates the data cannot tell from it."""
        final = set(self.added)
        return {c.effect: [a["effect"] for a in c.alternatives] for c in self.candidates
                if c.accepted and c.effect in final and c.alternatives}

    @property
    def added(self) -> tuple[str, ...]:
        """Names of the effects in the final model, in the order they were accepted."""
        return tuple(e.name for e in self.after.effects)

    def effect_estimate(self, name: str) -> dict[str, tuple[float, float]]:
        """{short parameter name: (value, crb)} of an added effect."""
        effect = next(e for e in self.after.effects if e.name == name)
        return effect_estimate(self.after.result, effect)

    def _snapshot(self, state: FitState, analysis: ResidualAnalysis, replay) -> dict:
        out = {"model": state.label,
               "log_likelihood": state.log_likelihood,
               "residual_rms": analysis.rms_by_output(),
               "residual_rms_time": _per_maneuver(replay, lambda r: per_output(r.rms)),
               "time_fit": _per_maneuver(replay, lambda r: r.as_dict()),
               "parameters": state.result.as_dict(),
               "converged": bool(state.result.converged),
               "warnings": list(state.result.warnings),
               "residual_analysis": analysis.as_dict()}
        return out

    def _accepted(self, name: str) -> Candidate | None:
        """The candidate record by which the added effect ``name`` was (last) accepted."""
        return next((c for c in reversed(self.candidates) if c.accepted and c.effect == name),
                    None)

    def declared_report(self) -> list[dict]:
        """LOOP.json ``declared``: each declared sensor value against what the final fit
        found (None where it was held fixed, sd = 0), with the found value's bound and
        the difference in units of sqrt(bound^2 + sd^2)."""
        out = []
        res = self.after.result
        for d in self.declared:
            found = bound = diff = None
            if d["parameter"] in res.names:
                found, bound = res.value(d["parameter"]), finite_or_none(
                    res.bound(d["parameter"]))
                if bound is not None:
                    diff = (found - d["value"]) / float(np.hypot(bound, d["sd"]))
            out.append(d | {"fixed": found is None, "found": found, "bound": bound,
                            "difference_in_sd": diff})
        return out

    def parameter_shifts(self) -> dict[str, dict]:
        """Base-model parameters before and after, with bounds and the shift in bounds."""
        b, a = self.before.result, self.after.result
        out = {}
        for n in self.before.model.param_names:
            if n not in a.names:
                continue
            vb, va = b.value(n), a.value(n)
            cb, ca = b.bound(n), a.bound(n)
            out[n] = {"before": vb, "after": va, "shift": va - vb,
                      "crb_before": finite_or_none(cb), "crb_after": finite_or_none(ca),
                      "shift_in_crb": finite_or_none((va - vb) / ca) if ca > 0 else None}
        return out

    def to_json(self) -> dict:
        after = self._snapshot(self.after, self.analysis_after, self.time_after)
        after["parameter_shifts"] = self.parameter_shifts()
        added = []
        for e in self.after.effects:
            est = self.effect_estimate(e.name)
            params: dict = {k: v for k, (v, _) in est.items()}
            crb = {k: finite_or_none(c) for k, (_, c) in est.items()}
            params["crb"] = next(iter(crb.values())) if len(crb) == 1 else crb
            entry = {"effect": e.name, "parameters": params, "description": e.description}
            rec = self._accepted(e.name)
            if rec is not None and rec.group:
                entry.update(group=rec.group, separate_by=rec.separate_by)
            if rec is not None and rec.competing:
                entry["competing"] = rec.competing
            added.append(entry)
        return {
            "before": self._snapshot(self.before, self.analysis_before, self.time_before),
            "candidates": [c.as_dict() for c in self.candidates],
            "added": added,
            "after": after,
            "validation": self.validation,
            "noise_model": self.noise_model or {"decision": "off", "mode": "off"},
            "verdict": self.verdict,
            "verdict_note": self.verdict_note,
            "declared": self.declared_report(),
            "unexplained": list(self.unexplained),
            "settings": self.settings,
            "not_offered": self.skipped,
            "history": list(self.history),
        }
