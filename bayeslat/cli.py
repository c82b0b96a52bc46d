"""The ``bayeslat`` command line.

The arguments are defined in :mod:`bayeslat.cli_parser`. Exit codes (``EXIT_STATUS``
there): 0 success, 2 bad input or refused overwrite (one line on
stderr, no traceback), 1 internal error, 3 the output was written but the fit or the chain
did not converge. Set ``BAYESLAT_DEBUG=1`` to see tracebacks.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import replace
from pathlib import Path

from bayeslat.cli_parser import NOT_CONVERGED, UsageError, build_parser
from bayeslat.errors import BayeslatError
from bayeslat.names import DEFAULT_STEPS


def _cmd_simulate(args) -> int:
    from bayeslat.aircraft import load_aircraft
    from bayeslat.atomic import check_writable
    from bayeslat.data.io import write_flight_data
    from bayeslat.sim.simulate import simulate_flight

    check_writable(args.output, args.force)
    aircraft = load_aircraft(args.aircraft)
    # a file without derivatives would simulate an airplane whose every derivative is 0
    aircraft.require_section("derivatives", "to simulate (the stability and control "
                             "derivatives)")
    data = simulate_flight(aircraft, input=args.input_form, case=args.case,
                           noise=args.noise, seed=args.seed, duration=args.duration,
                           dt=args.dt, turbulence=args.turbulence,
                           turbulence_seed=args.turbulence_seed,
                           keep_disturbances=args.keep_disturbances)
    if Path(args.aircraft).is_file():
        # name the airplane file itself, relative to the data file's folder, so that
        # estimate/sample/diagnose of the written file find it
        where = os.path.relpath(Path(args.aircraft).resolve(),
                                Path(args.output).resolve().parent)
        data = replace(data, metadata={**data.metadata, "aircraft": where})
    write_flight_data(data, args.output, force=args.force)
    turbulence = (f", turbulence {data.metadata['turbulence']} seed {args.turbulence_seed}"
                  if args.turbulence else "")
    print(f"wrote {args.output} ({data.t.size} samples, case {args.case}, "
          f"input {args.input_form}, noise {args.noise:g}{turbulence})", file=sys.stderr)
    return 0


def _read_segments(args) -> list:
    """(record, airplane, path) of every maneuver of the data files: one per file, or one
    per segment of a file with time gaps (with a note on stderr)."""
    from bayeslat.data.record import gap_note, split_at_gaps

    segments = []
    for path in args.data:
        data, aircraft = _read_with_aircraft(args, path)
        note = gap_note(data)
        if note:
            print(note, file=sys.stderr)
        segments += [(segment, aircraft, path) for segment in split_at_gaps(data)]
    return segments


def _segment_spectra(args, data, aircraft, path: Path, loop: bool = False):
    """Model (with the priors of --prior), frequency data and noise form of one maneuver,
    with the defaults of its file type, or of the diagnosis loop (:func:`bayeslat.api.prepare`)."""
    from bayeslat.api import prepare

    priors: dict = {}
    for name, fields in args.prior:     # a Gaussian and bounds may come in two options
        priors.setdefault(name, {}).update(fields)
    setup = prepare(data, aircraft, args.model, band=args.band, step=args.step,
                    detrend=args.detrend, noise=getattr(args, "noise", None),
                    process_noise=getattr(args, "process_noise", None), priors=priors,
                    sidpac=path.suffix.lower() == ".mat", loop=loop)
    return setup.model, setup.frequency_data, setup.noise


def _read_with_aircraft(args, path: Path, default=None):
    """A data file read with --columns/--units, and its airplane (a note if --aircraft
    overrides the one the file names)."""
    from bayeslat.data.condition import record_aircraft
    from bayeslat.data.io import read_flight_data

    data = read_flight_data(path, columns=args.columns, units=args.units)
    aircraft, note = record_aircraft(data, args.aircraft, default=default)
    if note:
        print(note, file=sys.stderr)
    return data, aircraft


def _cmd_estimate(args) -> int:
    from bayeslat.inference.joint import JointLikelihood, joint_fit_json
    from bayeslat.inference.mle import fit_json

    likelihood, result = _fit_for_cli(args, coloured=args.coloured)
    if isinstance(likelihood, JointLikelihood):
        doc = joint_fit_json(result, likelihood)
    else:
        doc = fit_json(result, likelihood)
        doc["estimation"] = _estimation_record(args, likelihood)
    _json_dump(doc, args.output, args.force)
    status = "converged" if result.converged else "NOT converged"
    print(f"wrote {args.output}: {status} in {result.iterations} iterations, "
          f"{len(result.warnings)} warning(s)", file=sys.stderr)
    print(result.summary())
    _print_warnings(result.warnings)
    return 0 if result.converged else NOT_CONVERGED


def _estimation_record(args, likelihood, path=None, segment: int = 0) -> dict:
    """What ``bayeslat report`` needs to rebuild the fitted model on the data: the data
    file (absolute; ``path``, default the first data file), which of its segments between
    time gaps (``segment``), how it was read, the airplane, the model case and the
    frequency data's settings (FIT.json, LOOP.json and POSTERIOR.nc keep it as
    ``estimation``; a LOOP.json of several maneuvers one per entry of ``segments``)."""
    aircraft = args.aircraft
    if aircraft is not None and Path(aircraft).is_file():
        aircraft = str(Path(aircraft).resolve())
    data = likelihood.data
    if path is None:
        path = args.data[0] if isinstance(args.data, list) else args.data
    return {"data": str(Path(path).resolve()), "segment": segment, "aircraft": aircraft,
            "columns": args.columns, "units": args.units, "model": likelihood.model.case,
            "band_rad_s": [float(b) for b in data.band],
            "step_rad_s": data.settings.get("step_rad_s"), "detrend": bool(data.detrended),
            "noise_form": likelihood.noise, "boundary": likelihood.boundary,
            "process_noise": _process_noise_mode(args, likelihood.noise)}


def _process_noise_mode(args, noise: str) -> str:
    from bayeslat.api import default_process_noise

    return default_process_noise(getattr(args, "process_noise", None), noise)


def _fit_for_cli(args, **fit_options):
    """Refuse to clobber, load the data, build the likelihood, fit: (likelihood, MLE).
    More than one maneuver (files, or segments between time gaps) is fitted jointly
    (:mod:`bayeslat.inference.joint`)."""
    from bayeslat.atomic import check_writable
    from bayeslat.inference.estimate import estimate
    from bayeslat.inference.joint import JointLikelihood
    from bayeslat.inference.likelihood import Likelihood

    check_writable(args.output, args.force)
    segments = _read_segments(args)
    likelihoods = [Likelihood(model, fdata, noise=noise) for model, fdata, noise in
                   (_segment_spectra(args, *segment) for segment in segments)]
    records, airplanes, _ = zip(*segments)
    _check_before_fit(args, list(records), list(airplanes))
    likelihood = likelihoods[0] if len(likelihoods) == 1 else JointLikelihood(likelihoods)
    return likelihood, estimate(likelihood,
                                process_noise=_process_noise_mode(args, likelihoods[0].noise),
                                **fit_options)


def _print_warnings(warnings) -> None:
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)


def _cmd_sample(args) -> int:
    from bayeslat.inference.arviz_io import save_netcdf, to_inference_data
    from bayeslat.inference.joint import JointLikelihood
    from bayeslat.inference.posterior import Posterior
    from bayeslat.inference.sampler import sample, short_chain

    likelihood, mle = _fit_for_cli(args)
    if not mle.converged:
        print("warning: the MLE did not converge; the posterior starts from it anyway",
              file=sys.stderr)
    posterior = Posterior(likelihood, mle, noise=args.posterior_noise)
    steps = DEFAULT_STEPS[args.moves] if args.steps is None else args.steps
    burn = _burn(steps, args.burn)
    checkpoint = args.checkpoint or args.output.with_suffix(".chain.h5")
    result = sample(posterior, walkers=args.walkers, steps=steps, burn=burn,
                    thin=args.thin, seed=args.seed, moves=args.moves,
                    progress=_progress(args.progress), backend_path=checkpoint,
                    resume=args.resume, force=args.force)
    idata = to_inference_data(result, pointwise=args.pointwise)
    if not isinstance(likelihood, JointLikelihood):     # one maneuver: report rebuilds it
        idata.posterior.attrs["estimation"] = json.dumps(_estimation_record(args, likelihood))
    save_netcdf(idata, args.output, force=args.force)
    if not args.keep_checkpoint:
        checkpoint.unlink(missing_ok=True)      # the posterior file holds the kept draws
    status = "converged" if result.converged else "NOT converged"
    print(f"wrote {args.output}: {status}; acceptance {result.acceptance_fraction.mean():.2f}, "
          f"min N/tau {float(result.n_over_tau.min()):.0f}", file=sys.stderr)
    short = short_chain(result)
    if short is None:
        _print_warnings(result.warnings)
    else:
        print(f"warning: {short.summary}: rerun with --steps >= "
              f"{_steps_for(short.kept_needed, args.burn)}", file=sys.stderr)
        _print_warnings(w for w in result.warnings if w not in short.warnings)
    return 0 if result.converged and mle.converged else NOT_CONVERGED


def _progress(asked: bool | None) -> bool:
    """``--progress``/``--no-progress``, or a bar when stderr is a terminal."""
    return sys.stderr.isatty() if asked is None else asked


def _burn(steps: int, burn: int | None) -> int:
    """The burn-in of ``sample``: ``--burn``, or a fifth of the steps."""
    return steps // 5 if burn is None else burn


def _steps_for(kept: int, burn: int | None) -> int:
    """The fewest ``--steps`` that keep ``kept`` steps after the burn-in."""
    if burn is not None:
        return burn + kept
    steps = kept
    while steps - _burn(steps, None) < kept:
        steps += 1
    return steps


def _cmd_diagnose(args) -> int:
    from bayeslat.atomic import check_writable
    from bayeslat.inference.likelihood import Likelihood
    from bayeslat.loop.loop import LoopSettings, diagnose, hints_from_check
    from bayeslat.loop.report import summary_line

    check_writable(args.output, args.force)
    if args.figure is not None:
        check_writable(args.figure, args.force)
    segments = _read_segments(args)
    if len(segments) > 1:
        return _diagnose_maneuvers(args, segments)
    data, aircraft, path = segments[0]
    model, fdata, noise = _segment_spectra(args, data, aircraft, path, loop=True)
    validate, validate_aircraft = (_read_with_aircraft(args, args.validate, model.aircraft)
                                   if args.validate is not None else (None, None))
    checked = _check_before_fit(args, data, model.aircraft)
    hints = {} if checked is None else hints_from_check(checked)
    settings = LoopSettings(noise=noise, process_noise=_process_noise_mode(args, noise),
                            hints=tuple(hints))
    bar = None
    if _progress(args.progress):
        from tqdm import tqdm  # an interactive run only

        bar = tqdm(total=settings.max_effects + 1, desc="loop steps", file=sys.stderr)
        settings = replace(settings, progress=lambda line: (bar.write(line, file=sys.stderr),
                                                            bar.update(1)))
    try:
        result = diagnose(model, fdata, settings, flight=data, validate=validate,
                          validate_aircraft=validate_aircraft)
    finally:
        if bar is not None:
            bar.close()
    doc = result.to_json()
    doc["data_check"] = None if checked is None else {
        "channels": checked.as_dict()["channels"], "hints": hints}
    doc["estimation"] = _estimation_record(args, Likelihood(model, fdata, noise=noise))
    _json_dump(doc, args.output, args.force)
    if args.figure is not None:
        from bayeslat.atomic import atomic_write
        from bayeslat.loop.replay import time_histories
        from bayeslat.plots.diagnose import loop_figure

        fig = loop_figure(result, time_histories(result))
        atomic_write(args.figure, lambda tmp: fig.savefig(tmp, dpi=110), force=args.force)
    added = ", ".join(a["effect"] for a in doc.get("added", [])) or "nothing"
    note = f" ({doc['verdict_note']})" if doc.get("verdict_note") else ""
    print(f"wrote {args.output}: added {added}; {summary_line(doc)}{note}", file=sys.stderr)
    if not (result.before.result.converged and result.after.result.converged):
        print("warning: a fit of the loop did not converge (see 'converged' and 'warnings' "
              f"in {args.output})", file=sys.stderr)
        return NOT_CONVERGED
    return 0


def _diagnose_maneuvers(args, segments) -> int:
    """``diagnose`` of several maneuvers: the loop on their joint likelihood, each effect
    found checked on each maneuver alone (:mod:`bayeslat.loop.maneuvers`); LOOP.json is
    the loop's document with ``segments`` and the cross-maneuver ``consistency``."""
    from bayeslat.inference.likelihood import Likelihood
    from bayeslat.loop.loop import LoopSettings, hints_from_check
    from bayeslat.loop.maneuvers import diagnose_maneuvers
    from bayeslat.loop.report import summary_line

    if args.validate is not None or args.figure is not None:
        raise BayeslatError(f"diagnose of {len(segments)} maneuvers takes no --validate or "
                            "--figure: each effect found is checked on each maneuver instead")
    spectra = [_segment_spectra(args, *segment, loop=True) for segment in segments]
    noise = spectra[0][2]       # one form: --noise, or the loop's for every file type
    records = [record for record, _, _ in segments]
    checked = _check_before_fit(args, records, [model.aircraft for model, _, _ in spectra])
    hints = {} if checked is None else hints_from_check(checked)
    settings = LoopSettings(noise=noise, process_noise=_process_noise_mode(args, noise),
                            hints=tuple(hints))
    result, report = diagnose_maneuvers(
        [(model, fdata, record) for (model, fdata, _), record in zip(spectra, records)],
        settings)
    doc = result.to_json()
    paths = [path for _, _, path in segments]
    doc["segments"] = [
        {"label": label, "source": str(fdata.source),
         "estimation": _estimation_record(args, Likelihood(model, fdata, noise=form), path,
                                          paths[:i].count(path))}
        for i, (label, (model, fdata, form), path) in enumerate(zip(report["labels"],
                                                                   spectra, paths))]
    doc["consistency"] = report
    doc["data_check"] = None if checked is None else {
        "channels": checked.as_dict()["channels"], "hints": hints}
    _json_dump(doc, args.output, args.force)
    added = ", ".join(a["effect"] for a in doc["added"]) or "nothing"
    lines = [f"{name} " + ("consistent" if entry["consistent"] else "NOT consistent"
                           if entry["consistent"] is False else "not testable")
             + " across maneuvers" for name, entry in report["effects"].items()]
    print(f"wrote {args.output}: {len(segments)} maneuvers fitted jointly; added {added}; "
          f"{summary_line(doc)}" + (f"; {'; '.join(lines)}" if lines else ""),
          file=sys.stderr)
    if not (result.before.result.converged and result.after.result.converged):
        print("warning: a fit of the loop did not converge (see 'converged' and 'warnings' "
              f"in {args.output})", file=sys.stderr)
        return NOT_CONVERGED
    return 0


def _check_before_fit(args, data, aircraft):
    """Refuse a unit or sign error the kinematics show; report other findings on one line
    (``data``, ``aircraft``: a record and its airplane, or lists of them, checked with one
    calibration). Returns the check (None with --no-check)."""
    if args.no_check:
        return None
    from bayeslat.data.check import check

    result = check(data, aircraft)
    refusal = result.refusal()
    if refusal:
        raise BayeslatError(refusal)
    if result.notes():
        print(f"data check: {'; '.join(result.notes())}", file=sys.stderr)
    return result


def _cmd_check(args) -> int:
    from bayeslat.atomic import check_writable
    from bayeslat.data.check import check

    if args.output is not None:
        check_writable(args.output, args.force)
    records, aircraft = zip(*(_read_with_aircraft(args, path) for path in args.data))
    result = check(list(records), list(aircraft))
    print(result.table())
    if args.output is not None:
        _json_dump(result.as_dict(), args.output, args.force)
        print(f"wrote {args.output}", file=sys.stderr)
    summary = result.refusal() or "; ".join(result.notes()) or "all channels consistent"
    print(f"data check: {summary}", file=sys.stderr)
    return 0


def _cmd_study(args) -> int:
    from bayeslat.paper.runner import run_study

    if args.name == "notebooks":
        from bayeslat.paper.studies.notebooks import INSTALL, missing_extra

        missing = missing_extra()
        if missing:
            raise BayeslatError(f"study notebooks needs the optional notebooks extra "
                                f"(missing {', '.join(missing)}); install it with {INSTALL}")

    for env, value in (("BAYESLAT_SCHEDULER", args.scheduler),
                       ("BAYESLAT_DASK_WORKERS", args.dask_workers),
                       ("BAYESLAT_PROCESSES", args.processes)):
        if value is not None:
            os.environ[env] = str(value)
    folder = run_study(args.name, args.output, fast=args.fast, force=args.force,
                       resume=args.resume, progress=_progress(args.progress))
    print(f"wrote {folder}", file=sys.stderr)
    return 0


def _cmd_bench(args) -> int:
    from bayeslat.bench import run_benchmarks

    print(json.dumps(run_benchmarks(quick=args.quick), indent=2))
    return 0


def _cmd_aircraft(args) -> int:
    from bayeslat.aircraft.template import aircraft_template

    sys.stdout.write(aircraft_template())
    return 0


def _cmd_report(args) -> int:
    from bayeslat.report.write import write_report

    index = write_report(args.source, args.output, data=args.data, aircraft=args.aircraft,
                         all_parameters=args.all_parameters, force=args.force)
    print(f"wrote {index}", file=sys.stderr)
    return 0


def _cmd_list(args) -> int:
    if args.what == "aircraft":
        from bayeslat.aircraft import builtin_aircraft, load_aircraft

        for name in builtin_aircraft():
            print(f"{name:16s} {load_aircraft(name).description}")
    elif args.what == "inputs":
        from bayeslat.sim.inputs import INPUT_FORMS

        for name, text in INPUT_FORMS.items():
            print(f"{name:10s} {text}")
    elif args.what == "effects":
        from bayeslat.model.effects import EFFECT_KINDS

        for name, text in EFFECT_KINDS.items():
            print(f"{name:28s} {text}")
    else:
        from bayeslat.paper.runner import STUDIES

        for name, text in STUDIES.items():
            print(f"{name:12s} {text}")
    return 0


_COMMANDS = {"simulate": _cmd_simulate, "estimate": _cmd_estimate, "sample": _cmd_sample,
             "diagnose": _cmd_diagnose, "check": _cmd_check, "study": _cmd_study,
             "bench": _cmd_bench, "aircraft": _cmd_aircraft, "list": _cmd_list,
             "report": _cmd_report}


#: the thread-count variables of the BLAS libraries numpy and scipy may load
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """BLAS at one thread in this process and its children, unless the user set a count.

    The package's matrices are small (4 x 4 state equations, 5 x 5 noise covariances,
    information matrices of some twenty parameters) and come in batches over frequencies
    and walkers: there, BLAS threads spin and contend for the cores (with two workers of
    ``study paper`` on two cores most of the CPU went to spinning) and save nothing. Takes
    effect when called before numpy is first imported, as the command line does."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    single_threaded_blas()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return _COMMANDS[args.command](args)
    except SystemExit as exc:  # --help, or argparse's own exits
        return int(exc.code or 0)
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except BayeslatError as exc:
        print(f"bayeslat: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        detail = f": {exc}" if str(exc) else ""
        print(f"bayeslat: interrupted{detail}; outputs written so far are complete",
              file=sys.stderr)
        return 130
    except Exception as exc:  # internal error: short message, exit 1
        if os.environ.get("BAYESLAT_DEBUG"):
            raise
        print(f"bayeslat: internal error: {type(exc).__name__}: {exc} "
              "(set BAYESLAT_DEBUG=1 for a traceback)".splitlines()[0], file=sys.stderr)
        return 1


def _json_dump(obj, path: Path, force: bool) -> None:
    from bayeslat.atomic import atomic_write

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=2, allow_nan=True)
            fh.write("\n")

    atomic_write(path, write, force=force)


if __name__ == "__main__":
    sys.exit(main())
