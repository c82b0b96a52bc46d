"""Every figure of the reports is legible at its saved size.

At the reports' resolution ``DPI`` a font of F pt is F * DPI / 72 px tall; 8 pt at 100 %
zoom on a 100-dpi screen is 8 * 100 / 72 = 11.1 px, so no text may be smaller than 11 px.
Measured with the Agg renderer on the drawn figure: the pixel height of every text, the
window extents of the tick labels of each axis (no two may overlap) and of each legend
inside an axes (no data point of that axes may lie under it). The inputs are synthetic but
of the sizes and magnitudes the studies and ``bayeslat report`` give the figures.
"""

from __future__ import annotations

import functools
import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from bayeslat.aircraft import load_aircraft
from bayeslat.inference.arviz_io import PosteriorDraws
from bayeslat.model.lateral import LateralModel
from bayeslat.names import OUTPUT_NAMES
from bayeslat.paper import experiments as paper
from bayeslat.paper import published
from bayeslat.paper.report import DPI
from bayeslat.paper.studies import fig7, input_forms, posteriors
from bayeslat.plots import diagnose, fit, inverse, posterior, responses, vortex

MIN_TEXT_PX = 11.0          # 8 pt at 100 % zoom on a 100-dpi screen
MIN_LOOP_WIDTH_PX = 900     # the Twin Otter loop figures: five panels with long titles

RNG = np.random.default_rng(20240611)
MODEL = LateralModel(load_aircraft("navion-sweep30"), "I")


def _names():
    """The 14 case I derivatives and their true values."""
    names = list(MODEL.param_names)
    return names, dict(zip(names, MODEL.theta0))


def _draws(shift: float = 0.0, names=None, walkers: int = 16, draws: int = 100):
    """Posterior draws around the true values, sd 2 % of |value| (0.002 at zero)."""
    names = names or _names()[0]
    truth = _names()[1]
    centre = np.array([truth[n] for n in names])
    sd = 0.02 * np.abs(centre) + 0.002
    chain = centre + sd * (shift + RNG.standard_normal((draws, walkers, len(names))))
    return PosteriorDraws(names=tuple(names), chain=chain,
                          autocorr_time=np.full(len(names), 12.0),
                          n_over_tau=np.full(len(names), 60.0),
                          settings={"burn": 200, "thin": 4}, model_names=tuple(names),
                          attrs={})


def _analysis(scale: float):
    omega = np.linspace(0.1, 12.0, 60)
    res = scale * (1e-3 * np.exp(-omega / 4))[:, None] * (1 + RNG.standard_normal((60, 5)))
    level = 2e-4 * scale * (1 + 3 / (1 + (omega / 2) ** 2))             # coloured noise
    return SimpleNamespace(omega=omega, residuals=res + 0j,
                           noise_variance=np.mean(level ** 2) * np.ones(5),
                           noise_level=np.repeat(level[:, None], 5, axis=1),
                           bands=[SimpleNamespace(output="r", omega=(1.5, 2.5))])


def _loop_result():
    return SimpleNamespace(analysis_before=_analysis(3.0), analysis_after=_analysis(1.0),
                           before=SimpleNamespace(label="case III"),
                           after=SimpleNamespace(label="case III + sensor time shift + "
                                                       "process noise"),
                           verdict="structure left unexplained in r",
                           verdict_line=lambda: "structure left unexplained in r near 2 rad/s")


def _histories():
    t = np.arange(0, 40, 0.02)
    amp = np.array([0.05, 0.3, 0.1, 0.4, 0.05])
    z = amp * np.sin(np.outer(t, [0.9, 1.3, 1.1, 0.5, 0.9]))
    return {"t": t, "measured": z, "before": 0.9 * z, "after": 0.98 * z,
            "before_label": "case III", "after_label": "case III + sensor time shift",
            "time_spans": [SimpleNamespace(output="r", t=(12.0, 18.0))],
            "signal_rms": amp / np.sqrt(2), "before_rms": 0.1 * amp, "after_rms": 0.02 * amp,
            "before_bias": -1.234e-3 * amp, "after_bias": 2.345e-4 * amp,
            "before_x0": -0.01234 * amp[:4], "after_x0": 0.00567 * amp[:4]}


def _time_fit(label: str, share: float):
    h = _histories()
    return SimpleNamespace(t=h["t"], measured=h["measured"], model=share * h["measured"],
                           label=label, fit_percent=np.full(5, 100 * share))


def _spectra():
    omega = np.linspace(0.2, 12.0, 80)
    z = (0.05 / (1 + omega ** 2))[:, None] * np.ones((1, 5)) + 0j
    return SimpleNamespace(omega=omega, measured=z * 1.05, model=z, residual=0.05 * z,
                           noise_level=np.abs(0.01 * z), label="case III")


def _misfit():
    names = list(published.TABLE3["I"]) + ["Cyp", "Cyr", "Cnda", "Cydr", "Cndr"]
    z = {label: {case: {n: float(RNG.normal(0, s)) for n in names} for case in ("II", "III")}
         for label, s in (("physical scales", 8.0), ("fitted scales", 1.5))}
    history = [(None, float(m)) for m in 10 ** RNG.uniform(1, 4, 40)]
    return z, history


def _figures():
    """name -> a function drawing it, for every figure function the reports use, called
    as the studies and ``bayeslat report`` call it."""
    names, truth = _names()
    draws = {c: _draws(shift) for c, shift in (("I", 0.0), ("II", 3.0), ("III", 6.0))}
    fig7_plot = {"t": np.arange(0, fig7.SHOWN_S, 0.05)}
    fig7_plot.update({k: _histories()["measured"][:len(fig7_plot["t"])] * s
                      for k, s in (("measured", 1.0), ("II", 0.95), ("III", 0.9))})
    z, history = _misfit()
    yield "Fig. 1a", vortex.plot_vortex_system("navion-sweep30", "sideslip", t=0.15)
    yield "Fig. 1b", vortex.plot_vortex_system("navion-sweep30", "aileron", t=0.15)
    for response in ("sigma_beta", "sigma_aileron", "eps_aileron"):
        yield response, vortex.plot_indicial_fit(response)
    yield "Fig. 6", responses.plot_yaw_rate_responses(paper.fig6_responses())
    yield "Fig. 7", responses.plot_time_responses(fig7_plot)
    yield "predict_f1_014", responses.plot_time_responses(
        {"t": _histories()["t"], "measured": _histories()["measured"],
         "III": _histories()["after"]}, title="Twin Otter f1_014: measured vs predicted")
    yield "misfit", inverse.plot_seed_misfit(z, history)
    per_case = {c: {n: truth[n] * (1 + 0.1 * k) for n in names}
                for k, c in enumerate(("II", "III"), 1)}
    yield "shifts", posterior.posterior_shift_figure(draws, truth, per_case)
    yield "corner_I", posterior.corner_plot(draws["I"], names=posteriors.CORNER_NAMES,
                                            truths=truth)
    yield "corner_I_all", posterior.corner_plot(draws["I"], names=names, truths=truth)
    yield "corner_III", posterior.corner_plot(draws["III"], names=posteriors.CORNER_NAMES,
                                              truths=truth)
    yield "trace_I", posterior.trace_figure(draws["I"], names=posteriors.TRACE_NAMES)
    yield "overlay", posterior.input_form_overlay(
        {c: {form: _draws(k) for k, form in enumerate(input_forms.FORMS)} for c in paper.CASES},
        names=input_forms.NAMES)
    yield "loop residuals", diagnose.residual_spectra_figure(_loop_result())
    yield "loop time histories", diagnose.time_history_figure(
        _histories(), title="Twin Otter f1_017 (analysed): before and after the loop")
    # bayeslat report
    yield "report time histories", fit.time_fit_figure([_time_fit("before: case III", 0.9),
                                                        _time_fit("after: case III + x", 0.97)])
    yield "report spectra", fit.output_spectra_figure(_spectra(), title="case III")
    r = np.corrcoef(RNG.standard_normal((14, 40)))
    yield "report correlation", fit.correlation_figure(names, r.tolist())
    yield "report corner", posterior.corner_plot(draws["I"], names=names[:8])
    yield "report trace", posterior.trace_figure(draws["I"], names=names[:8])


FIGURES = dict(_figures())


@functools.cache
def _drawn(name: str):
    """The figure ``name`` drawn once at the reports' resolution."""
    fig = FIGURES[name]
    fig.set_dpi(DPI)
    FigureCanvasAgg(fig).draw()
    return fig


def _tick_labels(ax, axis):
    """The drawn, non-empty tick labels of one axis (major and minor, within the axes)."""
    box = ax.get_window_extent()
    lo, hi = (box.x0, box.x1) if axis is ax.xaxis else (box.y0, box.y1)
    out = []
    for label in axis.get_ticklabels(which="both"):
        if not (label.get_visible() and label.get_text().strip()):
            continue
        ext = label.get_window_extent()
        centre = 0.5 * (ext.x0 + ext.x1) if axis is ax.xaxis else 0.5 * (ext.y0 + ext.y1)
        if lo - 1 <= centre <= hi + 1:
            out.append((label.get_text(), ext))
    return out


@pytest.mark.parametrize("name", list(FIGURES))
def test_text_is_at_least_8_pt_at_the_saved_size(name):
    fig = _drawn(name)
    small = sorted({(round(t.get_fontsize() * DPI / 72, 1), t.get_text()[:30])
                    for t in fig.findobj(Text)
                    if t.get_visible() and t.get_text().strip()
                    and (t.axes is None or t.axes.get_visible())
                    and t.get_fontsize() * DPI / 72 < MIN_TEXT_PX})
    assert not small, f"{name}: text below {MIN_TEXT_PX} px: {small[:5]}"


@pytest.mark.parametrize("name", list(FIGURES))
def test_tick_labels_do_not_overlap(name):
    fig = _drawn(name)
    clashes = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis in (ax.xaxis, ax.yaxis):
            for (a, ea), (b, eb) in itertools.combinations(_tick_labels(ax, axis), 2):
                if ea.shrunk(0.98, 0.98).overlaps(eb.shrunk(0.98, 0.98)):
                    clashes.append((a, b))
    assert not clashes, f"{name}: overlapping tick labels {clashes[:5]}"


@pytest.mark.parametrize("name", list(FIGURES))
def test_legends_inside_axes_cover_no_data(name):
    fig = _drawn(name)
    covered = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None or not ax.get_visible():
            continue
        box = legend.get_window_extent()
        for line in ax.get_lines():
            xy = line.get_transform().transform(np.column_stack(line.get_data()))
            inside = ((xy[:, 0] > box.x0) & (xy[:, 0] < box.x1)
                      & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1))
            if inside.any():
                covered.append(line.get_label())
    assert not covered, f"{name}: the legend covers data of {covered[:5]}"


@pytest.mark.parametrize("name", ["loop residuals", "loop time histories"])
def test_twin_otter_loop_figures_are_wide_enough(name):
    width = FIGURES[name].get_size_inches()[0] * DPI
    assert width >= MIN_LOOP_WIDTH_PX, f"{name}: {width:.0f} px wide"

