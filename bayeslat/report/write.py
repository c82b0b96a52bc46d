"""``bayeslat report``: one HTML page of a fit, a posterior or a loop run on one's own data.

The page (``index.html``) holds its images as base64 PNG data URIs, so it is one
self-contained file; the PNGs are written beside it too. It reads like the paper's report
(the same style sheet and table helpers, :mod:`bayeslat.paper.report`):

- FIT.json: the parameter table (``inference.summary``), measured against model time
  histories with the initial state and the output biases fitted, the output and residual
  spectra with the noise level, the correlation map.
- POSTERIOR.nc: the posterior table and convergence, corner and trace plots (at most
  ``LEGIBLE_PARAMETERS`` chosen by ``SUBSET_RULE`` unless ``all_parameters``), and the
  time histories and spectra at the posterior mean.
- LOOP.json: the verdict, what was added, residual RMS and parameter shifts before and
  after, the candidates, time histories and spectra before and after.

The time histories and spectra need the flight data, which the result files do not hold:
the data file they record (``report.source``), or the one given.
"""

from __future__ import annotations

import datetime
import html
import json
from pathlib import Path

import numpy as np

from bayeslat import __version__
from bayeslat.errors import DataError
from bayeslat.inference.estimate import residual_spectra
from bayeslat.inference.summary import COLUMNS, bound_note, parameter_rows
from bayeslat.names import OUTPUT_NAMES
from bayeslat.paper.report import CSS, DPI, figure_html, html_table
from bayeslat.paper.runner import check_folder, write_folder
from bayeslat.plots.fit import correlation_figure, output_spectra_figure, time_fit_figure
from bayeslat.plots.posterior import corner_plot, trace_figure
from bayeslat.report.numbers import (LEGIBLE_PARAMETERS, SUBSET_RULE, fit_time_history,
                                     initial_state_rows, legible_subset, loop_spectra,
                                     output_spectra, spectra_of_noise_model)
from bayeslat.report.source import (ReportSource, fit_result, loop_likelihoods, read_source,
                                    theta_of, with_values)


def write_report(source: Path, out_dir: Path, *, data=(), aircraft=None,
                 all_parameters: bool = False, force: bool = False) -> Path:
    """Write ``out_dir/index.html`` and its PNGs for the result file ``source``; returns
    the page's path. Refuses an existing non-empty ``out_dir`` unless ``force``."""
    data = [data] if isinstance(data, (str, Path)) else list(data or ())
    if len(data) > 1:
        raise DataError(f"one data file per report (got {len(data)}: "
                        f"{', '.join(map(str, data))})")
    check_folder(out_dir, force)
    src = read_source(Path(source), data[0] if data else None, aircraft)
    sections = {"fit": _fit_sections, "posterior": _posterior_sections,
                "loop": _loop_sections}[src.kind](src, all_parameters)
    write_folder(out_dir, lambda tmp: _write(tmp, src, sections), force=force)
    return Path(out_dir) / "index.html"


# ----- sections: (heading, blocks); a block is a paragraph (str), a table (dict) or a
# figure (("figure", key, Figure, caption))

def _figure(key, fig, caption):
    return ("figure", key, fig, caption)


def _fit_sections(src: ReportSource, _all: bool) -> list:
    doc = src.doc
    sections = [("Estimates", _fit_estimates(doc, src))]
    if src.likelihood is None:
        return sections + [("Data", [src.missing])]
    L = src.likelihood
    result = fit_result(doc, L)
    model = with_values(L.model, doc["parameters"])
    time_fit = fit_time_history(model, src.flight, label=f"case {model.case}")
    S = residual_spectra(L, result)
    spectra = output_spectra(L, result.values, S, label=f"case {model.case}")
    sections += [_time_section([time_fit]), _spectra_section([spectra]),
                 ("Correlation", [_figure(
                     "correlation", correlation_figure(doc["correlation"]["parameters"],
                                                       doc["correlation"]["matrix"]),
                     "Correlation of the estimates (from the Fisher information); blank: "
                     "no information.")])]
    return sections


def _fit_estimates(doc: dict, src: ReportSource) -> list:
    blocks = [f"{'Converged' if doc.get('converged') else 'NOT converged'} in "
              f"{doc.get('iterations')} iterations; log-likelihood "
              f"{doc.get('log_likelihood', float('nan')):.6g}."]
    result = fit_result(doc, src.likelihood)
    blocks.append({"key": "parameters", "title": "Parameter table", "columns": COLUMNS,
                   "rows": parameter_rows(result), "text_columns": ["parameter", "flags"],
                   "note": bound_note(result)})
    blocks += _warnings(doc.get("warnings", []))
    return blocks


def _warnings(warnings) -> list:
    return [f"warning: {w}" for w in warnings]


def _time_section(fits, maneuver: str = "") -> tuple:
    """The time histories of one record (``maneuver``: its label among several)."""
    caption = ("Measured outputs against the model's, simulated in the time domain for the "
               "record's inputs; the initial state and a bias per output are fitted by "
               "linear least squares (the outputs are linear in them).")
    rows = initial_state_rows(fits[0])
    columns = ["quantity"] + [f.label or "model" for f in fits]
    table_rows = [[r[0]] + [initial_state_rows(f)[k][1] for f in fits]
                  for k, r in enumerate(rows)]
    suffix = f"_{maneuver}" if maneuver else ""
    return (f"Time histories{', maneuver ' + maneuver if maneuver else ''}", [
        _figure("time_histories" + suffix, time_fit_figure(fits), caption),
        {"key": "initial_state" + suffix, "title": "Fitted initial state and output biases",
         "columns": columns, "rows": table_rows, "text_columns": ["quantity"],
         "formats": {c: "+.4e" for c in columns[1:]},
         "note": "units: rad, rad/s and g as the outputs; the figure's variance explained "
                 "is 100 (1 - var(measured - model) / var(measured))"}])


def _spectra_section(spectra) -> tuple:
    blocks = []
    for s in spectra:
        key = "spectra" if len(spectra) == 1 else "spectra_" + s.label.split(":")[0].replace(" ", "_")
        blocks.append(_figure(key, output_spectra_figure(s, title=s.label),
                              "Finite Fourier transforms of the measured outputs (points) "
                              "and the model's on the fitted band, the residual, and the "
                              "fit's noise level sqrt(S_ii(omega)) (with turbulence in the "
                              "noise model it varies with frequency). A residual above the "
                              "noise level is structure the model misses."))
    return ("Spectra", blocks)


def _posterior_sections(src: ReportSource, all_parameters: bool) -> list:
    draws, attrs = src.draws, src.doc
    model_names = list(draws.model_names)
    flat = np.column_stack([draws.samples(n) for n in model_names])
    shown = model_names if all_parameters else legible_subset(model_names, flat)
    rule = ("all parameters" if len(shown) == len(model_names) else
            SUBSET_RULE.format(k=LEGIBLE_PARAMETERS) + " (all: --all-parameters)")
    mle = np.asarray(attrs.get("mle", np.full(len(draws.names), np.nan)), float)
    crb = np.asarray(attrs.get("crb", np.full(len(draws.names), np.nan)), float)
    rows = []
    for i, name in enumerate(draws.names):
        x = draws.samples(name)
        mean, sd = float(np.mean(x)), float(np.std(x, ddof=1))
        rows.append([name, mean, sd, float(mle[i]), float(crb[i]),
                     (mean - float(mle[i])) / sd if sd > 0 else None,
                     float(draws.autocorr_time[i]), float(draws.n_over_tau[i])])
    columns = ["parameter", "mean", "sd", "MLE", "CRB", "(mean - MLE)/sd", "tau (steps)",
               "N/tau"]
    status = "converged" if int(attrs.get("converged", 0)) else "NOT converged"
    blocks = [f"Chain {status}: {draws.chain.shape[1]} walkers, {draws.chain.shape[0]} kept "
              f"draws each; mean acceptance {float(attrs.get('acceptance_fraction_mean', np.nan)):.2f}.",
              {"key": "posterior", "title": "Posterior summary", "columns": columns,
               "rows": rows, "text_columns": ["parameter"],
               "formats": {"mean": "+.4e", "sd": ".3e", "MLE": "+.4e", "CRB": ".3e",
                           "(mean - MLE)/sd": "+.2f", "tau (steps)": ".1f", "N/tau": ".0f"}}]
    blocks += _prior_against_posterior(attrs, draws)
    blocks += _warnings(_json_list(attrs.get("warnings")))
    sections = [("Posterior", blocks), ("Corner and trace plots", [
        f"Shown: {rule}.",
        _figure("corner", corner_plot(draws, names=shown),
                "Corner plot of the posterior draws (contours and 16/50/84 % quantiles)."),
        _figure("trace", trace_figure(draws, names=shown),
                "Walker traces (left; up to 16 walkers) and the walker-averaged "
                "autocorrelation function with the integrated autocorrelation time (right).")])]
    if src.likelihood is None:
        return sections + [("Data", [src.missing])]
    L = src.likelihood
    mean = {n: {"value": float(np.mean(draws.samples(n)))} for n in draws.names}
    model = with_values(L.model, mean)
    label = f"case {model.case}, posterior mean"
    sections += [_time_section([fit_time_history(model, src.flight, label=label)]),
                 _spectra_section([spectra_of_noise_model(L, theta_of(L, mean),
                                                          attrs.get("noise_model"),
                                                          label=label)])]
    return sections


def _prior_against_posterior(attrs, draws) -> list:
    """The table of every parameter with a Gaussian prior or narrowed bounds: the prior
    (mean, sd, bounds) beside the posterior mean and sd, and the sd ratio (how much the
    data added to the prior)."""
    priors = attrs.get("priors")
    priors = json.loads(priors) if isinstance(priors, str) and priors else {}
    rows = []
    for name, p in priors.items():
        if name not in draws.names or p.get("sd") is None:
            continue
        x = draws.samples(name)
        sd = float(np.std(x, ddof=1))
        rows.append([name, p["mean"], p["sd"], p.get("lower"), p.get("upper"),
                     float(np.mean(x)), sd, sd / p["sd"] if p["sd"] else None])
    if not rows:
        return ["Priors: uniform within each parameter's bounds (no Gaussian prior given)."]
    return [{"key": "priors", "title": "Prior against posterior",
             "columns": ["parameter", "prior mean", "prior sd", "lower", "upper",
                         "posterior mean", "posterior sd", "posterior sd / prior sd"],
             "rows": rows, "text_columns": ["parameter"],
             "formats": {"prior mean": "+.4e", "prior sd": ".3e", "lower": "+.3g",
                         "upper": "+.3g", "posterior mean": "+.4e", "posterior sd": ".3e",
                         "posterior sd / prior sd": ".3f"}}]


def _json_list(text) -> list:
    return json.loads(text) if isinstance(text, str) and text else []


def _rms_rows(doc: dict) -> list:
    """(output, [rms before, after, time rms before, after]) of a LOOP.json; of several
    maneuvers one row per maneuver and output (``s1 beta``)."""
    before, after = doc["before"], doc["after"]
    several = not set(OUTPUT_NAMES) <= set(before["residual_rms"])
    labels = list(before["residual_rms"]) if several else [None]

    def pick(table, label, output):
        table = table or {}
        return (table.get(label) or {}).get(output) if several else table.get(output)

    return [(f"{label} {o}" if several else o,
             [pick(before["residual_rms"], label, o), pick(after["residual_rms"], label, o),
              pick(before.get("residual_rms_time"), label, o),
              pick(after.get("residual_rms_time"), label, o)])
            for label in labels for o in OUTPUT_NAMES]


def _loop_sections(src: ReportSource, _all: bool) -> list:
    doc = src.doc
    added = [a["effect"] for a in doc.get("added", [])] or ["nothing"]
    blocks = [f"Verdict: {doc.get('verdict')}. Added: {', '.join(added)}. Model before: "
              f"{doc['before']['model']}; after: {doc['after']['model']}."]
    blocks += [f"history: {h}" for h in doc.get("history", [])]
    blocks += [f"unexplained: {u['segment'] + ' ' if u.get('segment') else ''}"
               f"{u.get('output')} at {_band(u.get('omega_rad_s'))} rad/s"
               + (f", {u['t_s'][0]:.1f}-{u['t_s'][1]:.1f} s" if u.get("t_s") else "")
               + f": {u.get('note', '')}" for u in doc.get("unexplained", [])]
    rms_rows = [[name, *values] for name, values in _rms_rows(doc)]
    rms_cols = ["output", "rms before", "rms after", "time rms before", "time rms after"]
    blocks.append({"key": "rms", "title": "Residual RMS before and after", "columns": rms_cols,
                   "rows": rms_rows, "text_columns": ["output"],
                   "formats": {c: ".3e" for c in rms_cols[1:]}})
    shifts = doc["after"].get("parameter_shifts", {})
    shift_cols = ["parameter", "before", "after", "shift", "crb after", "shift / crb"]
    blocks.append({"key": "shifts", "title": "Base-model parameters before and after",
                   "columns": shift_cols, "text_columns": ["parameter"],
                   "rows": [[n, s["before"], s["after"], s["shift"], s["crb_after"],
                             s["shift_in_crb"]] for n, s in shifts.items()],
                   "formats": {"before": "+.4e", "after": "+.4e", "shift": "+.3e",
                               "crb after": ".3e", "shift / crb": "+.2f"}})
    cand_cols = ["effect", "step", "statistic", "p-value", "delta lnL", "accepted"]
    blocks.append({"key": "candidates", "title": "Candidates scored", "columns": cand_cols,
                   "text_columns": ["effect", "accepted"],
                   "rows": [[c["effect"], c["step"], c["statistic"], c["p_value"],
                             c["delta_log_likelihood"], c["accepted"]]
                            for c in doc.get("candidates", [])],
                   "formats": {"step": ".0f", "statistic": ".2f", "p-value": ".2e",
                               "delta lnL": ".2f"}})
    sections = [("Before and after", blocks)]
    if src.likelihood is None and not src.segments:
        return sections + [("Data", [src.missing])]
    if src.segments:
        times = [_time_section([fit_time_history(L.model, flight,
                                                 label=f"{key}: {doc[key]['model']}")
                                for key, L in loop_likelihoods(src, base, label).items()],
                               label)
                 for label, flight, base in src.segments]
    else:
        times = [_time_section([fit_time_history(L.model, src.flight,
                                                 label=f"{key}: {doc[key]['model']}")
                                for key, L in loop_likelihoods(src).items()])]
    return sections + times + [_spectra_section(loop_spectra(src))]


# ----- rendering

def _write(folder: Path, src: ReportSource, sections: list) -> None:
    e = html.escape
    titles = {"fit": "Fit", "posterior": "Posterior", "loop": "Diagnosis loop"}
    title = f"bayeslat report: {titles[src.kind]} {src.path.name}"
    est = src.estimation
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>{e(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{e(title)}</h1>"]
    meta = [f"source: {src.path.resolve()}",
            f"data: {src.flight.source if src.flight is not None else est.get('data')}",
            f"airplane: {src.likelihood.model.aircraft.name if src.likelihood else est.get('aircraft')}",
            f"model case {est.get('model')}; band {_band(est.get('band_rad_s'))} rad/s; "
            f"step {_step(est.get('step_rad_s'))}; detrended "
            f"{est.get('detrend')}; noise form {est.get('noise_form')}",
            f"bayeslat {__version__}; {datetime.datetime.now():%Y-%m-%d %H:%M}"]
    parts += [f"<p class='meta'>{e(m)}</p>" for m in meta]
    parts.append("<nav>" + "".join(f"<a href='#s{k}'>{e(h)}</a>"
                                   for k, (h, _) in enumerate(sections)) + "</nav>")
    for k, (heading, blocks) in enumerate(sections):
        parts.append(f"<h2 id='s{k}'>{e(heading)}</h2>")
        for block in blocks:
            if isinstance(block, str):
                parts.append(f"<p>{e(block)}</p>")
            elif isinstance(block, dict):
                parts.append(html_table(block))
            else:
                parts.append(_embed(folder, *block[1:]))
    parts.append("</body></html>\n")
    (folder / "index.html").write_text("".join(parts), encoding="utf-8")


def _band(band) -> str:
    return "?" if not band else f"{band[0]:.4g} to {band[1]:.4g}"


def _step(step) -> str:
    return "natural 2 pi k/T" if not step else f"{step:.4g} rad/s"


def _embed(folder: Path, key: str, fig, caption: str) -> str:
    """Save ``fig`` as KEY.png beside the page and return its <figure> with the PNG
    inline as a data URI."""
    path = folder / f"{key}.png"
    fig.savefig(path, dpi=DPI)
    return figure_html(path, key, caption)
