"""Figures of the diagnosis loop: residual spectra before and after, time histories.

Plotting only: every number comes from :mod:`bayeslat.loop` (the residual analyses of a
:class:`~bayeslat.loop.report.LoopResult`, or :func:`~bayeslat.loop.replay.time_histories`).
:func:`loop_figure` is the loop's own figure (``bayeslat diagnose --figure``).
Each function returns its :class:`matplotlib.figure.Figure` (built without pyplot) and
accepts ``fig=`` to draw into.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter

from bayeslat.names import OUTPUT_NAMES, STATE_NAMES

#: the units of each output in time and of its finite Fourier transform
SPECTRUM_UNITS = {"beta": "rad s", "p": "rad", "r": "rad", "phi": "rad s", "ay": "g s"}
TIME_UNITS = {"beta": "rad", "p": "rad/s", "r": "rad/s", "phi": "rad", "ay": "g"}


def _figure(fig: Figure | None, **kwargs) -> Figure:
    return Figure(**kwargs) if fig is None else fig


def _spectra_panels(axes, result, part: int | None = None) -> None:
    """|residual(omega)| per output before and after, noise levels dashed, bands shaded
    (of a loop of several maneuvers: maneuver ``part``'s)."""
    before, after = result.analysis_before, result.analysis_after
    if part is not None:
        before, after = before.parts[part], after.parts[part]
    for i, (ax, name) in enumerate(zip(axes, OUTPUT_NAMES)):
        ax.semilogy(before.omega, np.abs(before.residuals[:, i]), ".-", color="0.6", lw=0.8,
                    ms=3, label=f"before: {result.before.label}")
        ax.semilogy(after.omega, np.abs(after.residuals[:, i]), ".-", color="C0", lw=0.8,
                    ms=3, label=f"after: {result.after.label}")
        ax.semilogy(before.omega, before.noise_level[:, i], color="0.6", ls="--", lw=0.8)
        ax.semilogy(after.omega, after.noise_level[:, i], color="C0", ls="--", lw=0.8)
        for band in after.bands:
            if band.output == name:
                ax.axvspan(band.omega[0], band.omega[1], color="C3", alpha=0.15, lw=0)
        ax.set_ylabel(f"|v_{name}| ({SPECTRUM_UNITS[name]})")
        # labels at 1 and 3 per decade only: a panel spanning little more than a decade
        # would otherwise label its minor ticks too, close enough to collide
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 3.0)))
        ax.yaxis.set_minor_formatter(NullFormatter())
    axes[-1].set_xlabel("omega (rad/s)")


def _time_panels(axes, histories: dict) -> None:
    """Measured and predicted outputs before and after; unexplained time spans shaded;
    over each panel the residual RMS (% of the output's RMS), bias and initial state."""
    t = histories["t"]
    for i, (ax, name) in enumerate(zip(axes, OUTPUT_NAMES)):
        ax.plot(t, histories["measured"][:, i], color="k", lw=0.9, label="measured")
        ax.plot(t, histories["before"][:, i], color="0.55", lw=0.9, ls="--",
                label=f"before: {histories['before_label']}")
        ax.plot(t, histories["after"][:, i], color="C0", lw=0.9,
                label=f"after: {histories['after_label']}")
        for span in histories["time_spans"]:
            if span.output == name:
                ax.axvspan(span.t[0], span.t[1], color="C3", alpha=0.15, lw=0)
        ax.set_ylabel(f"{name} ({TIME_UNITS[name]})")
        signal = histories["signal_rms"][i]
        text = (f"RMS {100 * histories['before_rms'][i] / signal:.1f}% -> "
                f"{100 * histories['after_rms'][i] / signal:.1f}% of {name}'s; "
                f"bias {histories['before_bias'][i]:.3g} -> {histories['after_bias'][i]:.3g}")
        if i < len(STATE_NAMES):
            text += (f"; x0 {histories['before_x0'][i]:.3g} -> "
                     f"{histories['after_x0'][i]:.3g}")
        ax.set_title(text, fontsize="small", loc="left")
    axes[-1].set_xlabel("t (s)")


def residual_spectra_figure(result, *, fig: Figure | None = None) -> Figure:
    """|residual(omega)| per output before and after the loop, with the noise levels.

    Dashed lines: sqrt of each fit's noise spectral density S_ii; shaded: the bands where
    unexplained structure remains after the loop.
    """
    result = getattr(result, "result", result)        # a Diagnosis of bayeslat.api
    labels = getattr(result.analysis_after, "labels", None)   # several maneuvers
    columns = 1 if labels is None else len(labels)
    fig = _figure(fig, figsize=(9.5 if columns == 1 else 5.5 * columns, 9.0),
                  layout="constrained")
    axes = fig.subplots(len(OUTPUT_NAMES), columns, sharex="col", squeeze=False)
    for j in range(columns):
        _spectra_panels(axes[:, j], result, None if labels is None else j)
        if labels is not None:
            axes[0, j].set_title(f"maneuver {labels[j]}", fontsize="medium")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2,
               fontsize="small", frameon=False)
    fig.suptitle(f"residual spectra (dashed: noise level); verdict: {result.verdict}",
                 fontsize="medium")
    return fig


def time_history_figure(histories: dict, *, title: str = "", fig: Figure | None = None) -> Figure:
    """Measured and predicted outputs before and after (from ``replay.time_histories``),
    with the residual RMS, biases and initial states of both replays over each panel."""
    fig = _figure(fig, figsize=(9.5, 10.0), layout="constrained")
    axes = fig.subplots(len(OUTPUT_NAMES), 1, sharex=True)
    _time_panels(axes, histories)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3,
               fontsize="small", frameon=False)
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def loop_figure(result, histories: dict | None = None, *,
                fig: Figure | None = None) -> Figure:
    """The loop at a glance: per output, the residual spectra before and after (left) and,
    given ``histories`` (``replay.time_histories``), the measured outputs against the
    predictions before and after with initial state and biases fitted (right)."""
    fig = _figure(fig, figsize=(14.0 if histories is not None else 7.5, 10.0),
                  layout="constrained")
    panels = fig.subfigures(1, 2 if histories is not None else 1, squeeze=False)[0]
    axes = panels[0].subplots(len(OUTPUT_NAMES), 1, sharex=True)
    _spectra_panels(axes, result)
    panels[0].legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
                     ncol=2, fontsize="small", frameon=False)
    panels[0].suptitle("residual spectra (dashed: noise level; shaded: unexplained bands)",
                       fontsize="medium")
    if histories is not None:
        axes = panels[1].subplots(len(OUTPUT_NAMES), 1, sharex=True)
        _time_panels(axes, histories)
        panels[1].legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
                         ncol=3, fontsize="small", frameon=False)
        panels[1].suptitle("time histories, x0 and biases fitted (shaded: unexplained "
                           "time spans)", fontsize="medium")
    fig.suptitle(textwrap.fill(f"verdict: {result.verdict_line()}", 160), fontsize="medium")
    return fig
