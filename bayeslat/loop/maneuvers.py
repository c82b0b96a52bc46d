"""The loop on several maneuvers: one run on their joint likelihood, each effect found checked on each.

:func:`diagnose_maneuvers` runs :func:`bayeslat.loop.loop.diagnose` on all maneuvers at once:
every fit and test of the run is of the joint likelihood (derivatives and effect
parameters shared, boundary nuisance and noise model per maneuver), the same likelihood
``bayeslat estimate`` and ``bayeslat sample`` use for several maneuvers. Then each effect
the joint run added is refitted on each maneuver alone (that maneuver's part of the final
model, with its own noise model), and per effect parameter the maneuvers' estimates with
their bounds are compared by the chi-square test of equal values:

    x_bar = sum_i w_i x_i / sum_i w_i,   w_i = 1/sd_i^2,   chi2 = sum_i w_i (x_i - x_bar)^2

with N - 1 degrees of freedom; for two maneuvers sqrt(chi2) = |x_1 - x_2| /
sqrt(sd_1^2 + sd_2^2), the difference in standard deviations (12.3 +/- 0.5 m and
11.4 +/- 0.5 m differ by 1.3 sigma). An effect is consistent when no parameter's test
rejects at the loop's alpha. A physical effect (a vane ahead of the c.g.) has one value
on every maneuver; an effect whose values disagree stands for something else (a
maneuver-specific disturbance, a model error the effect mimics on one input), which the
joint fit's single value would hide.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import stats

from bayeslat.data.frequency import FrequencyData
from bayeslat.data.record import FlightData
from bayeslat.loop.loop import LoopSettings, diagnose
from bayeslat.loop.report import LoopResult
from bayeslat.loop.selection import Selection, effect_estimate, finite_or_none
from bayeslat.loop.segments import segment_states
from bayeslat.model.effects import with_declared_sensors
from bayeslat.model.lateral import LateralModel


def consistency(estimates: Sequence[tuple[float, float]], alpha: float) -> dict:
    """The chi-square test of equal values of estimates ``[(value, sd), ...]`` (module
    docstring): weighted mean and its sd, chi2, degrees of freedom, p-value, the
    difference in sigma (two estimates) and whether the values are consistent at
    ``alpha``."""
    x = np.array([v for v, _ in estimates], float)
    sd = np.array([s for _, s in estimates], float)
    if x.size < 2 or not np.all(np.isfinite(sd) & (sd > 0)):
        return {"weighted_mean": None, "chi2": None, "dof": int(x.size - 1), "p_value": None,
                "sigma": None, "consistent": None}
    w = 1.0 / sd ** 2
    mean = float(np.sum(w * x) / np.sum(w))
    chi2 = float(np.sum(w * (x - mean) ** 2))
    dof = x.size - 1
    p = float(stats.chi2.sf(chi2, dof))
    return {"weighted_mean": [mean, float(1 / np.sqrt(np.sum(w)))], "chi2": chi2, "dof": dof,
            "p_value": p,
            "sigma": float(np.sqrt(chi2)) if dof == 1 else float(stats.norm.isf(p / 2)),
            "consistent": bool(p > alpha)}


def diagnose_maneuvers(maneuvers: Sequence[tuple[LateralModel, FrequencyData,
                                                 FlightData | None]],
                       settings: LoopSettings = LoopSettings(),
                       labels: Sequence[str] | None = None) -> tuple[LoopResult, dict]:
    """The loop on the joint likelihood of ``maneuvers`` ((model, frequency data, flight
    record or None) each), and the per-maneuver check of what it added (module
    docstring): ``(result, report)`` with ``report = {"labels", "effects": {effect:
    {"parameters": {name: {"estimates": [[value, bound], ...], **consistency}},
    "consistent"}}, "test"}``."""
    labels = list(labels or (f"s{i}" for i in range(1, len(maneuvers) + 1)))
    models, datas, flights = zip(*maneuvers)
    result = diagnose(list(models), list(datas), settings, labels=labels,
                      flight=None if any(f is None for f in flights) else list(flights))
    final = segment_states(result.after)
    effects = {}
    for effect in result.after.effects:
        per_maneuver = [_refit_alone(model, data, settings, state, effect)
                        for model, data, state in zip(models, datas, final)]
        params = {}
        for key in per_maneuver[0]:
            estimates = [[float(est[key][0]), finite_or_none(est[key][1])]
                         for est in per_maneuver]
            test = consistency([(v, np.nan if s is None else s) for v, s in estimates],
                               settings.alpha)
            params[key] = {"estimates": estimates, **test}
        verdicts = [p["consistent"] for p in params.values()]
        effects[effect.name] = {"parameters": params,
                                "consistent": None if None in verdicts else all(verdicts)}
    return result, {"labels": labels, "effects": effects,
                    "test": "each effect of the joint fit refitted on each maneuver alone; "
                            "chi-square of equal values across maneuvers (N - 1 degrees of "
                            f"freedom), consistent when p > alpha = {settings.alpha}"}


def _refit_alone(model: LateralModel, data: FrequencyData, settings: LoopSettings,
                 state, effect) -> dict[str, tuple[float, float]]:
    """One maneuver's part of the joint run's final fit (``state``:
    :func:`~bayeslat.loop.segments.segment_state`) refitted on that maneuver alone, from
    the joint estimates, with its own noise model: {short parameter name: (value,
    bound)} of ``effect``."""
    base, _ = with_declared_sensors(model)
    noise_state = state.result.noise_state
    sel = Selection(base, data, settings.noise, settings.alpha,
                    process_noise=noise_state if state.coloured else None)
    fitted = sel.fit(state.effects, start=state.values)
    return effect_estimate(fitted.result, effect)
