"""What every study shares: the output collector, the study sizes, and a cache.

The studies use only bayeslat's public functions; this module gathers their outputs
(tables as data and CSV, figures as PNG, findings, statements on the agreement with the
paper, timings, seeds) and shares expensive inputs between studies (simulated maneuvers,
fits, the lag-by-lag bias decomposition, posteriors).

Cache: in memory, one per process (see :func:`cached`); the paper run's plan puts the
studies that share fits and posteriors in the same worker process.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from bayeslat.aero.indicial_exact import with_downwash
from bayeslat.paper import experiments as paper
from bayeslat.paper.report import DPI, render_markdown

#: verdicts of an agreement statement
VERDICTS = ("agrees", "partly agrees", "differs", "not compared")


# --------------------------------------------------------------------------- sizes
def settings(fast: bool) -> paper.StudySettings:
    """The estimation settings: the paper's 120 s records, or 20 s in fast mode."""
    return paper.StudySettings(duration=20.0) if fast else paper.StudySettings()


def physics_downwash(s: paper.StudySettings) -> paper.StudySettings:
    """The settings with the airplane's tail downwash at its physics (DATCOM) value.

    The reproduction's airplane (navion-sweep30) carries the one-panel downwash gradient
    calibrated to the paper's Table 2; this is the alternative the Table 1-2 studies show.
    """
    return replace(s, aircraft=with_downwash(s.aircraft, "datcom"))


def sampler(fast: bool, purpose: str = "crosscheck") -> dict:
    """emcee sizes and moves: walkers, steps, burn-in, moves.

    The moves are the independence proposal from the MLE's t approximation mixed with DE
    (``bayeslat.inference.sampler``): on these near-Gaussian posteriors tau is about 3
    steps, so the full-size chains are 80-150 tau long. ``crosscheck`` (case I against
    its MLE) runs longest; ``shift`` (cases II/III, and the second input form) is
    shorter: a shift of many sd does not need a precise sd. The fast chains are long
    enough to converge too (N/tau >= 50 needs 50 tau; on the 20 s records tau is about
    3.5-4 steps, so 245 kept steps are 60-70 tau, and 15 burn-in steps are over 2 tau),
    so that the fast report's posterior findings are established; its steps are cheap
    (fewer frequencies).
    """
    if fast:
        return {"walkers": 36, "steps": 260, "burn": 15, "moves": "independence"}
    if purpose == "crosscheck":
        return {"walkers": 40, "steps": 500, "burn": 50, "moves": "independence"}
    return {"walkers": 40, "steps": 300, "burn": 50, "moves": "independence"}


NOISE_SEED = 1          # noise seed of the Table 1 maneuvers (paper.table1's default)
SAMPLER_SEED = 0        # emcee seed (same seed, same chain)
TABLE3_SEEDS = (1, 2, 3)


# --------------------------------------------------------------------------- the collector
class Study:
    """Collects one study's outputs in ``out_dir`` and returns them as a dict."""

    def __init__(self, name: str, title: str, out_dir, fast: bool):
        self.name, self.title, self.fast = name, title, bool(fast)
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        self.doc: dict = {"name": name, "title": title, "status": "ok", "fast": self.fast,
                          "text": [], "statements": [], "findings": [], "tables": [],
                          "figures": [], "links": [], "timings": {}, "seeds": {},
                          "settings": {}}

    # ----- content
    def text(self, paragraph: str) -> None:
        self.doc["text"].append(paragraph)

    def setting(self, **values) -> None:
        self.doc["settings"].update({k: _plain(v) for k, v in values.items()})

    def seed(self, **values) -> None:
        self.doc["seeds"].update({k: _plain(v) for k, v in values.items()})

    def record(self, **values) -> None:
        """Top-level values of result.json (what a caller reads without parsing tables)."""
        self.doc.update({k: _plain(v) for k, v in values.items()})

    def finding(self, result: str, finding: str, holds: bool, detail: str = "",
                requires: Mapping | None = None) -> bool:
        """One finding checked; ``requires`` maps a label to each posterior it reads.

        A finding read from a chain that did not converge is not established
        (``established`` False, ``holds`` False; the report reads "not established: the
        chain did not converge (...)"): its detail says which chain failed and how, then
        what the finding read on that chain.
        """
        failed = unconverged(requires) if requires else []
        entry = {"result": result, "finding": finding, "holds": bool(holds) and not failed,
                 "detail": detail}
        if failed:
            entry["established"] = False
            one = len(failed) == 1
            entry["detail"] = (f"the {'chain' if one else 'chains'} did not converge ("
                               + "; ".join(failed) + ")"
                               + (f"; on {'that chain' if one else 'those chains'}: {detail}"
                                  if detail else ""))
        self.doc["findings"].append(entry)
        return entry["holds"]

    def convergence(self, key: str, title: str, chains: Mapping, label: str = "case") -> None:
        """The convergence of each chain (``chains``: label -> PosteriorResult) and its
        N/tau per parameter, as two tables."""
        # the sampler brings emcee and arviz: imported only by the studies that sample
        from bayeslat.inference.sampler import MIN_ESS, MIN_TAU_MULTIPLE
        rows = [[name, post.chain.shape[1], post.settings["steps"], post.settings["burn"],
                 post.settings["moves"], float(np.nanmax(post.autocorr_time)),
                 float(np.nanmin(post.n_over_tau)), float(np.nanmin(post.ess)),
                 float(np.mean(post.acceptance_fraction)), post.converged,
                 len(post.warnings), post.elapsed_s] for name, post in chains.items()]
        self.table(key, title, [label, "walkers", "steps", "burn", "moves", "tau max (steps)",
                                "N/tau min", "ESS min", "acceptance", "converged",
                                "warnings", "time (s)"], rows,
                   formats={"tau max (steps)": ".1f", "N/tau min": ".1f", "ESS min": ".0f",
                            "acceptance": ".3f", "time (s)": ".1f"},
                   note=f"converged: N/tau >= {MIN_TAU_MULTIPLE:g} for every parameter, bulk "
                        f"ESS >= {MIN_ESS:g}, burn-in >= 2 tau, acceptance sane "
                        "(bayeslat.inference.sampler). A finding read from a chain that did "
                        "not converge reads 'not established'.",
                   text_columns=(label, "moves"))
        names = list(dict.fromkeys(n for post in chains.values() for n in post.names))
        ratio = {name: dict(zip(post.names, post.n_over_tau)) for name, post in chains.items()}
        self.table(f"{key}_n_over_tau", "Chain length in autocorrelation times (N/tau) per "
                   "parameter", ["parameter"] + list(chains),
                   [[n] + [ratio[c].get(n) for c in chains] for n in names],
                   formats={c: ".0f" for c in chains},
                   note=f"N: kept steps per walker; tau: integrated autocorrelation time "
                        f"(emcee); converged needs N/tau >= {MIN_TAU_MULTIPLE:g}.",
                   text_columns=("parameter",))

    def statement(self, result: str, verdict: str, text: str) -> None:
        """Whether the reproduction of one paper result agrees, and where/why it differs."""
        if verdict not in VERDICTS:
            raise ValueError(f"verdict {verdict!r}; expected one of {VERDICTS}")
        if self.fast:
            text = "(fast run: smoke size, not the reproduction) " + text
        self.doc["statements"].append({"result": result, "verdict": verdict, "text": text})

    def table(self, key: str, title: str, columns, rows, *, note: str = "",
              formats: dict | None = None, text_columns=()) -> dict:
        rows = [[_plain(v) for v in row] for row in rows]
        folder = self.out / "tables"
        folder.mkdir(exist_ok=True)
        with open(folder / f"{key}.csv", "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(columns)
            writer.writerows([["" if v is None else v for v in row] for row in rows])
        table = {"key": key, "title": title, "columns": list(columns), "rows": rows,
                 "note": note, "formats": dict(formats or {}),
                 "text_columns": list(text_columns), "csv": f"tables/{key}.csv"}
        self.doc["tables"].append(table)
        return table

    def figure(self, key: str, fig, caption: str, *, embed: bool = True) -> str:
        """Save ``fig`` as figures/KEY.png at the reports' resolution :data:`DPI` (the
        figure's size in inches sets its size in pixels): a figure of the report, or
        unless ``embed`` a file the report links to."""
        folder = self.out / "figures"
        folder.mkdir(exist_ok=True)
        path = folder / f"{key}.png"
        fig.savefig(path, dpi=DPI)
        if embed:
            self.doc["figures"].append({"key": key, "path": f"figures/{key}.png",
                                        "caption": caption})
        else:
            self.link(f"figures/{key}.png", caption)
        return str(path)

    def link(self, path: str, caption: str) -> None:
        """A file of the study (relative to its folder) the report links to."""
        self.doc["links"].append({"path": path, "caption": caption})

    @contextlib.contextmanager
    def timer(self, label: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.doc["timings"][label] = self.doc["timings"].get(label, 0.0) + \
                time.perf_counter() - t0

    def not_available(self, reason: str) -> dict:
        """Finish as "not available" (a prerequisite is missing), saying why."""
        self.doc["status"] = "not available"
        self.doc["reason"] = reason
        self.text(f"Not available: {reason}")
        return self.finish()

    def finish(self) -> dict:
        self.doc["wall_time_s"] = time.perf_counter() - self.t0
        self.doc["cpu_time_s"] = time.process_time() - self.c0
        doc = _plain(self.doc)
        (self.out / "result.json").write_text(json.dumps(doc, indent=2, allow_nan=True) + "\n",
                                              encoding="utf-8")
        (self.out / "report.md").write_text(
            render_markdown([doc], {"fast": self.fast, "wall_time_s": doc["wall_time_s"]},
                            prefix=False), encoding="utf-8")
        return doc


def unconverged(chains: Mapping) -> list[str]:
    """Why each chain of ``chains`` (label -> PosteriorResult) did not converge, one line
    per failed chain: its shortest N/tau when that is below the limit, else its first
    convergence problem."""
    # the sampler brings emcee and arviz: imported only by the studies that sample
    from bayeslat.inference.sampler import MIN_TAU_MULTIPLE
    out = []
    for name, post in chains.items():
        if post.converged:
            continue
        shortest = float(np.nanmin(post.n_over_tau))
        reason = (f"min N/tau {shortest:.1f} < {MIN_TAU_MULTIPLE:g}"
                  if shortest < MIN_TAU_MULTIPLE else post.warnings[0])
        out.append(f"{name}: {reason}")
    return out


def _plain(v):
    """JSON-able Python values (numpy scalars to floats, non-finite floats to None)."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        x = float(v)
        return x if math.isfinite(x) else None
    if isinstance(v, Path):
        return str(v)
    if v is None or isinstance(v, str):
        return v
    return str(v)


# --------------------------------------------------------------------------- the cache
_MEMORY: dict = {}


def cached(kind: str, key, compute):
    """``compute()`` once per (kind, key) in this process.

    Memory only: nothing is read back from disk, so no file a user could plant is ever
    deserialised (bayeslat loads files as data only, never as code or pickles). A paper
    run's worker processes each keep their own cache; the study plan groups studies that
    share fits.
    """
    token = (kind, repr(key))
    if token not in _MEMORY:
        _MEMORY[token] = compute()
    return _MEMORY[token]


def _settings_key(s: paper.StudySettings):
    aircraft = s.aircraft if isinstance(s.aircraft, str) else (
        s.aircraft.name, tuple(sorted((k, q.value) for k, q in s.aircraft.values.items())),
        tuple(sorted(s.aircraft.derivatives.items())))
    return (aircraft, s.band, s.duration, s.dt, s.input, s.noise_form)


# --------------------------------------------------------------------------- shared inputs
def clean(s: paper.StudySettings, input: str | None = None):
    """The noise-free case I maneuver (time-domain Duhamel simulation)."""
    form = input or s.input
    return cached("clean", (_settings_key(s), form),
                  lambda: paper.simulate_truth(s, input=form))


def noisy(s: paper.StudySettings, noise: float, seed: int, input: str | None = None):
    return paper.simulate_truth(s, noise=noise, seed=seed, input=input,
                                clean=clean(s, input))


def case_fit(s: paper.StudySettings, case: str, noise: float, seed: int,
             input: str | None = None) -> paper.CaseFit:
    """One MLE of one case on one noisy (or clean) case I maneuver."""
    form = input or s.input

    def compute():
        data = noisy(s, noise, seed, form)
        return paper.CaseFit(case, float(noise), int(seed), form,
                             paper.estimate_case(data, case, s))

    return cached("fit", (_settings_key(s), case, float(noise), int(seed), form), compute)


def table1_fits(s: paper.StudySettings, noises=(0.0, 0.05, 0.10), seed: int = NOISE_SEED):
    """paper.table1's fits (every case at every noise level, same maneuver), shared."""
    return [case_fit(s, case, noise, seed) for noise in noises for case in paper.CASES]


def bias_decomposition(s: paper.StudySettings, case: str = "II"):
    """paper.bias_decomposition, its "all lags" data the shared clean maneuver."""
    return cached("bias", (_settings_key(s), case),
                  lambda: paper.bias_decomposition(s, case=case, clean=clean(s)))


def posteriors(s: paper.StudySettings, input: str | None, fast: bool,
               purposes: dict | None = None) -> dict:
    """MLE and posterior of cases I, II, III on one 5 % noise maneuver (in memory only).

    ``purposes`` maps case -> sampler size name (default: case I "crosscheck", II and III
    "shift"). Returns {case: (FitResult, PosteriorResult)}, as paper.posterior_cases.
    """
    purposes = purposes or {"I": "crosscheck", "II": "shift", "III": "shift"}
    form = input or s.input
    out = {}
    for case, purpose in purposes.items():
        size = sampler(fast, purpose)

        def compute(case=case, size=size):
            mle = case_fit(s, case, 0.05, NOISE_SEED, form).result     # shared with Table 1, 3
            run = paper.posterior_cases(s, noise=0.05, seed=NOISE_SEED, input=form,
                                        cases=(case,), sampler_seed=SAMPLER_SEED,
                                        clean=clean(s, form), fits={case: mle}, **size)
            return run[case]

        out[case] = cached("posterior", (_settings_key(s), form, case, tuple(size.items())),
                           compute)
    return out


def thinned(result, every: int):
    """A posterior result keeping every ``every``-th draw (for the pointwise LOO)."""
    if every <= 1:
        return result
    return replace(result, chain=result.chain[::every], log_prob=result.log_prob[::every],
                   accepted=result.accepted[::every])


# --------------------------------------------------------------------------- small helpers
def rel(value: float, reference: float) -> float:
    """Relative change in % of |reference| (absolute change x 100 when reference is 0)."""
    return 100.0 * (value - reference) / abs(reference) if reference else 100.0 * value


def verdict_from(checks) -> str:
    """'agrees' if all checks hold, 'differs' if none, 'partly agrees' otherwise."""
    checks = [bool(c) for c in checks]
    if all(checks):
        return "agrees"
    if not any(checks):
        return "differs"
    return "partly agrees"
