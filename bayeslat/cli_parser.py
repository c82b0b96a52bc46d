"""The arguments of the ``bayeslat`` command line: every sub-command's options, with
their defaults in ``--help`` and the exit statuses in the epilog.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bayeslat import __version__
from bayeslat.errors import BayeslatError
from bayeslat.names import (CASES, DEFAULT_MOVES, DEFAULT_STEPS, DISTURBANCES, NOISE_FORMS,
                            POSTERIOR_NOISE, PROCESS_NOISE_MODES, SAMPLER_MOVES)

#: the exit status when the output was written but the fit or the chain did not converge
NOT_CONVERGED = 3
NO_CHECK_HELP = ("skip the data check (the kinematics refuse a channel whose scale factor "
                 "says degrees, deg/s, m/s^2 or a flipped sign; see bayeslat check)")

EXIT_STATUS = ("exit status: 0 success; 2 bad input or a refused overwrite (one line on "
               "stderr); 3 the output was written but the fit or the chain did not converge "
               "(estimate, sample, diagnose); 1 internal error (set BAYESLAT_DEBUG=1 for a "
               "traceback)")


class _HelpFormatter(argparse.HelpFormatter):
    """Shows every option's default: appended as ``(default: X)`` unless the help text
    already says what the default is (or there is none: a flag, a required option)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("default" in text or default is None or isinstance(default, bool)
                or default == argparse.SUPPRESS or default == [] or action.required
                or not action.option_strings):
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2, defaults in the help, and the exit
    statuses in the epilog."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        kwargs.setdefault("epilog", EXIT_STATUS)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # noqa: D102 - argparse API
        raise UsageError(f"{self.prog}: {message} (see --help)")


class UsageError(Exception):
    """A command line argparse refused (exit status 2)."""


def _positive(kind):
    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a {kind.__name__}") from None
        if not 0 < value < float("inf"):
            raise argparse.ArgumentTypeError(f"'{text}' must be positive and finite")
        return value
    return convert


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(
            f"noise fraction {text} must be a fraction of each channel's RMS in [0, 1) "
            "(0.05 = 5 %)")
    return value


def _add_output(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("-o", "--output", required=True, type=Path, help=help_text)
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")


def _add_data_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, nargs="+",
                   help="flight data (.csv, .nc or SIDPAC .mat); estimate fits several files, "
                   "or the segments of a file with time gaps, jointly (shared derivatives; "
                   "boundary terms and noise per maneuver), as does sample; diagnose runs the loop on "
                   "each and checks every effect found on all")
    p.add_argument("--aircraft", default=None,
                   help="built-in name or TOML path (default: from each data file's metadata; "
                   "a relative path there is taken from the data file's folder)")
    p.add_argument("--columns", default=None, metavar="NAME=COLUMN,...",
                   help="the file's columns holding the channels, e.g. beta=Beta_deg,p=P_dps "
                   "(default: columns named t, beta, p, r, phi, ay, dr, da, in any case; "
                   "V=COLUMN for an airspeed)")
    p.add_argument("--units", default=None, metavar="NAME=UNIT,...",
                   help="units of the channels in the file, converted on reading, e.g. "
                   "beta=deg,p=deg/s,ay=m/s2 (rad, deg; rad/s, deg/s; g, m/s2, ft/s2; "
                   "s, ms; m/s, ft/s, kt for V); overrides '# units:' lines (default: the package's "
                   "units, rad, rad/s, g, s)")
    p.add_argument("--model", default="III", choices=CASES,
                   help="model case (I = all unsteady terms, III = quasi-steady)")
    p.add_argument("--band", nargs=2, type=float, metavar=("LO", "HI"), default=None,
                   help="frequency band in rad/s (default 0.1 10, or 0.628 9.425 for .mat)")
    p.add_argument("--step", type=_positive(float), default=None,
                   help="uniform frequency step in rad/s (default: natural grid 2 pi k/T; "
                   "0.1257 = 0.02 Hz for .mat)")
    p.add_argument("--detrend", action=argparse.BooleanOptionalAction, default=None,
                   help="remove the line joining each channel's end samples (default: on "
                   "for .mat, off otherwise)")
    p.add_argument("--noise", choices=NOISE_FORMS, default=None,
                   help="noise covariance form (default: sidpac for .mat, reproducing "
                   "SIDPAC's fdoe weighting; diagonal otherwise, and for diagnose)")
    p.add_argument("--process-noise", choices=PROCESS_NOISE_MODES, default=None,
                   help="model turbulence in the noise: auto = when the data show it "
                   "(likelihood-ratio test), on, or off (default: auto; off with --noise "
                   "sidpac, so that SIDPAC reproductions stay as they are)")
    p.add_argument("--prior", type=_prior, action="append", default=[],
                   metavar="NAME=VALUE,SD|NAME=LOWER..UPPER",
                   help="a prior on a parameter (repeatable): Gaussian, e.g. Cnr=-0.2,0.05 "
                   "(the estimate is then the MAP), or uniform bounds, e.g. Cnr=-1..0 "
                   "(default: the airplane file's [priors], else uniform on +/- 5 per rad)")


def _prior(text: str):
    """``NAME=VALUE,SD`` or ``NAME=LOWER..UPPER`` as (name, Parameter fields)."""
    from bayeslat.inference.priors import parse_prior_option  # scipy: only when used

    try:
        return parse_prior_option(text)
    except BayeslatError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _thin(text: str):
    return text if text == "auto" else _positive(int)(text)


def _turbulence(text: str):
    """``CHANNEL:SIGMA:L_M[:SPECTRUM]`` as a :class:`bayeslat.sim.turbulence.Turbulence`."""
    from bayeslat.sim.turbulence import Turbulence  # scipy-heavy: only when the option is used

    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise argparse.ArgumentTypeError(f"'{text}': expected CHANNEL:SIGMA:L_M[:SPECTRUM]")
    channel, sigma, length = (part.strip() for part in parts[:3])
    try:
        sigma_value = float(sigma)
        length_m = float(length) if length else None
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': SIGMA and L_M must be numbers") from None
    spectrum = parts[3].strip() if len(parts) == 4 else "dryden1"
    try:
        return Turbulence(channel, sigma_value, L=length_m, spectrum=spectrum)
    except BayeslatError as exc:
        raise argparse.ArgumentTypeError(f"'{text}': {exc}") from None


def package_version() -> str:
    """The installed distribution's version (``bayeslat.__version__`` from a source tree
    that is not installed)."""
    # importlib.metadata scans the installed distributions: only when --version is asked
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("bayeslat")
    except PackageNotFoundError:
        return __version__


class _VersionAction(argparse.Action):
    """``--version``: print ``bayeslat <version>`` and exit, the version looked up only then."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the version and exit", **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"bayeslat {package_version()}")        # on stdout, as argparse's own
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = _Parser(prog="bayeslat", description=(
        "Identify lateral-directional aerodynamics from flight data: frequency-domain "
        "maximum likelihood with Cramer-Rao bounds and emcee posteriors, with the unsteady "
        "vortex aerodynamics of Singh & Raisinghani."))
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate a lateral maneuver and write a data file",
                       description="Simulate a lateral maneuver in the time domain "
                       "(Duhamel integrals for the unsteady terms) and write CSV or netCDF.")
    p.add_argument("--aircraft", default="navion-sweep30", help="built-in name or TOML path")
    p.add_argument("--input", default="paper", dest="input_form",
                   help="input form (bayeslat list inputs)")
    p.add_argument("--model", default="I", choices=CASES, dest="case",
                   help="model case generating the data (I = all unsteady terms)")
    p.add_argument("--case", choices=CASES, dest="case", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)                      # the former name of --model
    p.add_argument("--noise-fraction", type=_fraction, default=0.0, dest="noise",
                   metavar="FRACTION",
                   help="Gaussian measurement noise: its standard deviation as a fraction "
                   "of each channel's RMS (0.05 = 5 %%)")
    p.add_argument("--noise", type=_fraction, dest="noise", default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)              # the former name of --noise-fraction
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--duration", type=_positive(float), default=30.0, help="record length, s")
    p.add_argument("--dt", type=_positive(float), default=0.02, help="sample interval, s")
    p.add_argument("--turbulence", type=_turbulence, action="append", default=[],
                   metavar="CHANNEL:SIGMA:L_M[:SPECTRUM]",
                   help="a random disturbance (repeatable): CHANNEL one of "
                   f"{', '.join(DISTURBANCES)}; SIGMA its standard deviation (rad, rad/s or "
                   "rad/s^2); L_M the scale length in m (tau = L/U; empty for white); "
                   "SPECTRUM dryden1 (default), dryden2 or white")
    p.add_argument("--turbulence-seed", type=int, default=0,
                   help="turbulence seed (independent of the noise seed)")
    p.add_argument("--keep-disturbances", action="store_true",
                   help="also write the disturbance time histories as columns named by channel")
    _add_output(p, "output data file (.csv or .nc)")

    p = sub.add_parser("estimate", help="maximum-likelihood estimate with Cramer-Rao bounds",
                       description="Frequency-domain output-error MLE; writes FIT.json. "
                       "For SIDPAC .mat files the airplane comes from the file and the "
                       "defaults follow SIDPAC's Example 7.1 (end-point detrending, "
                       "0.02 Hz steps).")
    _add_data_options(p)
    p.add_argument("--coloured", action="store_true",
                   help="also report coloured-residual (Morelli-Klein) bounds")
    p.add_argument("--no-check", action="store_true", help=NO_CHECK_HELP)
    _add_output(p, "FIT.json to write")

    p = sub.add_parser("sample", help="sample the Bayesian posterior with emcee",
                       description="MLE first, then emcee from the MLE and its CRB ball on "
                       "the same likelihood; writes arviz InferenceData (netCDF) with a "
                       "convergence report in its attributes.")
    _add_data_options(p)
    p.add_argument("--walkers", type=_positive(int), default=None,
                   help="ensemble size (default 4 per parameter, at least 32)")
    p.add_argument("--steps", type=_positive(int), default=None,
                   help="steps per walker (default: " + ", ".join(
                       f"{n} with --moves {m}" for m, n in DEFAULT_STEPS.items()) + ")")
    p.add_argument("--burn", type=int, default=None, help="steps discarded (default steps/5)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (same seed, same chain)")
    p.add_argument("--moves", choices=SAMPLER_MOVES, default=DEFAULT_MOVES,
                   help=f"emcee moves. {DEFAULT_MOVES} (the default, as the MLE and its "
                   "covariance describe a unimodal posterior well): 70%% of the steps draw "
                   "every walker afresh from a multivariate t around the MLE with its "
                   "covariance, 30%% are differential evolution; the draws are then nearly "
                   "independent (tau of a few steps, tens with de), and a posterior far from "
                   "the MLE's Gaussian still mixes through the DE share (a low acceptance "
                   "and a long tau in the report say so). de: differential evolution alone, "
                   "for a posterior the MLE's covariance describes badly. stretch: emcee's "
                   "stretch move")
    p.add_argument("--thin", type=_thin, default="auto",
                   help="keep every N-th step after the burn-in; auto: N = max(1, floor(min "
                   "tau / 2)), tau the autocorrelation times (default: auto)")
    p.add_argument("--pointwise", action="store_true",
                   help="also store the log-likelihood per frequency and draw (needed for "
                   "LOO model comparison; the largest part of the file)")
    p.add_argument("--posterior-noise", choices=POSTERIOR_NOISE, default="plugin",
                   help="noise covariance fixed at the MLE's, or marginalised (Jeffreys)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="emcee HDF5 checkpoint file (default: OUTPUT with suffix .chain.h5); "
                   "removed once the posterior is written, unless --keep-checkpoint")
    p.add_argument("--keep-checkpoint", action="store_true",
                   help="keep the checkpoint (the whole chain) after the run, e.g. to extend "
                   "it later with --resume and more --steps")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from its checkpoint (same seed, same "
                   "final chain as an uninterrupted run)")
    p.add_argument("--no-check", action="store_true", help=NO_CHECK_HELP)
    _add_output(p, "POSTERIOR.nc to write")

    p = sub.add_parser("diagnose", help="residual -> missing effect -> refit -> before/after",
                       description="Fit, analyse the residuals, trace them to an effect of "
                       "the catalogue (bayeslat list effects), add it, refit, and report the "
                       "error before and after; writes LOOP.json.")
    _add_data_options(p)
    p.add_argument("--validate", type=Path, default=None,
                   help="a second maneuver: prediction error before and after (default: "
                   "none)")
    p.add_argument("--figure", type=Path, default=None,
                   help="also write the residual spectra before/after as an image (default: "
                   "none)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a progress bar over the loop's steps on stderr, with each step's "
                   "line (default: when stderr is a terminal)")
    p.add_argument("--no-check", action="store_true",
                   help=NO_CHECK_HELP + "; without it the check's skews and biases are "
                   "refitted as candidates (sensor delays, biases)")
    _add_output(p, "LOOP.json to write")

    p = sub.add_parser("report", help="an HTML report of a fit, a posterior or a loop run",
                       description="Write one self-contained HTML page (images embedded, "
                       "the PNGs beside it) for FIT.json, POSTERIOR.nc or LOOP.json: measured "
                       "against model time histories (initial states and output biases "
                       "fitted), output and residual spectra with the noise level, the "
                       "parameter table, the correlation map, corner and trace plots, the "
                       "loop's before and after.")
    p.add_argument("source", type=Path, help="FIT.json, POSTERIOR.nc or LOOP.json")
    p.add_argument("data", type=Path, nargs="*",
                   help="the flight data file (default: the one the source records)")
    p.add_argument("--aircraft", default=None,
                   help="built-in name or TOML path (default: the one the source records)")
    p.add_argument("--all-parameters", action="store_true",
                   help="corner and trace plots of every parameter (default: at most 8, "
                   "the least informed)")
    p.add_argument("-o", "--output", type=Path, required=True, help="folder to write")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")

    p = sub.add_parser("check", help="check the channels against the kinematics: bias, "
                       "scale factor and time skew per channel",
                       description="Data compatibility: phi' against p and r, beta' against "
                       "a_y, r, phi and p; per channel a bias, a scale factor and a time skew "
                       "with bounds, and a verdict naming a likely unit or sign error. One "
                       "calibration for all the files given; prints a table, writes CHECK.json.")
    p.add_argument("data", type=Path, nargs="+", help="flight data (.csv, .nc or SIDPAC .mat)")
    p.add_argument("--aircraft", default=None,
                   help="built-in name or TOML path (default: from each file's metadata)")
    p.add_argument("--columns", default=None, metavar="NAME=COLUMN,...",
                   help="the files' columns holding the channels (as for estimate; default: "
                   "the channels' own names)")
    p.add_argument("--units", default=None, metavar="NAME=UNIT,...",
                   help="units of the channels in the files (as for estimate; default: rad, "
                   "rad/s, g, s)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="CHECK.json to write (default: none, the table only)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")

    p = sub.add_parser("study", help="run a study (bayeslat list studies) and write its report",
                       description="Run a study of the paper's reproduction (shipped "
                       "with the package) and write its tables, figures and report into a "
                       "folder.")
    p.add_argument("name", help="study name, or 'paper' for all of them")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="output folder (default: report/NAME)")
    p.add_argument("--fast", action="store_true", help="CI smoke size")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="paper: a progress bar over the studies with its ETA on stderr "
                   "(default: when stderr is a terminal; else one line per study)")
    p.add_argument("--resume", action="store_true",
                   help="paper: reuse the studies an interrupted run finished")
    p.add_argument("--scheduler", default=None,
                   help="run the studies' tasks on the Dask scheduler at this address "
                   "(default: no Dask)")
    p.add_argument("--dask-workers", type=_positive(int), default=None,
                   help="run the studies' tasks on a local Dask cluster of N workers "
                   "(default: no Dask)")
    p.add_argument("--processes", type=_positive(int), default=None,
                   help="local process pool size for the studies' tasks (1 = serial; "
                   "default: one process per usable CPU)")

    p = sub.add_parser("bench", help="print benchmark figures as one JSON object",
                       description="Measure log-likelihood evaluations per second "
                       "against their baselines, the Twin Otter MLE time, the process-noise "
                       "cost, seconds to 1000 effective samples and the peak memory of "
                       "'study paper --fast'; print them as one JSON object on stdout "
                       "(benchmarks/README.md explains each figure).")
    p.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")

    p = sub.add_parser("aircraft", help="airplane files: 'template' prints a commented one",
                       description="Print a commented airplane TOML template on stdout: "
                       "every key, its units and the model cases that need it "
                       "(bayeslat aircraft template > my.toml).")
    p.add_argument("what", choices=("template",), help="what to print")

    p = sub.add_parser("list", help="list aircraft, input forms, effects or studies",
                       description="Print what is built in, one name per line with a "
                       "description: the airplane files, the input forms of simulate "
                       "--input, the effects diagnose can add, the studies of study NAME.")
    p.add_argument("what", choices=("aircraft", "inputs", "effects", "studies"),
                   help="what to list: aircraft, inputs, effects or studies")
    return parser
