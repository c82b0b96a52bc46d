"""One executor for the studies' tasks (e.g. input forms x noise seeds x cases).

:func:`run_tasks` maps a function over a list of tasks and returns the results in task
order, on one of three back ends:

* serial, in this process (``processes=1``);
* a local process pool (the default): ``concurrent.futures.ProcessPoolExecutor`` with
  ``spawn`` workers, ``processes`` of them (default: the CPUs this process may use);
* a Dask distributed cluster: the scheduler at ``scheduler`` (an address such as
  ``tcp://10.0.0.5:8786``), or a ``LocalCluster`` of ``dask_workers`` single-threaded
  worker processes started for the call. Dask is an optional extra
  (``pip install 'bayeslat[dask]'``), imported only when asked for.

Reproducibility: every task carries its own seeds and nothing draws from a shared random
generator, and every back end (serial included) runs each task with BLAS at one thread
(:func:`blas_threads`; threaded BLAS sums in a different order and changes the last
digits), so a task gives the same result wherever it runs and the results are identical to a
serial run. Tasks and results travel between processes, so ``fn`` must be
a module-level function (importable by the workers) and tasks and results plain data.

The estimation studies' task (simulate one maneuver with its own noise seed, fit one
model case) is :class:`bayeslat.paper.experiments.EstimateTask`.
"""

from __future__ import annotations

import ctypes
import glob
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable

from bayeslat.errors import BayeslatError


def run_tasks(fn: Callable, tasks: Iterable, *, scheduler: str | None = None,
             dask_workers: int | None = None, processes: int | None = None,
             progress: bool = False) -> list:
    """``[fn(task) for task in tasks]``, in parallel; results in task order.

    Parameters
    ----------
    fn : callable
        A module-level function of one task.
    tasks : iterable
        The tasks; each carries everything ``fn`` needs, seeds included.
    scheduler : str, optional
        Address of a running Dask scheduler: run the tasks on its workers.
    dask_workers : int, optional
        Start a Dask ``LocalCluster`` of this many worker processes (one thread each)
        for this call.
    processes : int, optional
        Size of the local process pool (default: the usable CPUs); 1 runs the tasks
        serially in this process.
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    list
        ``fn(task)`` for every task, in the order of ``tasks``.

    Raises
    ------
    BayeslatError
        If both Dask options, or a Dask option and ``processes``, are given, a count is
        not positive, or Dask is asked for and not installed. An exception raised by a
        task propagates with a note naming the task.
    """
    tasks = list(tasks)
    if scheduler is not None and dask_workers is not None:
        raise BayeslatError("give either scheduler (an address) or dask_workers (a local "
                            "cluster), not both")
    dask = scheduler is not None or dask_workers is not None
    if dask and processes is not None:
        raise BayeslatError("processes sets the local process pool; with a Dask scheduler "
                            "or dask_workers the cluster's workers run the tasks")
    for name, value in (("dask_workers", dask_workers), ("processes", processes)):
        if value is not None and (int(value) != value or value < 1):
            raise BayeslatError(f"{name} = {value!r}: expected a positive integer")
    bar = _progress(len(tasks), progress)
    fn = _OneBlasThread(fn)
    try:
        if dask:
            return _run_dask(fn, tasks, scheduler, dask_workers, bar)
        n = processes or usable_cpus()
        if n == 1 or len(tasks) <= 1:
            return _run_serial(fn, tasks, bar)
        return _run_pool(fn, tasks, min(n, len(tasks)), bar)
    finally:
        if bar is not None:
            bar.close()


class _OneBlasThread:
    """``fn(task)`` with BLAS at one thread (a module-level class: workers import it)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def __call__(self, task):
        with blas_threads(1):
            return self.fn(task)


@contextmanager
def blas_threads(n: int):
    """Run the block with BLAS limited to ``n`` threads, restoring the count afterwards.

    Uses threadpoolctl when it is installed, else the thread controls of the OpenBLAS
    libraries bundled with numpy and scipy; with neither it changes nothing.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        controls = openblas_controls()
        previous = [(get(), set_) for get, set_ in controls]
        for _, set_ in previous:
            set_(n)
        try:
            yield
        finally:
            for count, set_ in previous:
                set_(count)
        return
    with threadpool_limits(limits=n, user_api="blas"):
        yield


def openblas_controls() -> list[tuple[Callable, Callable]]:
    """(get_num_threads, set_num_threads) of each OpenBLAS bundled with numpy or scipy."""
    import numpy

    site = Path(numpy.__file__).parent.parent
    found = []
    for lib in sorted(glob.glob(str(site / "*.libs" / "*openblas*.so*"))):
        handle = ctypes.CDLL(lib)
        for prefix in ("scipy_openblas_", "openblas_"):
            for suffix in ("64_", ""):
                get = getattr(handle, f"{prefix}get_num_threads{suffix}", None)
                set_ = getattr(handle, f"{prefix}set_num_threads{suffix}", None)
                if get is not None and set_ is not None:
                    found.append((get, set_))
                    break
            else:
                continue
            break
    return found


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _progress(total: int, wanted: bool):
    if not wanted:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="tasks", unit="task")


def _run_serial(fn, tasks, bar) -> list:
    out = []
    for i, task in enumerate(tasks):
        try:
            out.append(fn(task))
        except Exception as exc:
            exc.add_note(f"in task {i}: {task!r}")
            raise
        if bar is not None:
            bar.update()
    return out


def _run_pool(fn, tasks, n: int, bar) -> list:
    from concurrent.futures import as_completed

    context = multiprocessing.get_context("spawn")
    results: list = [None] * len(tasks)
    with ProcessPoolExecutor(max_workers=n, mp_context=context) as pool:
        futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as exc:
                for other in futures:
                    other.cancel()
                exc.add_note(f"in task {i}: {tasks[i]!r}")
                raise
            if bar is not None:
                bar.update()
    return results


def _run_dask(fn, tasks, scheduler, dask_workers, bar) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BayeslatError("running tasks on Dask needs the optional dependency "
                            "dask[distributed]: pip install 'bayeslat[dask]'") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=int(dask_workers), threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            # pure=False: equal tasks are still separate runs (no result sharing)
            futures = client.map(fn, tasks, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            results: list = [None] * len(tasks)
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    results[i] = future.result()
                except Exception as exc:
                    client.cancel(futures)
                    exc.add_note(f"in task {i}: {tasks[i]!r}")
                    raise
                if bar is not None:
                    bar.update()
            return results
    finally:
        if cluster is not None:
            cluster.close()


def executor_options() -> dict:
    """Executor options from the environment (set by ``bayeslat study``):
    ``BAYESLAT_SCHEDULER`` (Dask scheduler address), ``BAYESLAT_DASK_WORKERS`` (a local
    Dask cluster of N workers), ``BAYESLAT_PROCESSES`` (local pool size; 1 = serial)."""
    out: dict = {}
    if os.environ.get("BAYESLAT_SCHEDULER"):
        out["scheduler"] = os.environ["BAYESLAT_SCHEDULER"]
    for key, env in (("dask_workers", "BAYESLAT_DASK_WORKERS"), ("processes", "BAYESLAT_PROCESSES")):
        text = os.environ.get(env)
        if text:
            try:
                out[key] = int(text)
            except ValueError:
                raise BayeslatError(f"{env}={text!r}: expected a whole number") from None
    return out
