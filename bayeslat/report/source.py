"""What ``bayeslat report`` reports on: a FIT.json, POSTERIOR.nc or LOOP.json, and the
model and data rebuilt from it.

None of these files holds the flight data. Each keeps an ``estimation`` record (the data
file, how it was read, the airplane, the model case, band, frequency step, detrending,
noise form and boundary treatment; POSTERIOR.nc as a JSON attribute of its posterior),
so the fitted model can be rebuilt on its data: the same frequency data, and the
parameter values the file holds. FIT.json files written before the record existed are
read from their top-level keys (``source``, ``model``, ``aircraft``, ``band_rad_s``,
``grid``, ``detrended``, ``noise_form``, ``boundary``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bayeslat.data.condition import record_aircraft
from bayeslat.data.frequency import FrequencyData
from bayeslat.data.io import read_flight_data
from bayeslat.data.record import FlightData, split_at_gaps
from bayeslat.errors import DataError
from bayeslat.inference.arviz_io import PosteriorDraws, load_netcdf, posterior_draws
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import FitResult
from bayeslat.inference.process_noise import NoiseState
from bayeslat.model.effects import make_effect
from bayeslat.model.lateral import LateralModel
from bayeslat.names import OUTPUT_NAMES

KINDS = ("fit", "posterior", "loop")


@dataclass(frozen=True, eq=False)
class ReportSource:
    """A result file read and its model rebuilt: ``kind`` one of ``KINDS``; ``doc`` the
    JSON document (a posterior's attributes); ``estimation`` the record the model was
    rebuilt from; ``flight`` and ``likelihood`` (the base model on the frequency data) or
    None when no data file could be found (``missing`` then says why); ``draws`` a
    posterior's draws."""

    kind: str
    path: Path
    doc: dict
    estimation: dict
    flight: FlightData | None = None
    likelihood: Likelihood | None = None
    draws: PosteriorDraws | None = None
    missing: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: a LOOP.json of several maneuvers: (label, flight, likelihood) of each, rebuilt from
    #: the estimation record of each entry of its ``segments``
    segments: tuple = ()


def read_source(path: Path, data: Path | None = None, aircraft=None) -> ReportSource:
    """Read ``path`` (kind by suffix and content) and rebuild its model on ``data`` (default:
    the data file it records)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file; expected FIT.json, POSTERIOR.nc or LOOP.json")
    draws = None
    if path.suffix.lower() == ".nc":
        kind, draws = "posterior", posterior_draws(load_netcdf(path))
        doc = draws.attrs
        estimation = _json_attr(doc.get("estimation")) or _legacy_estimation(doc)
    else:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DataError(f"{path}: not a JSON file ({str(exc).splitlines()[0]})") from None
        if isinstance(doc, dict) and "free_parameters" in doc:
            kind = "fit"
        elif isinstance(doc, dict) and {"before", "after", "verdict"} <= set(doc):
            kind = "loop"
        else:
            raise DataError(f"{path}: neither a FIT.json (no 'free_parameters') nor a "
                            "LOOP.json (no 'before'/'after'/'verdict')")
        if kind == "loop" and doc.get("segments"):
            return _joint_loop_source(path, doc, data, aircraft)
        estimation = doc.get("estimation") or _legacy_estimation(doc)
    data_path = Path(data) if data is not None else _recorded_data(estimation, path)
    if data_path is None:
        return ReportSource(kind, path, doc, estimation, draws=draws,
                            missing=f"{path.name} records no data file that exists "
                            f"({estimation.get('data') or 'none'}); give DATA to show the "
                            "time histories and spectra")
    flight, likelihood = rebuild(estimation, data_path, aircraft)
    return ReportSource(kind, path, doc, estimation, flight=flight, likelihood=likelihood,
                        draws=draws)


def _joint_loop_source(path: Path, doc: dict, data, aircraft) -> ReportSource:
    """A LOOP.json of several maneuvers, each rebuilt from its own estimation record."""
    if data is not None:
        raise DataError(f"{path} is the loop of {len(doc['segments'])} maneuvers: each is "
                        "rebuilt from the data file it records; DATA is for one maneuver")
    segments, missing = [], []
    for entry in doc["segments"]:
        estimation = entry.get("estimation") or {}
        data_path = _recorded_data(estimation, path)
        if data_path is None:
            missing.append(f"{entry['label']} ({estimation.get('data') or 'none recorded'})")
            continue
        segments.append((entry["label"], *rebuild(estimation, data_path, aircraft)))
    if missing:
        return ReportSource("loop", path, doc, {}, missing=(
            f"{path.name}: no data file found for maneuver(s) {', '.join(missing)}; the time "
            "histories and spectra need every maneuver's"))
    return ReportSource("loop", path, doc, doc["segments"][0]["estimation"],
                        segments=tuple(segments))


def rebuild(estimation: dict, data_path: Path, aircraft=None) -> tuple[FlightData, Likelihood]:
    """The flight record and the base model's likelihood the ``estimation`` record
    describes, on ``data_path`` (its ``segment``-th part between time gaps; ``aircraft``
    replaces the recorded airplane)."""
    flight = read_flight_data(data_path, columns=estimation.get("columns"),
                              units=estimation.get("units"))
    flight = split_at_gaps(flight)[int(estimation.get("segment", 0))]
    airplane, _ = record_aircraft(flight, aircraft or estimation.get("aircraft"))
    model = LateralModel(airplane, estimation.get("model", "III"))
    fdata = FrequencyData.from_flight(flight, tuple(estimation["band_rad_s"]),
                                      step=estimation.get("step_rad_s"),
                                      detrend=bool(estimation.get("detrend", False)))
    likelihood = Likelihood(model, fdata, noise=estimation.get("noise_form", "diagonal"),
                            boundary=estimation.get("boundary", "auto"))
    return flight, likelihood


def _recorded_data(estimation: dict, source: Path) -> Path | None:
    recorded = estimation.get("data")
    if not recorded or recorded == "<memory>":
        return None
    for candidate in (Path(recorded), source.parent / recorded):
        if candidate.is_file():
            return candidate
    return None


def _json_attr(text) -> dict | None:
    return json.loads(text) if isinstance(text, str) and text else None


def _legacy_estimation(doc: dict) -> dict:
    """The record from a file's top-level keys (files written before ``estimation``)."""
    grid = str(doc.get("grid", ""))
    step = re.search(r"uniform step ([0-9.eE+-]+) rad/s", grid)
    return {"data": doc.get("source"), "aircraft": doc.get("aircraft"),
            "model": doc.get("model", "III"), "band_rad_s": doc.get("band_rad_s"),
            "step_rad_s": float(step.group(1)) if step else None,
            "detrend": bool(doc.get("detrended", False)),
            "noise_form": doc.get("noise_form", "diagonal"),
            "boundary": doc.get("boundary", "auto")}


def with_values(model: LateralModel, parameters: dict) -> LateralModel:
    """``model`` at the values of a file's ``parameters`` ({name: {"value": ...}})."""
    values = {n: float(parameters[n]["value"]) for n in model.parameter_set.names
              if n in parameters}
    return model.with_parameters(**values)


def theta_of(likelihood: Likelihood, parameters: dict) -> np.ndarray:
    """The likelihood's parameter vector from a file's ``parameters``; refuses a file
    whose free parameters are not the rebuilt model's."""
    missing = [n for n in likelihood.names if n not in parameters]
    if missing:
        raise DataError(f"the rebuilt model has parameters the file does not "
                        f"({', '.join(missing)}): not the model the file was fitted with")
    return np.array([float(parameters[n]["value"]) for n in likelihood.names])


def loop_likelihoods(source: ReportSource, likelihood: Likelihood | None = None,
                     label: str | None = None) -> dict[str, Likelihood]:
    """LOOP.json's before and after models on the data: {"before", "after"} (of a loop of
    several maneuvers, on maneuver ``label``'s ``likelihood``)."""
    L = source.likelihood if likelihood is None else likelihood
    base = L.model
    effects = [make_effect(a["effect"], base.aircraft, base_case=base.case, forms=base.forms)
               for a in source.doc.get("added", [])]
    out = {}
    for key, model in (("before", base), ("after", base.with_pieces(*effects))):
        model = with_values(model, segment_parameters(
            source.doc[key]["parameters"], label,
            [entry["label"] for entry in source.doc.get("segments", [])]))
        out[key] = Likelihood(model, L.data, noise=L.noise, boundary=L.boundary)
    return out


def segment_parameters(parameters: dict, label: str | None, labels=()) -> dict:
    """The parameters of maneuver ``label`` of a joint fit whose maneuvers are ``labels``:
    the shared ones, and its own nuisance (``s1.dx_beta``) under their one-maneuver names
    (``dx_beta``); all of them for ``label`` None."""
    if label is None:
        return parameters
    own = f"{label}."
    others = tuple(f"{other}." for other in labels if other != label)
    return {(name[len(own):] if name.startswith(own) else name): entry
            for name, entry in parameters.items() if not name.startswith(others)}


def fit_result(doc: dict, likelihood: Likelihood | None = None) -> FitResult:
    """The :class:`FitResult` a FIT.json holds (estimates, bounds, labelled correlation,
    noise model), with the parameter box of the rebuilt model (None: no box, so no limit
    flags in the table): what the parameter table and the spectra read."""
    names = tuple(doc["free_parameters"])
    if likelihood is not None and names != tuple(likelihood.names):
        raise DataError(f"FIT.json's free parameters ({', '.join(names)}) are not those of "
                        f"the rebuilt model ({', '.join(likelihood.names)})")
    params = doc["parameters"]
    labelled = doc["correlation"]
    n = len(names)
    n_model = len(labelled["parameters"]) if likelihood is None else likelihood.n_model

    def column(key):
        return np.array([np.nan if params[k].get(key) is None else float(params[k][key])
                         for k in names])

    index = [names.index(p) for p in labelled["parameters"]]
    corr = np.full((n, n), np.nan)
    corr[np.ix_(index, index)] = np.array([[np.nan if c is None else c for c in row]
                                           for row in labelled["matrix"]], float)
    limits = None
    if likelihood is not None:
        lo_m, hi_m = likelihood.model.parameter_set.bounds
        pad = np.full(n - n_model, np.inf)
        limits = (np.concatenate([lo_m, -pad]), np.concatenate([hi_m, pad]))
    values = column("value")
    return FitResult(
        names=names, values=values, crb=column("crb"), covariance=np.full((n, n), np.nan),
        correlation=corr, noise_covariance=np.array(doc["noise_covariance"], float),
        converged=bool(doc.get("converged")), iterations=int(doc.get("iterations", 0)),
        cost=float(doc.get("cost", np.nan)),
        log_likelihood=float(doc.get("log_likelihood", np.nan)), n_model=n_model,
        fixed={k: float(v["value"]) for k, v in params.items() if v.get("fixed")},
        warnings=tuple(doc.get("warnings", ())), recommended=column("bound"),
        bound_method=doc.get("bound_method", "Cramer-Rao bound"),
        noise_model=doc.get("noise_model"), noise_state=noise_state_of(doc.get("noise_model")),
        limits=limits)


def noise_state_of(noise_model: dict | str | None, key: str | None = None
                   ) -> NoiseState | None:
    """The fitted disturbances of a file's noise model (FIT.json's, or POSTERIOR.nc's as
    JSON text; with ``key``, LOOP.json's "before" or "after" fit of one maneuver); None:
    white noise."""
    if isinstance(noise_model, str):
        noise_model = _json_attr(noise_model)
    if not noise_model or noise_model.get("decision") != "on":
        return None
    if key is not None:
        noise_model = noise_model.get(key) or {}
        if "measurement_noise" not in noise_model:
            return None
    disturbances = noise_model.get("disturbances", {})
    R = np.array([noise_model["measurement_noise"][o] for o in OUTPUT_NAMES], float)
    channels = tuple(disturbances)
    sigma2 = np.array([disturbances[c]["sigma2"] for c in channels], float)
    tau = np.array([disturbances[c].get("tau_s") or 1.0 for c in channels], float)
    return NoiseState(channels, R, sigma2, tau)
