"""Run the study scripts of ``studies/`` and write their reports (``bayeslat study``).

Each study is one script in the ``studies/`` folder of the source checkout (next to this
package in an editable install) with a ``run(out_dir, fast) -> dict`` function that
writes its tables (CSV), figures (PNG), ``result.json`` and ``report.md`` into
``out_dir`` and returns what it wrote. :func:`run_study` runs one study, or every study
for ``paper``, into a temporary sibling folder and renames it into place only when the
run is complete, so an interrupted run never leaves a half report and never damages the
folder it was about to replace.

``paper`` runs the studies in up to two worker processes (this machine's two cores;
``BAYESLAT_STUDY_WORKERS`` overrides), sharing simulated maneuvers and fits through a
disk cache that lives only as long as the run, and writes ``index.html`` (self-contained,
hand-written HTML: every table beside the seed's numbers, every figure, the agreement
statement for each seed result, settings, seeds, versions and wall times) and
``report.md``.
"""

from __future__ import annotations

import html
import importlib.util
import json
import math
import os
import platform
import secrets
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Callable

from bayeslat.errors import BayeslatError, DataError, OutputExistsError

#: name -> one-line description (``bayeslat list studies``)
STUDIES: dict[str, str] = {
    "paper": "every study below, and the report folder (index.html, report.md)",
    "vortex": "seed Figs. 1-4: vortex systems, exact vs fitted indicial responses, fit quality",
    "responses": "seed Fig. 6: yaw-rate frequency response, fin build-up vs unsteady terms",
    "table1": "seed Table 1: cases I, II, III at 0, 5, 10 % noise; findings; bias drivers",
    "table2": "seed Table 2: equivalent aileron derivatives, true vs case II/III estimates",
    "table3": "seed Table 3: % change of the estimates between two input forms (5 % noise)",
    "fig7": "seed Fig. 7: measured vs case II/III estimated responses",
    "posteriors": "MLE vs posterior cross-check; posterior shifts of cases I/II/III; LOO",
    "input_forms": "posteriors from two input forms overlaid per case, with overlaps",
    "tail_weight": "fin sidewash vs tail downwash on the aileron terms, study and larger tail",
    "loop": "the diagnosis loop on simulated data with an undeclared effect",
    "twin_otter": "NASA Twin Otter: f1_017 vs SIDPAC's estimates, prediction of f1_014",
    "notebooks": "execute the jupytext notebooks of studies/notebooks to HTML (optional extra)",
}

#: study -> script file in studies/
_SCRIPTS = {name: f"{name}.py" for name in STUDIES if name not in ("paper", "notebooks")}
_SCRIPTS["notebooks"] = "run_notebooks.py"

#: the paper run: one list per worker; each list runs in order in one process, so the
#: posterior chains (kept in memory) are shared by the two posterior studies
_PAPER_PLAN = (
    ("input_forms", "posteriors", "vortex", "responses", "tail_weight"),
    ("table1", "table2", "fig7", "table3", "twin_otter", "loop"),
)

#: the seed results every paper report states agreement for, in this order
SEED_RESULTS = ("Fig. 1", "Fig. 2", "Fig. 3", "Fig. 4", "Fig. 6", "Table 1", "Table 2",
                "Table 3", "Fig. 7", "Closing study (tail weight)")



# --------------------------------------------------------------------------- locating
def studies_dir(root: str | Path | None = None) -> Path:
    """The ``studies/`` folder of the source checkout (next to the package).

    Raises
    ------
    BayeslatError
        If it is not there (e.g. a non-editable install, which ships the package only).
    """
    folder = Path(root) if root is not None else Path(__file__).resolve().parents[2] / "studies"
    if not (folder / "_studykit.py").is_file():
        raise BayeslatError(
            f"{folder}: no studies folder (expected studies/_studykit.py next to the bayeslat "
            "package); the studies ship with the source checkout: clone it and install with "
            "'python -m pip install -e .'")
    return folder


def load_study(name: str, root: str | Path | None = None):
    """Import the study script ``name`` from :func:`studies_dir` and return the module."""
    if name not in _SCRIPTS:
        raise BayeslatError(f"unknown study '{name}'; studies are {', '.join(STUDIES)} "
                            "(bayeslat list studies)")
    folder = studies_dir(root)
    path = folder / _SCRIPTS[name]
    if not path.is_file():
        raise BayeslatError(f"{path}: study script missing from the studies folder")
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))     # the scripts import their shared _studykit
    spec = importlib.util.spec_from_file_location(f"bayeslat_study_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not callable(getattr(module, "run", None)):
        raise BayeslatError(f"{path}: defines no run(out_dir, fast) function")
    return module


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
              force: bool = False, resume: bool = False) -> Path:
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
        If the study is unknown or the studies folder is missing.
    """
    if name not in STUDIES:
        raise BayeslatError(f"unknown study '{name}'; studies are {', '.join(STUDIES)} "
                            "(bayeslat list studies)")
    studies_dir()
    out_dir = Path("report") / name if out_dir is None else Path(out_dir)
    check_folder(out_dir, force)
    if name == "paper":
        partial = partial_folder(out_dir)
        if partial.exists() and not resume:
            shutil.rmtree(partial)
        write_folder(out_dir, lambda tmp: _run_paper(tmp, fast, resume), force=force,
                     keep_partial=True)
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
    """One study into ``folder``; a failure is recorded, not raised (the report says so)."""
    folder.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        result = load_study(name).run(folder, fast)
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


def _run_group(names, root: str, fast: bool, resume: bool = False) -> list[dict]:
    """Worker: run ``names`` in order into ``root/NAME`` (module-level for spawn)."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    out = []
    for name in names:
        done = _finished(Path(root) / name, fast) if resume else None
        if done is not None:
            print(f"bayeslat study paper: {name} reused from the interrupted run",
                  file=sys.stderr, flush=True)
            out.append(done)
            continue
        shutil.rmtree(Path(root) / name, ignore_errors=True)
        result = _run_one(name, Path(root) / name, fast)
        print(f"bayeslat study paper: {name} {result.get('status', 'ok')} in "
              f"{result['wall_time_s']:.0f} s", file=sys.stderr, flush=True)
        out.append(result)
    return out


def _workers() -> int:
    text = os.environ.get("BAYESLAT_STUDY_WORKERS")
    if text:
        try:
            return max(1, int(text))
        except ValueError:
            raise BayeslatError(f"BAYESLAT_STUDY_WORKERS={text!r}: expected a whole number") from None
    return max(1, min(len(_PAPER_PLAN), os.cpu_count() or 1))


def _run_paper(root: Path, fast: bool, resume: bool = False) -> None:
    t0 = time.perf_counter()
    workers = _workers()
    groups = [list(g) for g in _PAPER_PLAN]
    if workers < len(groups):
        groups = [[name for g in groups for name in g]]
    if len(groups) == 1:
        results = _run_group(groups[0], str(root), fast, resume)
    else:
        import concurrent.futures
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(len(groups), mp_context=ctx) as pool:
            futures = [pool.submit(_run_group, g, str(root), fast, resume) for g in groups]
            results = [r for f in futures for r in f.result()]
    order = [n for n in STUDIES if n not in ("paper", "notebooks")]
    results.sort(key=lambda r: order.index(r["name"]))
    info = run_info(fast, time.perf_counter() - t0)
    info["workers"] = len(groups)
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
            from importlib.metadata import version

            versions[module] = version(module)
        except Exception:  # not installed as a distribution: say so rather than guess
            versions[module] = "unknown"
    return {"fast": bool(fast), "wall_time_s": wall, "versions": versions,
            "machine": f"{platform.system()} {platform.machine()}, "
                       f"{os.cpu_count()} CPU(s)",
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


# --------------------------------------------------------------------------- reports
def write_reports(root: Path, results: list[dict], info: dict, *, prefix: bool) -> None:
    """index.html, report.md and summary.json for ``results`` (paths under NAME/ if prefix)."""
    summary = {"run": info, "studies": results,
               "agreement": agreement_table(results)}
    (root / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2,
                                                  allow_nan=True) + "\n", encoding="utf-8")
    (root / "index.html").write_text(render_html(results, info, prefix=prefix),
                                     encoding="utf-8")
    (root / "report.md").write_text(render_markdown(results, info, prefix=prefix),
                                    encoding="utf-8")


def agreement_table(results: list[dict]) -> list[dict]:
    """One row per seed result: verdict and reason, gathered from the studies' statements."""
    rows = []
    for seed_result in SEED_RESULTS:
        found = [(r["name"], s) for r in results for s in r.get("statements", [])
                 if s.get("result") == seed_result]
        if not found:
            continue
        for study, s in found:
            rows.append({"result": seed_result, "verdict": s.get("verdict", ""),
                         "text": s.get("text", ""), "study": study})
    return rows


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):       # numpy scalars
        return obj.item()
    return obj


def format_cell(value, fmt: str | None = None) -> str:
    """A table cell as text: numbers with ``fmt`` (default: 4 decimals below 10, 4
    significant digits above, scientific notation outside 1e-3..1e5); None, NaN: a dash."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        x = float(value)
        if not math.isfinite(x):
            return "—"
        if fmt:
            return format(x, fmt)
        if isinstance(value, int):
            return str(value)
        if x == 0:
            return "0"
        if abs(x) < 1e-3 or abs(x) >= 1e5:
            return f"{x:.3e}"
        return f"{x:.4f}" if abs(x) < 10 else f"{x:.4g}"
    return str(value)


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;
max-width:1200px;padding:1em 2em;color:#222;line-height:1.45}
h1{font-size:1.7em}h2{border-bottom:2px solid #ccd;padding-bottom:.2em;margin-top:2em}
h3{font-size:1.05em;margin-bottom:.3em}
table{border-collapse:collapse;margin:.4em 0 1em 0;font-size:.85em}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right;vertical-align:top}
th{background:#eef}td.text,th.text{text-align:left}
th.seed,td.seed{background:#fff4dd}
.verdict{font-weight:bold;white-space:nowrap}.agrees{color:#176b2c}.partly{color:#9a6700}
.differs{color:#b3261e}.na{color:#666}
.banner{background:#fff0f0;border:1px solid #e99;padding:.6em 1em;margin:1em 0}
figure{margin:.5em 0 1.5em 0}figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#444}
.findings li{margin:.15em 0}.ok{color:#176b2c}.no{color:#b3261e}
.meta{font-size:.85em;color:#444}code{background:#f4f4f8;padding:0 .2em}
nav a{margin-right:.8em}
"""


def _verdict_class(verdict: str) -> str:
    v = (verdict or "").lower()
    for key in ("agrees", "partly", "differs"):
        if v.startswith(key):
            return key
    return "na"


def _html_table(table: dict, base: str) -> str:
    e = html.escape
    cols = table["columns"]
    fmts = table.get("formats", {})
    seed_cols = {c for c in cols if str(c).lower().startswith("seed")}
    text_cols = set(table.get("text_columns", []))
    out = [f"<h3>{e(table.get('title', table['key']))}</h3>"]
    if table.get("note"):
        out.append(f"<p class='meta'>{e(table['note'])}</p>")
    out.append("<table><thead><tr>")
    for c in cols:
        cls = " ".join(x for x in ("seed" if c in seed_cols else "",
                                   "text" if c in text_cols else "") if x)
        out.append(f"<th class='{cls}'>{e(str(c))}</th>")
    out.append("</tr></thead><tbody>")
    for row in table["rows"]:
        out.append("<tr>")
        for c, v in zip(cols, row):
            cls = " ".join(x for x in ("seed" if c in seed_cols else "",
                                       "text" if (c in text_cols or isinstance(v, str)) else "")
                           if x)
            out.append(f"<td class='{cls}'>{e(format_cell(v, fmts.get(c)))}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    if table.get("csv"):
        out.append(f"<p class='meta'>data: <a href='{e(base + table['csv'])}'>"
                   f"{e(table['csv'])}</a></p>")
    return "".join(out)


def render_html(results: list[dict], info: dict, *, prefix: bool = True) -> str:
    """The self-contained report page (relative links to each study's files)."""
    e = html.escape
    title = "bayeslat: reproducing Singh & Raisinghani (lateral unsteady aerodynamics)"
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>{e(title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{e(title)}</h1>"]
    if info.get("fast"):
        parts.append("<div class='banner'><b>Fast (CI smoke) run.</b> Short records and "
                     "chains: the numbers below check that every study runs; they are not "
                     "the reproduction. Run <code>bayeslat study paper</code> for it.</div>")
    failed = [r["name"] for r in results if r.get("status") == "failed"]
    if failed:
        parts.append(f"<div class='banner'><b>Failed studies:</b> {e(', '.join(failed))} "
                     "(see their sections).</div>")
    total = info.get("wall_time_s", float("nan"))
    parts.append(f"<p class='meta'>Wall time {total:.0f} s in total "
                 f"({info.get('workers', 1)} worker process(es)) on {e(info.get('machine', ''))}; "
                 f"{e(info.get('date', ''))}.</p>")
    parts.append("<nav>" + "".join(f"<a href='#{e(r['name'])}'>{e(r['name'])}</a>"
                                   for r in results) + "</nav>")
    rows = agreement_table(results)
    if rows:
        parts.append("<h2 id='agreement'>Agreement with the seed, result by result</h2>"
                     "<table><thead><tr><th class='text'>seed result</th><th class='text'>"
                     "verdict</th><th class='text'>where and why</th><th class='text'>study"
                     "</th></tr></thead><tbody>")
        for row in rows:
            parts.append(
                f"<tr><td class='text'>{e(row['result'])}</td><td class='text verdict "
                f"{_verdict_class(row['verdict'])}'>{e(row['verdict'])}</td><td class='text'>"
                f"{e(row['text'])}</td><td class='text'><a href='#{e(row['study'])}'>"
                f"{e(row['study'])}</a></td></tr>")
        parts.append("</tbody></table>")
    parts.append("<h2 id='timings'>Run</h2><table><thead><tr><th class='text'>study</th>"
                 "<th>status</th><th>wall time (s)</th><th>CPU time (s)</th>"
                 "<th class='text'>seeds</th></tr></thead><tbody>")
    for r in results:
        seeds = ", ".join(f"{k} = {v}" for k, v in r.get("seeds", {}).items())
        parts.append(f"<tr><td class='text'><a href='#{e(r['name'])}'>{e(r['name'])}</a></td>"
                     f"<td class='text'>{e(r.get('status', 'ok'))}</td>"
                     f"<td>{r.get('wall_time_s', float('nan')):.1f}</td>"
                     f"<td>{r.get('cpu_time_s', float('nan')):.1f}</td>"
                     f"<td class='text'>{e(seeds)}</td></tr>")
    cpu = sum(r.get("cpu_time_s", 0.0) for r in results)
    parts.append(f"<tr><td class='text'><b>total</b></td><td></td><td><b>{total:.1f}</b></td>"
                 f"<td>{cpu:.1f}</td><td></td></tr></tbody></table>"
                 "<p class='meta'>Wall time per study includes waiting for inputs another "
                 "study is computing (shared maneuvers and fits) and for the processor when "
                 "the machine is busy; CPU time is what the study's own process used.</p>")
    versions = ", ".join(f"{k} {v}" for k, v in info.get("versions", {}).items())
    parts.append(f"<p class='meta'>Versions: {e(versions)}.</p>")
    for r in results:
        parts.append(_html_study(r, f"{r['name']}/" if prefix else ""))
    parts.append("</body></html>\n")
    return "".join(parts)


def _html_study(r: dict, base: str) -> str:
    e = html.escape
    out = [f"<h2 id='{e(r['name'])}'>{e(r['name'])}: {e(r.get('title', ''))}</h2>"]
    status = r.get("status", "ok")
    if status != "ok":
        out.append(f"<div class='banner'><b>{e(status)}</b>: {e(r.get('error', r.get('reason', '')))}"
                   "</div>")
        if r.get("traceback"):
            out.append(f"<pre class='meta'>{e(r['traceback'])}</pre>")
    for paragraph in r.get("text", []):
        out.append(f"<p>{e(paragraph)}</p>")
    if r.get("statements"):
        out.append("<h3>Agreement with the seed</h3><ul class='findings'>")
        for s in r["statements"]:
            out.append(f"<li><b>{e(s['result'])}</b>: <span class='verdict "
                       f"{_verdict_class(s['verdict'])}'>{e(s['verdict'])}</span> — "
                       f"{e(s['text'])}</li>")
        out.append("</ul>")
    if r.get("findings"):
        out.append("<h3>Findings checked</h3><ul class='findings'>")
        for f in r["findings"]:
            mark = "<span class='ok'>holds</span>" if f.get("holds") else \
                "<span class='no'>does not hold</span>"
            label = f"{f['result']}: " if f.get("result") else ""
            out.append(f"<li>{e(label + f['finding'])}: {mark}. {e(str(f.get('detail', '')))}</li>")
        out.append("</ul>")
    for table in r.get("tables", []):
        out.append(_html_table(table, base))
    if r.get("links"):
        out.append("<ul>" + "".join(f"<li><a href='{e(base + link['path'])}'>"
                                    f"{e(link.get('caption', link['path']))}</a></li>"
                                    for link in r["links"]) + "</ul>")
    for fig in r.get("figures", []):
        out.append(f"<figure><img src='{e(base + fig['path'])}' alt='{e(fig['key'])}'>"
                   f"<figcaption>{e(fig.get('caption', ''))}</figcaption></figure>")
    meta = []
    if r.get("settings"):
        meta.append("settings: " + "; ".join(f"{k} = {v}" for k, v in r["settings"].items()))
    if r.get("seeds"):
        meta.append("seeds: " + ", ".join(f"{k} = {v}" for k, v in r["seeds"].items()))
    if r.get("timings"):
        meta.append("timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in r["timings"].items()))
    meta.append(f"wall time {r.get('wall_time_s', float('nan')):.1f} s")
    out.append("".join(f"<p class='meta'>{e(m)}</p>" for m in meta))
    return "".join(out)


def _md_table(table: dict) -> str:
    cols = table["columns"]
    fmts = table.get("formats", {})
    lines = [f"**{table.get('title', table['key'])}**", ""]
    if table.get("note"):
        lines += [f"_{table['note']}_", ""]
    lines.append("| " + " | ".join(str(c) for c in cols) + " |")
    lines.append("|" + "|".join("---" for _ in cols) + "|")
    for row in table["rows"]:
        lines.append("| " + " | ".join(format_cell(v, fmts.get(c)).replace("|", "/")
                                       for c, v in zip(cols, row)) + " |")
    return "\n".join(lines) + "\n"


def render_markdown(results: list[dict], info: dict, *, prefix: bool = True) -> str:
    """The same report as Markdown (report.md)."""
    lines = ["# bayeslat: reproducing Singh & Raisinghani", ""]
    if info.get("fast"):
        lines += ["> Fast (CI smoke) run: the numbers check that every study runs; they are "
                  "not the reproduction.", ""]
    lines += [f"Wall time {info.get('wall_time_s', float('nan')):.0f} s in total on "
              f"{info.get('machine', '')}; {info.get('date', '')}.", ""]
    rows = agreement_table(results)
    if rows:
        lines += ["## Agreement with the seed", "", "| seed result | verdict | where and why | study |",
                  "|---|---|---|---|"]
        lines += [f"| {r['result']} | {r['verdict']} | {r['text'].replace('|', '/')} | "
                  f"{r['study']} |" for r in rows]
        lines.append("")
    lines += ["## Run", "", "| study | status | wall time (s) | CPU time (s) |", "|---|---|---|---|"]
    lines += [f"| {r['name']} | {r.get('status', 'ok')} | {r.get('wall_time_s', float('nan')):.1f} "
              f"| {r.get('cpu_time_s', float('nan')):.1f} |" for r in results]
    lines += ["", "Versions: " + ", ".join(f"{k} {v}" for k, v in info.get("versions", {}).items()),
              ""]
    for r in results:
        base = f"{r['name']}/" if prefix else ""
        lines += [f"## {r['name']}: {r.get('title', '')}", ""]
        if r.get("status", "ok") != "ok":
            lines += [f"**{r.get('status')}**: {r.get('error', r.get('reason', ''))}", ""]
        lines += [p + "\n" for p in r.get("text", [])]
        for s in r.get("statements", []):
            lines.append(f"- **{s['result']}: {s['verdict']}** — {s['text']}")
        if r.get("statements"):
            lines.append("")
        for f in r.get("findings", []):
            label = f"{f['result']}: " if f.get("result") else ""
            lines.append(f"- {label}{f['finding']}: {'holds' if f.get('holds') else 'does not hold'}"
                         f". {f.get('detail', '')}")
        if r.get("findings"):
            lines.append("")
        for table in r.get("tables", []):
            lines.append(_md_table(table))
        for link in r.get("links", []):
            lines += [f"- [{link.get('caption', link['path'])}]({base}{link['path']})"]
        for fig in r.get("figures", []):
            lines += [f"![{fig['key']}]({base}{fig['path']})", "", f"_{fig.get('caption', '')}_", ""]
        if r.get("seeds"):
            lines += ["Seeds: " + ", ".join(f"{k} = {v}" for k, v in r["seeds"].items()), ""]
        lines += [f"Wall time {r.get('wall_time_s', float('nan')):.1f} s.", ""]
    return "\n".join(lines)
