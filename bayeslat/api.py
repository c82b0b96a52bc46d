"""Results you can hold, print and plot: ``bayeslat.estimate``, ``.sample``, ``bayeslat.diagnose``.

:func:`estimate` loads flight data (a path or a :class:`~bayeslat.data.record.FlightData`),
transforms it on a band and fits the model as ``bayeslat estimate`` does, returning a
:class:`Fit`; ``Fit.sample`` runs the posterior as ``bayeslat sample`` does and returns
:class:`Sample`; :func:`diagnose` runs the residual-diagnosis loop and returns a
:class:`Diagnosis`. Each has ``summary()`` (text) and ``plot()`` (a matplotlib Figure made
by :mod:`bayeslat.plots`). :func:`prepare` is the loading the command line shares.

The options are those of the command line: ``band`` (rad/s), ``step`` (rad/s; None the
natural grid), ``detrend``, ``noise`` (the noise covariance form), ``process_noise``
("auto", "on", "off"), ``priors`` ({name: (value, sd)} Gaussian, or {name: {"lower": ..,
"upper": ..}} uniform bounds; see :mod:`bayeslat.inference.priors`), ``columns`` and
``units`` (as ``--columns``/``--units``). Unset, they take the command line's defaults:
for a SIDPAC ``.mat`` file SIDPAC's Example 7.1 (band 0.2-3 Hz, 0.02 Hz steps, detrended,
the "sidpac" noise form, no process noise), else 0.1-10 rad/s on the natural grid, not
detrended, diagonal noise, process noise when the data show it. The diagnosis loop takes
the diagonal form and process noise when the data show it for every file type
(``prepare(..., loop=True)``): its tests compare maximised likelihoods, and SIDPAC's
weighting is not the noise covariance that maximises the likelihood it is used in, so
likelihood ratios of nested fits under it need not even be positive.

The sampler, arviz and matplotlib are imported only when a posterior or a figure is asked
for (function-local imports below), so ``bayeslat.estimate`` stays light.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from bayeslat.data.condition import record_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.io import read_flight_data
from bayeslat.data.record import FlightData
from bayeslat.errors import ModelError
from bayeslat.inference.estimate import estimate as estimate_noise_model
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import FitResult, fit_json
from bayeslat.inference.priors import with_priors
from bayeslat.model.lateral import LateralModel
from bayeslat.names import DEFAULT_MOVES, OUTPUT_NAMES

#: SIDPAC's Example 7.1 for .mat files: 0.1-1.5 Hz in steps of 0.02 Hz (in rad/s; the
#: upper edge nudged so that 1.5 Hz itself is kept)
SIDPAC_BAND = (0.2 * math.pi, 3.0 * math.pi + 1e-9)
SIDPAC_STEP = 0.04 * math.pi
#: the band of any other file, rad/s
DEFAULT_BAND = (0.1, 10.0)


@dataclass(frozen=True)
class Setup:
    """Everything a fit of one maneuver starts from: the record, the model (priors on it),
    the frequency data, the noise form and process-noise mode, and the note of
    :func:`~bayeslat.data.condition.record_aircraft` (None when the airplane is the
    file's)."""

    flight: FlightData
    model: LateralModel
    frequency_data: FrequencyData
    noise: str
    process_noise: str
    note: str | None = None

    def likelihood(self) -> Likelihood:
        return Likelihood(self.model, self.frequency_data, noise=self.noise)


def default_process_noise(mode: str | None, noise: str) -> str:
    """The process-noise mode: ``mode`` if given, else "auto" ("off" with SIDPAC's
    weighting, so that SIDPAC reproductions stay as they are)."""
    if mode is None:
        return "off" if noise == "sidpac" else "auto"
    return mode


def prepare(data: str | Path | FlightData, aircraft=None, model: str = "III", *,
            band: tuple[float, float] | None = None, step: float | None = None,
            detrend: bool | None = None, noise: str | None = None,
            process_noise: str | None = None, priors: Mapping | None = None,
            columns: str | None = None, units: str | None = None,
            default_aircraft=None, sidpac: bool | None = None, loop: bool = False) -> Setup:
    """Read and transform one maneuver and build its model (module docstring);
    ``sidpac`` (default: the source is a .mat file) chooses SIDPAC's defaults, ``loop``
    the diagnosis loop's noise form (diagonal unless ``noise`` is given)."""
    flight = data if isinstance(data, FlightData) else read_flight_data(
        Path(data), columns=columns, units=units)
    airplane, note = record_aircraft(flight, aircraft, default=default_aircraft)
    if sidpac is None:
        sidpac = Path(str(flight.source)).suffix.lower() == ".mat"
    band = tuple(band) if band else (SIDPAC_BAND if sidpac else DEFAULT_BAND)
    step = step if step is not None else (SIDPAC_STEP if sidpac else None)
    detrend = sidpac if detrend is None else detrend
    noise = noise or ("sidpac" if sidpac and not loop else "diagonal")
    process_noise = default_process_noise(process_noise, noise)
    fdata = FrequencyData.from_flight(flight, band, step=step, detrend=detrend)
    lateral = with_priors(LateralModel(airplane, model), priors)
    return Setup(flight, lateral, fdata, noise, process_noise, note)


def estimate(data: str | Path | FlightData, aircraft=None, model: str = "III", *,
             coloured: bool = False, **options) -> "Fit":
    """The maximum-likelihood (with priors: MAP) estimate of one maneuver, as ``bayeslat
    estimate`` computes it; ``options`` as :func:`prepare` takes them."""
    setup = prepare(data, aircraft, model, **options)
    return fit_setup(setup, coloured=coloured)


def fit_setup(setup: Setup, **fit_options) -> "Fit":
    """The fit of a prepared maneuver (the command line's estimate and sample)."""
    likelihood = setup.likelihood()
    result = estimate_noise_model(likelihood, process_noise=setup.process_noise,
                                  **fit_options)
    return Fit(result, likelihood, setup)


@dataclass(frozen=True, eq=False)
class Fit:
    """An estimate with what it was fitted to: ``result`` (FitResult), ``likelihood``,
    ``setup``."""

    result: FitResult
    likelihood: Likelihood
    setup: Setup | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return self.result.names

    @property
    def values(self) -> np.ndarray:
        return self.result.values

    @property
    def bounds(self) -> np.ndarray:
        return self.result.bounds

    @property
    def converged(self) -> bool:
        return self.result.converged

    def summary(self) -> str:
        """The parameter table ``bayeslat estimate`` prints."""
        return self.result.summary()

    def to_json(self) -> dict:
        """The FIT.json document."""
        return fit_json(self.result, self.likelihood)

    @property
    def model(self) -> LateralModel:
        """The model at the estimates."""
        m = self.likelihood.model
        return m.with_parameters(**{n: self.result.value(n) for n in m.param_names})

    def spectra(self):
        """Measured and model output spectra at the estimates, with the noise level the
        fit's noise model gives (:class:`bayeslat.report.numbers.OutputSpectra`)."""
        from bayeslat.inference.estimate import residual_spectra
        from bayeslat.report.numbers import output_spectra

        return output_spectra(self.likelihood, self.result.values,
                              residual_spectra(self.likelihood, self.result),
                              label=f"case {self.likelihood.model.case}")

    def time_histories(self):
        """Measured outputs and the model's for the record's inputs, initial state and
        biases fitted (:class:`bayeslat.report.numbers.TimeFit`)."""
        from bayeslat.report.numbers import fit_time_history

        if self.setup is None:
            raise ModelError("no flight record with this fit: time histories need one")
        return fit_time_history(self.model, self.setup.flight,
                                label=f"case {self.likelihood.model.case}")

    def plot(self, kind: str = "spectra", *, fig=None):
        """Measured against model: ``"spectra"`` (|Z|, |Y|, the residual and the noise
        level per output against frequency) or ``"time"`` (time histories, initial state
        and biases fitted); a matplotlib Figure."""
        from bayeslat.plots.fit import output_spectra_figure, time_fit_figure

        if kind == "spectra":
            return output_spectra_figure(self.spectra(), fig=fig)
        if kind == "time":
            return time_fit_figure([self.time_histories()], fig=fig)
        raise ModelError(f"unknown figure kind '{kind}'; expected spectra or time")

    def sample(self, *, walkers: int | None = None, steps: int | None = None,
               burn: int | None = None, thin: int | str = "auto", seed: int = 0,
               moves: str = DEFAULT_MOVES, noise: str = "plugin", pointwise: bool = True,
               progress: bool = False, checkpoint: str | Path | None = None,
               resume: bool = False, force: bool = False) -> "Sample":
        """The posterior from this fit's likelihood and priors, as ``bayeslat sample``
        draws it (steps 1000 with the independence moves, 5000 with the others, unless
        given; burn-in a fifth of the steps unless given; thinned by half the shortest
        autocorrelation time unless ``thin`` is given); ``pointwise`` keeps the
        per-frequency log-likelihood in ``idata`` (for LOO). ``moves``: ``"independence"``
        (default: a t proposal around the MLE with its covariance for 70 % of the steps,
        differential evolution for the rest; nearly independent draws where the
        posterior is near the MLE's Gaussian), ``"de"`` (differential evolution alone)
        or ``"stretch"`` (:func:`bayeslat.inference.sampler.sample`)."""
        from bayeslat.inference.posterior import Posterior  # emcee: only when sampling
        from bayeslat.inference.sampler import sample

        posterior = Posterior(self.likelihood, self.result, noise=noise)
        result = sample(posterior, walkers=walkers, steps=steps, burn=burn, thin=thin,
                        seed=seed, moves=moves, progress=progress, backend_path=checkpoint,
                        resume=resume, force=force)
        return Sample(result, self, pointwise=pointwise)


@dataclass(frozen=True, eq=False)
class Sample:
    """Posterior draws (``result``: PosteriorResult) of a :class:`Fit`, with ``idata``
    (arviz InferenceData) built on first use."""

    result: object
    fit: Fit
    pointwise: bool = True

    @property
    def names(self) -> tuple[str, ...]:
        return self.result.names

    @property
    def converged(self) -> bool:
        return self.result.converged

    @cached_property
    def idata(self):
        """The draws as arviz InferenceData (what ``bayeslat sample`` writes)."""
        from bayeslat.inference.arviz_io import to_inference_data

        return to_inference_data(self.result, pointwise=self.pointwise)

    def save(self, path: str | Path, *, force: bool = False) -> Path:
        """Write ``idata`` to netCDF (POSTERIOR.nc)."""
        from bayeslat.inference.arviz_io import save_netcdf

        return save_netcdf(self.idata, path, force=force)

    def summary(self) -> str:
        """Posterior against the MLE per parameter, and the convergence report."""
        from bayeslat.inference.compare import crosscheck, format_table

        lines = [format_table(crosscheck(self.fit.result, self.result))]
        lines.append("converged" if self.result.converged else
                     "NOT converged: " + "; ".join(self.result.warnings))
        return "\n".join(lines)

    def corner(self, *, names=None, truths=None, fig=None):
        """Corner plot of the draws (a matplotlib Figure)."""
        from bayeslat.plots.posterior import corner_plot

        return corner_plot(self, names=names, truths=truths, fig=fig)

    def plot(self, *, names=None, fig=None):
        """Walker traces and autocorrelation functions (a matplotlib Figure)."""
        from bayeslat.plots.posterior import trace_figure

        return trace_figure(self.result, names=names, fig=fig)


def diagnose(data: str | Path | FlightData | Sequence[str | Path | FlightData],
             aircraft=None, model: str = "III", *,
             validate: str | Path | FlightData | None = None, settings=None,
             **options) -> "Diagnosis":
    """The residual-diagnosis loop, as ``bayeslat diagnose`` runs it: on one maneuver, or
    on the joint likelihood of several (a list; each effect found then checked on each
    maneuver alone, ``Diagnosis.consistency``); ``validate`` a second maneuver for the
    prediction error (one maneuver only); ``settings`` a
    :class:`~bayeslat.loop.loop.LoopSettings` (noise form and process noise from
    ``options`` unless given)."""
    from bayeslat.loop.loop import LoopSettings, diagnose as run_loop  # the loop's stack

    if isinstance(data, (list, tuple)):
        from bayeslat.loop.maneuvers import diagnose_maneuvers

        if validate is not None:
            raise ModelError("validate is offered with one maneuver; several are fitted "
                             "together and each effect found is checked on each")
        setups = [prepare(d, aircraft, model, loop=True, **options) for d in data]
        if settings is None:
            settings = LoopSettings(noise=setups[0].noise,
                                    process_noise=setups[0].process_noise)
        result, report = diagnose_maneuvers(
            [(s.model, s.frequency_data, s.flight) for s in setups], settings)
        return Diagnosis(result, None, report)
    setup = prepare(data, aircraft, model, loop=True, **options)
    second = None
    if validate is not None:
        second = prepare(validate, aircraft, model, default_aircraft=setup.model.aircraft,
                         columns=options.get("columns"), units=options.get("units"))
    if settings is None:
        settings = LoopSettings(noise=setup.noise, process_noise=setup.process_noise)
    result = run_loop(setup.model, setup.frequency_data, settings, flight=setup.flight,
                      validate=None if second is None else second.flight,
                      validate_aircraft=None if second is None else second.model.aircraft)
    return Diagnosis(result, setup)


@dataclass(frozen=True, eq=False)
class Diagnosis:
    """What the diagnosis loop found (``result``: LoopResult) on a prepared maneuver
    (``setup``; None for several), and for several maneuvers each effect's check on each
    (``consistency``, :func:`bayeslat.loop.maneuvers.diagnose_maneuvers`)."""

    result: object
    setup: Setup | None = None
    consistency: dict | None = None

    @property
    def verdict(self) -> str:
        return self.result.verdict

    def to_json(self) -> dict:
        """The LOOP.json document."""
        doc = self.result.to_json()
        if self.consistency is not None:
            doc["consistency"] = self.consistency
        return doc

    def summary(self) -> str:
        """The verdict, the effects added, the history and the final fit's table."""
        added = ", ".join(self.result.added) or "nothing"
        lines = [f"verdict: {self.result.verdict}; added: {added}",
                 f"before: {self.result.before.label}, log-likelihood "
                 f"{self.result.before.log_likelihood:.2f}",
                 f"after: {self.result.after.label}, log-likelihood "
                 f"{self.result.after.log_likelihood:.2f}"]
        lines += list(self.result.history)
        lines += ["", self.result.after.result.summary()]
        return "\n".join(lines)

    def plot(self, kind: str = "spectra", *, fig=None):
        """Residual spectra before and after (``"spectra"``) or measured and simulated
        time histories before and after (``"time"``); a matplotlib Figure."""
        from bayeslat.plots.diagnose import residual_spectra_figure, time_history_figure

        if kind == "spectra":
            return residual_spectra_figure(self.result, fig=fig)
        if kind == "time":
            from bayeslat.loop.replay import time_histories

            if self.setup is None:
                raise ModelError("no flight record with this diagnosis: time histories "
                                 "need one")
            return time_history_figure(time_histories(self.result, self.setup.flight),
                                       fig=fig)
        raise ModelError(f"unknown kind '{kind}'; expected 'spectra' or 'time'")
