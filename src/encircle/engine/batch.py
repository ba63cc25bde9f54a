"""Batches of runs, in parallel over runs.

Each compiled loop runs a list of runs of the batch, releasing the GIL (``nogil``); a pool
of threads, one per core, hands the runs out in small chunks, first come first served, since
runs differ in cost. ``parallel=False`` runs the whole list in the calling thread (no thread
at all, as the sweep's worker processes need). Runs are independent, so a batch equals its
runs done one at a time, bit for bit, either way. Threads rather than numba's ``prange``:
the same machine code serves both cases, so each law is compiled once.

Batched arguments: ``y0 (R, n, NSTATE)``; ``kind`` selects the dense or the large-swarm
path (:mod:`.swarm`); ``model = (par (R, NPAR), lp (R, P), offsets
(R, n, 2), ttab (Kt, K, 6), tidx (R,), noise (Kn, K', n, 3), nidx (R,), env)`` — target tables
and noise tables are shared, each run picks its own by index; ``env`` holds the real
conditions' tables and state (:func:`.conditions.env_of`); ``out = (out_y (R, T, n,
NSTATE), out_u (R, T, n, 2), out_lam (R, T), events (R, MAX_EVENTS, 3), n_events (R,),
stats (R, NSTAT))``.
"""

from __future__ import annotations

import concurrent.futures as cf
import os

import numpy as np
from numba import njit

from encircle.engine.conditions import env_of
from encircle.engine.dopri import run_dopri
from encircle.engine.rk4 import run_rk4
from encircle.engine.swarm import kind_marker
from encircle.numerics.kernels import PAIRS

__all__ = ["batch_rk4", "batch_dopri", "run_method", "threads"]


@njit(cache=True, error_model="numpy", nogil=True)
def _rk4_runs(runs, y0, model, law, kind, dt, t_end, t_sample, out):
    par, lp, off, ttab, tidx, noise, nidx, env = model
    oy, ou, ol, ev, nev, st = out
    for r in runs:
        m = (par[r], lp[r], off[r], ttab[tidx[r]], noise[nidx[r]], env_of(env, r))
        nev[r] = run_rk4(y0[r], m, law, kind, dt, t_end, t_sample, (oy[r], ou[r], ol[r], ev[r], st[r]))


@njit(cache=True, error_model="numpy", nogil=True)
def _dopri_runs(runs, y0, model, law, kind, opts, t_end, t_sample, out):
    par, lp, off, ttab, tidx, noise, nidx, env = model
    oy, ou, ol, ev, nev, st = out
    for r in runs:
        m = (par[r], lp[r], off[r], ttab[tidx[r]], noise[nidx[r]], env_of(env, r))
        nev[r] = run_dopri(y0[r], m, law, kind, opts, t_end, t_sample,
                           (oy[r], ou[r], ol[r], ev[r], st[r]))


def threads() -> int:
    """Worker threads for a parallel batch: ``$ENCIRCLE_THREADS``, else the usable cores."""
    env = os.environ.get("ENCIRCLE_THREADS")
    if env:
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _spread(kernel, parallel, R, *args, done=None):
    runs = np.arange(R, dtype=np.int64)
    k = threads() if parallel else 1

    def task(c):
        kernel(c, *args)
        if done is not None:
            done(c)

    if k == 1 or R == 1:
        task(runs)
        return
    # small chunks, handed out in order as threads free up (runs differ in cost)
    size = max(1, R // (8 * k))
    chunks = [runs[i:i + size] for i in range(0, R, size)]
    with cf.ThreadPoolExecutor(max_workers=min(k, len(chunks))) as pool:
        for f in [pool.submit(task, c) for c in chunks]:
            f.result()


def batch_rk4(parallel, y0, model, law, kind, dt, t_end, t_sample, out, done=None):
    """Fixed-step RK4 over a batch (:func:`.rk4.run_rk4` for each run); ``done(runs)``, if
    given, is called in the thread that computed them as soon as a chunk of runs is
    finished (the caller's post-processing then overlaps the other runs' computing)."""
    _spread(_rk4_runs, parallel, y0.shape[0], y0, model, law, kind, dt, t_end, t_sample, out,
            done=done)


def batch_dopri(parallel, y0, model, law, kind, opts, t_end, t_sample, out, done=None):
    """The adaptive 5(4) method over a batch (:func:`.dopri.run_dopri` for each run);
    ``done`` as in :func:`batch_rk4`."""
    _spread(_dopri_runs, parallel, y0.shape[0], y0, model, law, kind, opts, t_end, t_sample,
            out, done=done)


def run_method(method, parallel, y0, model, law, t_end, ts, out, kind=None, done=None):
    """Run a batch with the compiled loop of ``method`` (an
    :mod:`encircle.model.integrator` class): its settings become the loop's arguments."""
    kind = kind_marker(y0.shape[1]) if kind is None else kind
    if method.name == "rk4":
        batch_rk4(parallel, y0, model, law, kind, method.dt, t_end, ts, out, done)
    elif method.name == "adaptive":
        opts = (method.rtol, method.atol_vector(), method.h0, method.h_min, method.h_max,
                method.max_steps, method.observer_dt, PAIRS[method.pair],
                method.sliding_band, 1.0 if method.exact_tail == "exact" else 0.0)
        batch_dopri(parallel, y0, model, law, kind, opts, t_end, ts, out, done)
    else:
        raise ValueError(f"integrator.method = {method.name!r} has no compiled loop")
