"""Running a sweep: its missing runs in chunks, in this process, on a pool of local worker
processes, or as tasks on a Dask cluster, each finished chunk into the store.

A chunk (:func:`compute_chunk`) is one batched engine pass over its runs, pure: its values
depend only on the definition and the run ids. Locally (default), with several chunks, a
pool of worker processes (one per available core, ``--workers N``; started by ``fork`` on
Linux) runs whole chunks, each through :func:`encircle.simulate_many` with
``parallel=False``. Processes rather than the batch's threads (:mod:`encircle.engine.batch`),
because a run's post-processing after the compiled loop (building each run's scenario, the
checks of its outputs, the metrics' numpy parts: Python and single-threaded) is an eighth
of the loop's time on the Monte Carlo sweep, and processes put every core on both. With one
worker or one chunk the chunks run in this process with ``parallel=True`` (the batch's
threads over the chunk's runs).

With a Dask scheduler address, each chunk is one task submitted with ``retries``; a worker
that dies mid-task has its task rerun elsewhere by the scheduler. Inside Dask tasks the
engine runs with ``parallel=False``: numba's default (workqueue) threading layer aborts the
process if two threads enter a parallel kernel at once, which multi-threaded workers would
do; parallelism comes from the workers instead. Use one worker process per core with one
thread each (``dask worker ADDRESS --nworkers N --nthreads 1``): the serial kernel holds the
GIL, so extra threads per worker add nothing.

Serial and parallel kernels do identical arithmetic and runs are independent, so results
are identical bit for bit whichever way they ran: in-process, local pool or Dask.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from encircle.model.limits import MAX_WORKERS
from encircle.run.progress import Progress
from encircle.studies.sweep.plan import plan_for
from encircle.studies.sweep.store import SUMMARY_EVERY, SUMMARY_SHARE, Store, SweepError, locked

if TYPE_CHECKING:  # annotations only
    import dask.distributed
    import pandas

    import encircle.studies.sweep.file  # (it imports this module)

__all__ = ["STAT_COLUMNS", "compute_chunk", "engine_runs", "run_sweep", "dask_connect",
           "dask_lost", "worker_init"]

#: integrator counts kept per run, after the metrics
STAT_COLUMNS = ("steps", "rejected", "rhs_evaluations", "limited", "diverged")


def compute_chunk(definition: dict, runs: Sequence[int], parallel: bool = False, keep_results: bool = False,
                  key: str | None = None) -> dict:
    """Simulate ``runs`` (ids) of a sweep definition in one batched engine call.

    Returns ``{"run": int64 (k,), <metric>: float64 (k,) ..., "steps": ..., "wall_time",
    "cpu_time": float64 (k,), "results": list of Result (scenario dropped) or None}``, rows
    in the order of ``runs``. Pure but for the timings: the other values depend only on the
    definition and the run ids. This is the Dask task. The metrics come from the batch's
    arrays (:mod:`encircle.run.batch_metrics`, equal to each run's :meth:`Result.metrics`);
    Results are built only if ``keep_results``. The timings are the chunk's seconds (wall
    clock, and this process's CPU: every thread's) divided evenly among its runs, since its
    runs share one batched engine pass.
    """
    from encircle.run.batch_metrics import batch_metrics

    wall0, cpu0 = time.perf_counter(), time.process_time()
    engine = engine_runs(definition, runs, parallel, key)
    out = {"run": np.array([int(r) for r in runs], dtype=np.int64)}
    out.update(batch_metrics(engine, float(definition["threshold"])))
    for s in STAT_COLUMNS:
        dtype = bool if s in ("limited", "diverged") else np.int64
        out[s] = np.array([r.info.get(s, 0) for r in engine], dtype=dtype)
    out["results"] = ([dataclasses.replace(r.result(), scenario=None) for r in engine]
                      if keep_results else None)
    k = max(len(out["run"]), 1)
    out["wall_time"] = np.full(len(out["run"]), (time.perf_counter() - wall0) / k)
    out["cpu_time"] = np.full(len(out["run"]), (time.process_time() - cpu0) / k)
    return out


def engine_runs(definition: dict, runs: Sequence[int], parallel: bool = False,
                key: str | None = None) -> list:
    """The engine's record (:class:`encircle.run.batch_metrics.EngineRun`) of each of ``runs``
    of a sweep definition, in their order: one batched engine pass per group of runs the
    engine can batch together."""
    from encircle.run.batch_metrics import simulate_runs

    plan = plan_for(definition, key)
    specs = [plan.run_spec(int(r)) for r in runs]
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(specs):
        groups.setdefault(s.group_key(), []).append(i)
    engine = [None] * len(specs)
    for idx in groups.values():
        kw = specs[idx[0]].simulate_kwargs()
        for i, r in zip(idx, simulate_runs([specs[i].scenario for i in idx], parallel=parallel,
                                           **kw)):
            engine[i] = r
    return engine


def run_sweep(sweep: encircle.studies.sweep.file.Sweep, out: str | os.PathLike, *,
              scheduler: str | None = None, client: "dask.distributed.Client | None" = None,
              workers: int | None = None, progress: bool = True, overwrite: bool = False,
              retries: int = 3, connect_timeout: float = 10.0,
              on_chunk: Callable[[int, int], None] | None = None,
              as_frame: bool = True) -> "pandas.DataFrame | dict":
    """Run (or resume) ``sweep`` into the store ``out``; returns the summary DataFrame.

    Parameters
    ----------
    sweep : Sweep
    out : path
        Store directory (created). Runs already in it are skipped.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); default: this machine.
    client : dask.distributed.Client, optional
        An existing client instead of ``scheduler`` (not closed here).
    workers : int, optional
        Local execution only: worker processes (default: one per available core). ``1``
        runs in this process with the parallel batch (threads over a chunk's runs).
    progress : bool
        Show a progress bar on stderr (only when stderr is a terminal).
    overwrite : bool
        Discard what the store holds (also a store of another definition) first.
    retries : int
        Dask retries of a failed chunk task.
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    on_chunk : callable, optional
        ``on_chunk(n_done, n_total)`` after each chunk is stored (for tests and hooks).
    as_frame : bool
        Return the summary as a pandas DataFrame (default), or as a dict of numpy columns
        in the same order: then this process never imports pandas (the command line's
        choice; 0.2-0.3 s of CPU that the workers would otherwise lose to it).
    """
    out = Path(out)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise SweepError(f"workers = {workers!r} is out of range: must be an integer >= 1 and "
                         f"<= {MAX_WORKERS}")
    with locked(out):
        store = Store(out, sweep)
        store.open(overwrite)
        done = store.done_runs()
        todo = [r for r in range(sweep.n_runs) if r not in done]
        chunks = [todo[i:i + sweep.chunk_size] for i in range(0, len(todo), sweep.chunk_size)]
        n_done = len(done)
        # the summary of the runs done so far, rewritten as chunks finish: at most every
        # SUMMARY_EVERY s, and taking at most SUMMARY_SHARE of the time; the first chunk's
        # at once
        last = {"at": -math.inf, "cost": 0.0}

        def stored(res, bar):
            nonlocal n_done
            store.write_chunk(res)
            n_done += len(res["run"])
            bar.advance(len(res["run"]))
            now = time.monotonic()
            wait = max(SUMMARY_EVERY, last["cost"] / SUMMARY_SHARE)
            if n_done < sweep.n_runs and now - last["at"] >= wait:
                store.summary(partial=True)
                last["at"], last["cost"] = time.monotonic(), time.monotonic() - now
            if on_chunk is not None:
                on_chunk(n_done, sweep.n_runs)

        if chunks and (scheduler is not None or client is not None):
            _run_dask(sweep, chunks, stored, scheduler, client, retries, progress, n_done,
                      connect_timeout)
        elif chunks:
            _run_local(sweep, chunks, stored, workers, progress, n_done)
        table = store.summary()
    if not as_frame:
        return table
    import pandas as pd

    return pd.DataFrame(table)


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def worker_init() -> None:
    """Local worker processes: die with the parent (a killed sweep leaves no orphans) and
    leave Ctrl-C to the parent.

    Also, as one core's worth of work each: the objects inherited from the parent are
    frozen out of the garbage collector (``gc.freeze``: its collections then walk only the
    worker's own objects, and leave the shared pages unwritten), an OpenBLAS loaded from
    now on (scipy's, which numba loads with its kernels) starts no thread of its own, whose
    start-up spin would take the other worker's core, and malloc keeps freed memory."""
    import gc
    import signal

    gc.freeze()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(Exception):
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
            # glibc's malloc: keep the freed memory of a chunk's arrays (tens of MB) for the
            # next chunk, instead of handing it back to the kernel and faulting it in again
            # (half the sweep's system time)
            m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's <malloc.h>
            libc.mallopt(m_mmap_threshold, 1 << 28)  # 256 MB
            libc.mallopt(m_trim_threshold, 1 << 30)  # 1 GB


def _load_numba_registries() -> None:
    """Load numba's registries (its typing and lowering tables, and the modules they import:
    scipy.linalg for LAPACK among them) in this process, as its first compiled call would.
    Called before the local workers are forked, so that they inherit them, rather than each
    loading them at its first chunk (0.3-0.5 s of CPU a worker here, done once instead of
    once per worker; nothing is compiled or run)."""
    import importlib

    # (by name: a module that imports numba in the usual spelling is a numeric source of the
    # kernels' cache fingerprint, encircle.numerics.cache, and editing it would recompile
    # every kernel)
    registry = importlib.import_module("numba.core.registry")
    registry.cpu_target.target_context.refresh()  # the typing context's too


def _run_local(sweep, chunks, stored, workers, progress, n_done):
    """Chunks on this machine. Several chunks and cores: a pool of worker processes, each
    running whole chunks with the serial kernel, so the per-run post-processing (outputs,
    lambda_2, metrics: Python and numpy) runs on every core too. One worker (or one
    chunk): this process, with the parallel kernel."""
    nw = workers if workers is not None else _available_cores()
    nw = min(nw, len(chunks))
    args = (sweep.definition,)
    if nw <= 1:
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for ids in chunks:
                stored(compute_chunk(*args, ids, True, sweep.save_results, sweep.hash), bar)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # fork: the workers inherit the loaded modules and the built plan (no re-import); they
    # run only the serial kernel, so numba's threading layer is never used in a child.
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    if ctx.get_start_method() == "fork":
        _load_numba_registries()
    pool = ProcessPoolExecutor(max_workers=nw, mp_context=ctx, initializer=worker_init)
    try:
        # submit (and so fork) before the progress bar starts its refresh thread
        futs = [pool.submit(compute_chunk, *args, ids, False, sweep.save_results, sweep.hash)
                for ids in chunks]
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for fut in as_completed(futs):
                stored(fut.result(), bar)
    except BrokenProcessPool:
        raise SweepError("a local worker process died (out of memory?); finished chunks are "
                         "kept: rerun the same command to resume") from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def dask_connect(scheduler: str, timeout: float, error: type) -> "dask.distributed.Client":
    """A ``dask.distributed.Client`` of ``scheduler``, or ``error`` (one line) within about
    ``timeout`` s: a closed port, a garbled address, a server that is not a Dask scheduler
    (its reply read as a frame length: a MemoryError) or one that never answers (the
    handshake has no timeout of its own, so the connection is made in a thread)."""
    import threading

    from dask.distributed import Client

    box: dict = {}

    def connect():
        try:
            box["client"] = Client(scheduler, timeout=f"{float(timeout)}s")
        except Exception as e:  # noqa: BLE001 - MemoryError too: reported below
            box["error"] = e

    th = threading.Thread(target=connect, name="encircle-dask-connect", daemon=True)
    th.start()
    th.join(float(timeout) + 5.0)
    head = f"cannot connect to the Dask scheduler at {scheduler}"
    if th.is_alive():
        raise error(f"{head}: no answer in {float(timeout) + 5:g} s (is a Dask scheduler there?)")
    e = box.get("error")
    if isinstance(e, MemoryError):
        raise error(f"{head}: the server there does not speak Dask's protocol")
    if e is not None:
        raise error(f"{head}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
    # a lost scheduler is reported as one error (dask_lost); distributed's client would log
    # a traceback per lost connection first
    import logging

    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    return box["client"]


def dask_lost() -> tuple[type, ...]:
    """The errors of a Dask computation whose scheduler went away mid-run."""
    from distributed.client import FutureCancelledError

    return (FutureCancelledError, OSError)  # OSError: distributed's CommClosedError too


def _finished(futures, scheduler):
    """``(future, result)`` as each chunk finishes; a lost scheduler is a SweepError (only
    here: the store's own errors, raised while the caller stores a result, stay its own)."""
    from dask.distributed import as_completed

    try:
        for fut in as_completed(futures):
            yield fut, fut.result()
    except dask_lost() as e:
        where = f" at {scheduler}" if scheduler else ""
        raise SweepError(f"lost the Dask scheduler{where} ({type(e).__name__}): the finished "
                         "chunks are kept, rerun the same command to resume") from None


def _run_dask(sweep, chunks, stored, scheduler, client, retries, progress, n_done, timeout):
    try:
        import dask.distributed  # noqa: F401
    except ImportError:  # pragma: no cover - a declared dependency
        raise SweepError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    own = client is None
    if own:
        client = dask_connect(scheduler, timeout, SweepError)
    try:
        defn = sweep.definition
        futures = [client.submit(compute_chunk, defn, ids, False, sweep.save_results, sweep.hash,
                                 key=f"encircle-{sweep.hash[:10]}-{ids[0]}-{ids[-1]}",
                                 retries=retries, pure=False)
                   for ids in chunks]
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for fut, res in _finished(futures, scheduler):
                stored(res, bar)
                fut.release()
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
