"""Evaluating a trial: its runs simulated (in this process, on a local pool or on Dask), then
the statistics of every metric over them and the constraints' violations.

Execution
---------
A trial's runs are simulated in batches as a sweep's chunks
(:func:`encircle.studies.sweep.executor.compute_chunk`): one engine pass per batch, its
metrics computed from the engine's arrays over the whole batch
(:mod:`encircle.run.batch_metrics`, no Result objects). Locally the batch runs in this
process, the engine's threads spreading its runs over the cores (``workers=k >= 2``: a pool
of k forked processes instead, each with the serial kernel). With a Dask scheduler address,
the batch is submitted as tasks with retries, as sweeps are.

Early stopping
--------------
Most trials of a constrained search are hopeless, and many show it at their first start:
with ``prune = true`` (default) a trial's runs go in stages (2, 8, 32, ... runs in all, x4,
then every run; start 0 at every grid point first) and the trial stops as soon as the runs
done prove a constraint violated for any superset of them: a ``max`` above a ``<=`` bound
or a ``min`` below a ``>=`` bound (a max only grows as runs are added), or a run that never
converged. Such a trial is infeasible whatever the other runs give; it is told to the
optimiser as a complete, infeasible trial (``Trial.set_constraint``, as every trial) whose
statistics and violations are those of the runs done (lower bounds of the full ones; the
count of never-converged runs is scaled to all the runs, its share times ``n``), and
``trials.csv`` marks it (``pruned``, ``runs``). Feasible trials, and so the Pareto table
and ``best/``, always have every run. Stopping early changes what the optimiser sees of
infeasible trials, so a study with pruning differs from one without after its first
stopped trial (``prune = false`` evaluates every run of every trial; the same seed gives
the same study either way). The reference points are always evaluated in full.

Never-converged runs
--------------------
``convergence_time`` and ``speed_est_time`` are NaN for a run that never gets there; in the
statistics such a run counts as +inf (a trial whose every run converged has finite ones).
A trial using one of them in an objective or a constraint gets one more constraint, "every
run converged", and the optimiser sees the metric either censored at the horizon
(``t_end``; an objective's default), so that a trial where fewer runs fail is still
preferred to one where more do, or graded by the windowed error still left at the horizon
(a constraint's default), so that a trial whose runs come closer to forming is preferred
even when no run of any trial forms (:mod:`encircle.studies.tune.censoring`).
"""

from __future__ import annotations

import contextlib
import hashlib
import math

import numpy as np

from encircle.io.canonical import canonical_json
from encircle.io.checking import ConfigError
from encircle.measure.metrics import METRIC_DOCS
from encircle.studies.sweep.executor import compute_chunk, dask_connect, dask_lost, worker_init
from encircle.studies.sweep.plan import plan_for
from encircle.studies.tune.censoring import GRADED_BY, graded_time
from encircle.studies.tune.problem import (
    NEVER_METRICS,
    OBSERVER_METRICS,
    STATISTICS,
    Constraint,
    TuneError,
    TuneProblem,
)

__all__ = ["Executor", "evaluate", "statistic", "seen", "NEVER_LABEL"]

#: the constraint added when a metric in use can be "never" (NaN)
NEVER_LABEL = "every run converged"


def statistic(values, stat: str) -> float:
    """``stat`` (mean | p95 | max | min) of ``values (k,)``; +inf entries stay +inf (a p95
    whose interpolation touches +inf is +inf). p95 is numpy's default ("linear") percentile."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    if x.size == 0:
        raise ValueError("statistic of no values")
    if stat == "mean":
        return float(x.mean()) if not np.isinf(x).any() else float(x[np.isinf(x)][0])
    if stat == "max":
        return float(x[-1])
    if stat == "min":
        return float(x[0])
    if stat == "p95":
        h = (x.size - 1) * 0.95
        lo = int(math.floor(h))
        hi = min(lo + 1, x.size - 1)
        f = h - lo
        if f == 0 or x[hi] == x[lo]:
            return float(x[lo])
        if np.isinf(x[hi]) or np.isinf(x[lo]):
            return float(x[hi]) if np.isinf(x[hi]) else float(x[lo])
        return float(x[lo] + f * (x[hi] - x[lo]))
    raise ValueError(f"statistic = {stat!r} is not one of {STATISTICS}")


def _statistics(problem: TuneProblem, out: dict, horizons: np.ndarray):
    """-> (every statistic {metric.stat: value}, censored {column: value} for the optimiser,
    never-counts {metric: runs that never got there})."""
    stats, censored, never = {}, {}, {}
    cols = [m for m in METRIC_DOCS if m in out and (problem.has_observer or m not in OBSERVER_METRICS)]
    used = {o.column for o in problem.objectives} | {c.column for c in problem.constraints}
    for m in cols:
        v = np.asarray(out[m], dtype=float)
        nan = np.isnan(v)
        if m in NEVER_METRICS:
            never[m] = int(nan.sum())
            v_inf = np.where(nan, np.inf, v)
            v_cens = np.where(nan, horizons, v)
        else:
            v_inf = v_cens = v
        for s in STATISTICS:
            col = f"{m}.{s}"
            stats[col] = statistic(v_inf, s)
            if col in used:
                censored[col] = statistic(v_cens, s)
    return stats, censored, never


def _graded(problem: TuneProblem, out: dict, horizons: np.ndarray) -> dict:
    """{column: statistic of the graded times} of the objectives and constraints with
    ``censoring = "graded"`` (:func:`encircle.studies.tune.censoring.graded_time`)."""
    graded = {}
    for item in (*problem.objectives, *problem.constraints):
        if item.censoring != "graded" or item.column in graded:
            continue
        err, thr = GRADED_BY[item.metric]
        thr = float(problem.base.definition["threshold"]) if thr is None else thr
        g = graded_time(out[item.metric], out[err], horizons, thr)
        graded[item.column] = statistic(g, item.statistic)
    return graded


def seen(item, res: dict) -> float:
    """The value the optimiser sees of an objective's or a constraint's column in an
    evaluation ``res``: its statistic with never-converged runs graded
    (``censoring = "graded"``) or censored at the horizon (any other metric: the statistic)."""
    if item.censoring == "graded":
        return res["graded"][item.column]
    return res["censored"][item.column]


class Executor:
    """Evaluates runs of a trial: in this process, on a local pool, or on Dask."""

    def __init__(self, problem: TuneProblem, scheduler=None, client=None, workers=None,
                 retries=3, connect_timeout=10.0):
        self.problem, self.retries = problem, retries
        self.n = problem.n_runs
        self.pool = self.client = None
        self.own_client = False
        self.parts = 1
        if scheduler is not None or client is not None:
            self._connect(scheduler, client, connect_timeout)
        elif workers is not None and workers > 1 and self.n > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            nw = min(workers, self.n)
            ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            self.pool = ProcessPoolExecutor(max_workers=nw, mp_context=ctx,
                                            initializer=worker_init)
            self.pool.submit(int).result()  # fork now, before any thread starts
            self.parts = nw

    def _connect(self, scheduler, client, timeout):
        try:
            import dask.distributed  # noqa: F401
        except ImportError:  # pragma: no cover - a declared dependency
            raise TuneError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
        if client is None:
            client = dask_connect(scheduler, timeout, TuneError)
            self.own_client = True
        self.client = client
        self.parts = max(1, sum(client.nthreads().values()))

    def _chunks(self, runs: list) -> list:
        cs = self.problem.chunk_size or math.ceil(len(runs) / self.parts)
        return [runs[i:i + cs] for i in range(0, len(runs), cs)]

    def evaluate(self, definition: dict, tag: str, runs=None) -> dict:
        """Runs ``runs`` (ids; default every run) of ``definition``: ``{"run": ...,
        <metric>: (k,) ..., <integrator statistic>: (k,) ...}`` in the order of ``runs``
        (:func:`encircle.studies.sweep.executor.compute_chunk`)."""
        key = hashlib.sha256(canonical_json(definition).encode()).hexdigest()
        runs = list(range(self.n)) if runs is None else [int(r) for r in runs]
        if self.client is not None:
            futs = [self.client.submit(_trial_chunk, definition, ids, False, key,
                                       key=f"encircle-tune-{key[:10]}-{tag}-{ids[0]}",
                                       retries=self.retries, pure=False)
                    for ids in self._chunks(runs)]
            try:
                parts = self.client.gather(futs)
            except dask_lost() as e:
                raise TuneError(f"lost the Dask scheduler ({type(e).__name__}): finished trials "
                                "are kept, rerun the same command to resume") from None
        elif self.pool is not None:
            from concurrent.futures.process import BrokenProcessPool

            try:
                futs = [self.pool.submit(_trial_chunk, definition, ids, False, key)
                        for ids in self._chunks(runs)]
                parts = [f.result() for f in futs]
            except BrokenProcessPool:
                raise TuneError("a local worker process died (out of memory?); finished trials "
                                "are kept: rerun the same command to resume") from None
        else:  # this process: one batch, the engine's threads over the cores
            parts = [_trial_chunk(definition, runs, True, key)]
        return _concat(parts)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        if self.own_client:
            with contextlib.suppress(Exception):  # a scheduler already gone
                self.client.close()


def _trial_chunk(definition: dict, runs, parallel: bool, key: str) -> dict:
    """A sweep chunk's metrics and statistics (no Results): the tune's task."""
    out = compute_chunk(definition, runs, parallel, False, key)
    del out["results"]
    return out


def _concat(parts: list) -> dict:
    if len(parts) == 1:
        return parts[0]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _horizons(definition: dict, n_runs: int) -> np.ndarray:
    plan = plan_for(definition)
    return np.array([plan.point_spec(r // plan.count).t_end for r in range(n_runs)], dtype=float)


def _stages(n: int) -> list[int]:
    """Cumulative run counts of a staged trial: 2, 8, 32, ... (x4), then all ``n``."""
    out, k = [], 2
    while k < n:
        out.append(k)
        k *= 4
    return out + [n]


def _run_order(problem: TuneProblem) -> list[int]:
    """The order a trial's runs are evaluated in: start 0 at every grid point, then start 1,
    ... (so that a first stage meets every condition)."""
    c = problem.base.count
    return sorted(range(problem.n_runs), key=lambda r: (r % c, r // c))


def _monotone(c: Constraint) -> bool:
    """Whether the constraint's statistic over some of the runs bounds it over all of them
    on the violating side: a max only grows and a min only falls as runs are added."""
    return (c.statistic, c.op) in (("max", "<="), ("min", ">="))


def _prunable(problem: TuneProblem) -> bool:
    return problem.prune and (bool(problem.never_metrics) or
                              any(_monotone(c) for c in problem.constraints))


def _proven_violated(problem: TuneProblem, out: dict, horizons: np.ndarray) -> bool:
    """Whether the runs in ``out`` already prove a constraint violated for every superset:
    a monotone constraint's statistic beyond its bound, or a run that never converged."""
    for m in problem.never_metrics:
        if np.isnan(np.asarray(out[m], float)).any():
            return True
    for c in problem.constraints:
        if not _monotone(c):
            continue
        v = np.asarray(out[c.metric], dtype=float)
        if c.metric in NEVER_METRICS:
            v = np.where(np.isnan(v), horizons, v)
        if c.violation(statistic(v, c.statistic)) > 0:  # NaN: not proven
            return True
    return False


def evaluate(problem: TuneProblem, ex: Executor, values: dict, tag: str,
              prune: bool | None = None) -> dict:
    """Evaluate one parameter point: ``{"stats", "censored", "never", "violations",
    "feasible", "runs", "pruned"}``, or ``{"error": message}`` when the point is not a valid
    scenario. With pruning (``problem.prune`` unless ``prune`` says otherwise) the runs go
    in stages (:func:`_stages`) and stop once a constraint is proven violated: the
    statistics are then over the ``runs`` evaluated (``pruned`` True)."""
    defn = problem.definition(values)
    try:
        horizons = _horizons(defn, problem.n_runs)  # also builds (validates) every point
    except ConfigError as e:
        return {"error": " ".join(e.message.split())}
    n = problem.n_runs
    staged = _prunable(problem) if prune is None else (prune and _prunable(problem))
    order = _run_order(problem)
    parts, done = [], 0
    for k in (_stages(n) if staged else [n]):
        parts.append(ex.evaluate(defn, tag, order[done:k]))
        done = k
        out = _concat(parts)
        if k < n and _proven_violated(problem, out, horizons[out["run"]]):
            break
    lost = int(np.isnan(np.asarray(out["peak_dv"], dtype=float)).sum())
    if lost:  # peak_dv is defined for every run that has metrics at all
        return {"error": f"{lost} of {done} runs have no metrics (diverged, or a UAV moved "
                         "faster than uav.v_max allows: the integration is not a solution at "
                         "this point)"}
    stats, censored, never = _statistics(problem, out, horizons[out["run"]])
    graded = _graded(problem, out, horizons[out["run"]])
    res = {"censored": censored, "graded": graded}
    violations = {c.label: c.violation(seen(c, res)) for c in problem.constraints}
    if problem.never_metrics:
        # a stopped trial's count is scaled to all n runs (its share of failures times n):
        # 1 failure in 2 runs must not look closer to feasible than 3 failures in 50
        violations[NEVER_LABEL] = float(sum(never[m] for m in problem.never_metrics)) * n / done
    return {"stats": stats, "censored": censored, "graded": graded, "never": never,
            "violations": violations,
            "feasible": all(v <= 0 for v in violations.values()),  # a pruned trial never is
            "runs": done, "pruned": done < n}
