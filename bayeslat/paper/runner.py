"""Run the studies of :mod:`bayeslat.paper.studies` and write their reports (``bayeslat study``).

Each study is a module ``bayeslat.paper.studies.NAME`` with a ``run(out_dir, fast) -> dict``
function that writes its tables (CSV), figures (PNG), ``result.json`` and ``report.md``
into ``out_dir`` and returns what it wrote; the studies ship with the package, so
``bayeslat study`` runs from an installed package in any folder. :func:`run_study` runs
one study, or every study for ``paper``, into a temporary sibling folder and renames it
into place only when the run is complete, so an interrupted run never leaves a half
report and never damages the folder it was about to replace.

``paper`` runs the studies in a pool of worker processes (as many as CPUs, at most one
per unit of ``_PAPER_PLAN``; ``BAYESLAT_STUDY_WORKERS`` overrides). A unit is a list of
studies run in order in one process: each worker keeps its own in-memory cache of
maneuvers, fits and posteriors, so the studies that share most are one unit. The units
are handed out longest first, each to the first worker that is free, so the longest
ones do not end the run alone. The report (``index.html``, ``report.md``,
``summary.json``) is written by :mod:`bayeslat.paper.report`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import secrets
import shutil
import sys
import tempfile
import time
import traceback
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Callable

from bayeslat.errors import BayeslatError, DataError, OutputExistsError
from bayeslat.paper.executor import blas_threads, usable_cpus
from bayeslat.paper.report import write_reports

#: name -> one-line description (``bayeslat list studies``)
STUDIES: dict[str, str] = {
    "paper": "every study below, and the report folder (index.html, report.md)",
    "vortex": "paper Figs. 1-4: vortex systems, exact vs fitted indicial responses, fit quality",
    "responses": "paper Fig. 6: yaw-rate frequency response, fin build-up vs unsteady terms",
    "table1": "paper Table 1: cases I, II, III at 0, 5, 10 % noise; findings; bias drivers",
    "table2": "paper Table 2: equivalent aileron derivatives, true vs case II/III estimates",
    "table3": "paper Table 3: % change of the estimates between two input forms (5 % noise)",
    "table1_inverse": "what lag the paper's Table 1 implies: Eq. 1-3 scales fitted to cases II/III",
    "fig7": "paper Fig. 7: measured vs case II/III estimated responses",
    "posteriors": "MLE vs posterior cross-check; posterior shifts of cases I/II/III; LOO",
    "input_forms": "posteriors from two input forms overlaid per case, with overlaps",
    "tail_weight": "fin sidewash vs tail downwash on the aileron terms, study and larger tail",
    "loop": "the diagnosis loop on simulated data with an undeclared effect",
    "twin_otter": "NASA Twin Otter: f1_017 vs SIDPAC's estimates, prediction of f1_014",
    "notebooks": "execute the jupytext notebooks shipped with the package to HTML (optional extra)",
}

#: the paper run's units, longest first (the order the workers take them in): each unit
#: runs in order in one process, so the posterior chains (kept in memory) are shared by
#: the two posterior studies and the Table 1 fits by Tables 1-3 and Fig. 7; a worker
#: that runs several units shares their maneuvers and fits too
_PAPER_PLAN = (
    ("table1_inverse",),
    ("input_forms", "posteriors"),
    ("twin_otter",),
    ("loop",),
    ("table1", "table2", "fig7", "table3"),
    ("tail_weight",),
    ("vortex",),
    ("responses",),
)


def _check_name(name: str) -> None:
    if name not in STUDIES:
        raise BayeslatError(f"unknown study '{name}'; studies are {', '.join(STUDIES)} "
                            "(bayeslat list studies)")


def study_module(name: str):
    """The module ``bayeslat.paper.studies.NAME`` of one study (not ``paper``).

    Imported on demand: the studies pull in matplotlib and the sampler, which ``bayeslat
    list studies`` and a worker running other studies do not need.
    """
    _check_name(name)
    if name == "paper":
        raise BayeslatError("'paper' is every study, not one module")
    return importlib.import_module(f"bayeslat.paper.studies.{name}")


# --------------------------------------------------------------------------- folders
def check_folder(out_dir: str | Path, force: bool = False) -> Path:
    """Check that ``out_dir`` may be written as a report folder; return it as a Path.

    Raises
    ------
    OutputExistsError
        If it exists, is not empty and ``force`` is false.
    DataError
        If it is a file.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise DataError(f"{out_dir}: is a file; expected a folder to write the report into")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise OutputExistsError(f"{out_dir}: folder exists and is not empty; use --force to "
                                "replace it")
    return out_dir


def partial_folder(out_dir: str | Path) -> Path:
    """Where an interrupted paper run keeps its finished studies for ``--resume``."""
    out_dir = Path(out_dir).resolve()
    return out_dir.with_name(f".{out_dir.name}.partial")


def write_folder(out_dir: str | Path, writer: Callable[[Path], object], *,
                 force: bool = False, keep_partial: bool = False):
    """Write a folder through ``writer(tmp)`` so that it appears complete or not at all.

    ``writer`` fills a fresh temporary sibling folder; only when it returns is the folder
    renamed onto ``out_dir`` (an existing one, allowed by ``force``, is moved aside first
    and deleted afterwards). On any exception, including KeyboardInterrupt, ``out_dir`` is
    left as it was and the temporary folder is removed, unless ``keep_partial``: then it
    is the hidden :func:`partial_folder`, kept so a resumed run reuses what finished.
    Returns ``writer``'s value.
    """
    out_dir = check_folder(out_dir, force).resolve()
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    if keep_partial:
        tmp = partial_folder(out_dir)
        tmp.mkdir(exist_ok=True)
    else:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        value = writer(tmp)
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.old-{secrets.token_hex(4)}")
            out_dir.rename(old)
            tmp.rename(out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out_dir)
    except BaseException:
        if not keep_partial:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return value


# --------------------------------------------------------------------------- running
def run_study(name: str, out_dir: str | Path | None = None, *, fast: bool = False,
              force: bool = False, resume: bool = False, progress: bool = False) -> Path:
    """Run one study (or ``paper``: all of them) and write its report folder.

    Parameters
    ----------
    name : str
        A key of :data:`STUDIES`.
    out_dir : str or Path, optional
        The report folder (default ``report/NAME`` in the working directory).
    fast : bool
        CI smoke size (seconds per study; numbers are not the reproduction).
    force : bool
        Replace an existing non-empty folder.
    resume : bool
        ``paper`` only: reuse the studies an interrupted run of the same size (``fast``)
        finished (kept in :func:`partial_folder`); without it a stale partial run is
        discarded and everything runs afresh.
    progress : bool
        ``paper`` only: a tqdm bar over the studies on stderr (with its ETA) instead of
        one line per finished study.

    Returns
    -------
    Path
        The folder written.

    Raises
    ------
    OutputExistsError
        If ``out_dir`` exists, is not empty and ``force`` is false (checked before any
        work is done).
    BayeslatError
        If the study is unknown.
    """
    _check_name(name)
    out_dir = Path("report") / name if out_dir is None else Path(out_dir)
    check_folder(out_dir, force)
    if name == "paper":
        partial = partial_folder(out_dir)
        if partial.exists() and not resume:
            shutil.rmtree(partial)
        write_folder(out_dir, lambda tmp: _run_paper(tmp, fast, resume, progress),
                     force=force, keep_partial=True)
    else:
        def single(tmp: Path) -> None:
            t0 = time.perf_counter()
            result = _run_one(name, tmp, fast)
            write_reports(tmp, [result], run_info(fast, time.perf_counter() - t0),
                           prefix=False)
            _say_failures([result])

        write_folder(out_dir, single, force=force)
    return out_dir


def _run_one(name: str, folder: Path, fast: bool) -> dict:
    """One study into ``folder``; a failure is recorded, not raised (the report says so).

    BLAS runs at one thread, as in :func:`bayeslat.paper.executor.run_tasks`: the studies'
    matrices are small (a few states, tens of parameters), so extra BLAS threads only spin
    and wait, and the paper's workers, one per CPU, would each start a thread per CPU;
    one thread also gives a study the same numbers wherever it runs.
    """
    folder.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with blas_threads(1):
            result = study_module(name).run(folder, fast)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:
        result = {"name": name, "title": STUDIES[name], "status": "failed",
                  "error": f"{type(exc).__name__}: {exc}",
                  "traceback": traceback.format_exc(limit=8)}
    result.setdefault("name", name)
    result["wall_time_s"] = time.perf_counter() - t0
    result["cpu_time_s"] = time.process_time() - c0
    return result


def _finished(folder: Path, fast: bool) -> dict | None:
    """The result of a study an earlier (interrupted) run completed in ``folder``."""
    try:
        doc = json.loads((folder / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if doc.get("status") == "failed" or bool(doc.get("fast")) != bool(fast):
        return None
    return doc


def _run_group(names, root: str, fast: bool, resume: bool = False, done=None) -> list[dict]:
    """Worker: run ``names`` in order into ``root/NAME`` (module-level for spawn); each
    finished study's line goes to ``done.put`` (a queue the parent's progress bar reads)
    or, without one, to stderr."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    out = []
    for name in names:
        finished = _finished(Path(root) / name, fast) if resume else None
        if finished is not None:
            line = f"bayeslat study paper: {name} reused from the interrupted run"
            out.append(finished)
        else:
            shutil.rmtree(Path(root) / name, ignore_errors=True)
            result = _run_one(name, Path(root) / name, fast)
            line = (f"bayeslat study paper: {name} {result.get('status', 'ok')} in "
                    f"{result['wall_time_s']:.0f} s")
            out.append(result)
        if done is None:
            print(line, file=sys.stderr, flush=True)
        else:
            done.put(line)
    return out


class _Bar:
    """A tqdm bar over the studies that takes the workers' lines (``put``) as they come."""

    def __init__(self, total: int):
        from tqdm import tqdm  # only for an interactive run

        self.bar = tqdm(total=total, desc="studies", unit="study", file=sys.stderr)

    def put(self, line: str) -> None:
        self.bar.write(line, file=sys.stderr)
        self.bar.update(1)

    def drain(self, queue, futures) -> None:
        """Read ``queue`` into the bar until every future is done."""
        import queue as queues

        while not all(f.done() for f in futures) or not queue.empty():
            try:
                self.put(queue.get(timeout=0.2))
            except queues.Empty:
                continue

    def close(self) -> None:
        self.bar.close()


def _workers() -> int:
    text = os.environ.get("BAYESLAT_STUDY_WORKERS")
    if text:
        try:
            workers = max(1, int(text))
        except ValueError:
            raise BayeslatError(f"BAYESLAT_STUDY_WORKERS={text!r}: expected a whole number") from None
    else:
        workers = usable_cpus()
    return min(workers, len(_PAPER_PLAN))


def _run_paper(root: Path, fast: bool, resume: bool = False, progress: bool = False) -> None:
    t0 = time.perf_counter()
    workers = _workers()
    units = [list(u) for u in _PAPER_PLAN]
    bar = _Bar(sum(len(u) for u in units)) if progress else None
    try:
        if workers == 1:
            results = _run_group([name for u in units for name in u], str(root), fast,
                                 resume, bar)
        else:
            import concurrent.futures
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            # the pool hands the units out in submission order, each to a free worker
            with multiprocessing.Manager() as manager, \
                    concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                done = manager.Queue() if bar is not None else None
                futures = [pool.submit(_run_group, u, str(root), fast, resume, done)
                           for u in units]
                if bar is not None:
                    bar.drain(done, futures)
                results = [r for f in futures for r in f.result()]
    finally:
        if bar is not None:
            bar.close()
    order = [n for n in STUDIES if n not in ("paper", "notebooks")]
    results.sort(key=lambda r: order.index(r["name"]))
    info = run_info(fast, time.perf_counter() - t0)
    info["workers"] = workers
    write_reports(root, results, info, prefix=True)
    _say_failures(results)


def _say_failures(results: list[dict]) -> None:
    for r in results:
        if r.get("status") == "failed":
            print(f"bayeslat study: {r['name']} FAILED: {r.get('error')}", file=sys.stderr)


def run_info(fast: bool, wall: float) -> dict:
    """What a report says about its run: size, wall time, versions, machine, date."""
    versions = {"python": platform.python_version()}
    for module in ("bayeslat", "numpy", "scipy", "emcee", "arviz", "matplotlib", "corner",
                   "xarray"):
        try:
            versions[module] = version(module)
        except PackageNotFoundError:  # not installed as a distribution: say so rather than guess
            versions[module] = "unknown"
    return {"fast": bool(fast), "wall_time_s": wall, "versions": versions,
            "machine": f"{platform.system()} {platform.machine()}, "
                       f"{os.cpu_count()} CPU(s)",
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


# --------------------------------------------------------------------------- scripts
def script_main(name: str, argv=None) -> int:
    """The command line of the script ``studies/NAME.py``: ``-o DIR [--fast] [--force]``.

    Runs the study as ``bayeslat study NAME`` does, then prints its agreement statements.
    Exit status 0; 2 if the output folder is refused or an argument is bad; 1 if the study
    failed (its report says why).
    """
    _check_name(name)
    parser = argparse.ArgumentParser(prog=f"studies/{name}.py", description=STUDIES[name])
    parser.add_argument("-o", "--output", type=Path, default=Path("report") / name,
                        help=f"output folder (default report/{name})")
    parser.add_argument("--fast", action="store_true", help="CI smoke size")
    parser.add_argument("--force", action="store_true", help="replace an existing folder")
    args = parser.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        folder = run_study(name, args.output, fast=args.fast, force=args.force)
    except BayeslatError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    docs = json.loads((folder / "summary.json").read_text(encoding="utf-8"))["studies"]
    for doc in docs:
        for s in doc.get("statements", []):
            print(f"{s['result']}: {s['verdict']} -- {s['text']}")
    print(f"wrote {folder} in {sum(d.get('wall_time_s', 0) for d in docs):.1f} s",
          file=sys.stderr)
    return 1 if any(d.get("status") == "failed" for d in docs) else 0
