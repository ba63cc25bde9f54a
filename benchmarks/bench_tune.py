"""``encircle tune examples/tune-smooth.toml``: 200 trials of 50 runs each (150 s horizons),
against the same study without early stopping and against its trials evaluated one run at
a time, all measured in the same benchmark run.

    python benchmarks/bench_tune.py [--trials 200] [--sample 12] [--set KEY=VALUE ...]
                                    [--workers N] [--no-unpruned]

1. The tune is timed as a whole (``encircle.studies.tune``: optuna, the staged metrics-only batches
   on the engine's threads, the reference points, the outputs), after a warm-up of one trial
   that loads the kernels; wall and CPU seconds (this process and its threads and children;
   on a shared machine wall time also measures the other users, CPU time does not).
2. The same study with ``prune = false`` (every run of every trial): the same code without
   early stopping (``--no-unpruned`` skips it).
3. Baseline: ``--sample`` of the trials (spread over the study), every run simulated alone
   with ``encircle.simulate`` and its metrics taken from its Result, one after another in
   this process, scaled to all trials (CPU seconds): what the trials cost evaluated the
   plain way. The baseline's statistics must equal the tune's exactly for the trials run in
   full, and bound them for the trials stopped early.
4. Where the time goes, on the same sample (one process, serial kernel): the compiled
   engine, the metrics from the engine's arrays (and the Result path they replace), building
   the runs, steps per run; and in the tune, the share of its wall time spent evaluating
   trials (the rest: optuna, its journal, the outputs).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "examples" / "tune-smooth.toml"
TARGET_S = 60.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--sample", type=int, default=12, help="trials of the baseline (default 12)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the tune file (e.g. base.scenario.t_end=100)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--no-unpruned", dest="unpruned", action="store_false",
                    help="skip timing the study without early stopping")
    ap.add_argument("--out", default=None, help="keep the studies' outputs here (default: a "
                                                "temporary directory)")
    args = ap.parse_args(argv)

    import dataclasses
    import importlib

    T = importlib.import_module("encircle.studies.tune")  # the package (encircle.tune is the function)
    # the modules that evaluate trials (the search) and the reference points (the outputs)
    callers = [importlib.import_module(f"encircle.studies.tune.{m}") for m in ("search", "outputs")]
    from encircle.run.batch_metrics import simulate_runs, batch_metrics
    from encircle.run.simulation import simulate
    from encircle.studies.sweep.plan import plan_for

    problem = T.load_tune(FILE, args.overrides)
    n = problem.n_runs
    print(f"{problem.describe()}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    real_evaluate = callers[0].evaluate
    spent = {"wall": 0.0}

    def timed(*a, **k):  # the wall time the tune spends evaluating trials
        t0 = time.perf_counter()
        try:
            return real_evaluate(*a, **k)
        finally:
            spent["wall"] += time.perf_counter() - t0

    def run(prob, name):
        spent["wall"] = 0.0
        cpu0, t0 = _cpu(), time.perf_counter()
        T.tune(prob, Path(tmp) / name, trials=args.trials, progress=False, workers=args.workers,
               overwrite=True)
        return (time.perf_counter() - t0, _cpu() - cpu0, spent["wall"],
                pd.read_csv(Path(tmp) / name / "trials.csv"))

    for mod in callers:
        mod.evaluate = timed
    try:
        with (contextlib.nullcontext(args.out) if args.out else tempfile.TemporaryDirectory()) as tmp:
            T.tune(problem, Path(tmp) / "warm", trials=1, progress=False, workers=args.workers,
                   overwrite=True)
            t_tune, cpu_tune, eval_tune, trials = run(problem, "tune")
            if args.unpruned:
                t_full, cpu_full, eval_full, full = run(dataclasses.replace(problem, prune=False),
                                                        "full")
    finally:
        for mod in callers:
            mod.evaluate = real_evaluate
    ok = trials[trials["state"] == "complete"]
    pick = ok.iloc[np.linspace(0, len(ok) - 1, min(args.sample, len(ok))).round().astype(int)]

    # baseline: one run at a time with Results; and the same trials batched, split into
    # engine / metrics from the engine's arrays / the Result path those replace
    t_single = t_engine = t_post = t_result = t_plan = 0.0
    steps = []
    for _, row in pick.iterrows():
        values = {k: row[k] for k in problem.keys}
        t0 = _clock()
        plan = plan_for(problem.definition(values))
        specs = [plan.run_spec(r) for r in range(n)]
        t_plan += _clock() - t0
        kw = specs[0].simulate_kwargs()
        thr = float(problem.base.definition["threshold"])
        t0 = _clock()
        single = [simulate(s.scenario, parallel=False, **kw).metrics(threshold=thr) for s in specs]
        t_single += _clock() - t0
        t0 = _clock()
        raw = simulate_runs([s.scenario for s in specs], parallel=False, **kw)
        t1 = _clock()
        batched = batch_metrics(raw, thr)
        t2 = _clock()
        _ = [r.result().metrics(threshold=thr) for r in raw]
        t3 = _clock()
        t_engine, t_post, t_result = t_engine + (t1 - t0), t_post + (t2 - t1), t_result + (t3 - t2)
        steps += [r.info["steps"] for r in raw]
        assert [b["peak_dv"] for b in single] == list(batched["peak_dv"])
        for m in ("peak_dv", "disconnections"):
            full_max = max(b[m] for b in single)
            if row["pruned"]:  # stopped early: the runs done bound the full statistic
                assert full_max >= row[f"{m}.max"], (m, row["trial"])
            else:
                assert full_max == row[f"{m}.max"], (m, row["trial"])
        if row["pruned"]:
            assert max(b["peak_dv"] for b in single) > 10.0 or \
                any(np.isnan(b["convergence_time"]) for b in single) or \
                max(b["disconnections"] for b in single) > 0, row["trial"]
    k = len(pick)
    scale = args.trials / k
    runs_done = int(trials["runs"].sum())
    print(f"\ntune, {args.trials} trials x {n} runs: {t_tune:.1f} s wall, {cpu_tune:.1f} s CPU "
          f"({t_tune / args.trials * 1e3:.0f} ms per trial)   target <= {TARGET_S:g} s: "
          f"{'met' if t_tune <= TARGET_S else 'NOT met'}")
    print(f"  {int(trials['pruned'].sum())} trials stopped early (a constraint proven violated), "
          f"{int(trials['feasible'].sum())} feasible; {runs_done} runs simulated of "
          f"{args.trials * n} ({runs_done / t_tune:,.0f} runs/s), and "
          f"{5 * n if problem.reference else 0} of the paper's five tau (reference.csv, in full)")
    if args.unpruned:
        print(f"the same study without early stopping (prune = false): {t_full:.1f} s wall, "
              f"{cpu_full:.1f} s CPU = {cpu_full / cpu_tune:.1f}x the tune's CPU time, "
              f"{t_full / t_tune:.1f}x its wall time; {int(full['feasible'].sum())} feasible")
    print(f"baseline, the same trials one run at a time with Results (serial, {k} sampled trials "
          f"scaled): {t_single * scale:.1f} s CPU = {t_single * scale / cpu_tune:.1f}x the tune's "
          f"CPU time, {t_single * scale / t_tune:.1f}x its wall time")
    print(f"\nwhere the time goes (the {k} sampled trials, every run, one process, serial kernel; "
          f"scaled to {args.trials} trials):")
    print(f"  compiled engine (one batch per trial)  : {t_engine * scale:7.1f} s CPU "
          f"({t_engine / (k * n) * 1e3:.1f} ms per run; steps per run: median "
          f"{np.median(steps):.0f}, p90 {np.percentile(steps, 90):.0f}, max {max(steps)})")
    print(f"  metrics from the engine's arrays       : {t_post * scale:7.1f} s CPU "
          f"({t_post / (k * n) * 1e3:.2f} ms per run; the Result path they replace: "
          f"{t_result / (k * n) * 1e3:.2f} ms per run)")
    print(f"  building the runs (plan, initial draws): {t_plan * scale:7.1f} s CPU")
    print(f"  in the tune: evaluating trials {eval_tune:.1f} s of its {t_tune:.1f} s wall; the "
          f"rest ({t_tune - eval_tune:.1f} s: optuna and its journal, the outputs)"
          + (f"; without early stopping {eval_full:.1f} s of {t_full:.1f} s" if args.unpruned else ""))
    print(f"  load average now {os.getloadavg()[0]:.2f}")
    by_tau = ok.assign(tb=pd.cut(ok["controller.tau"], [-0.5, -0.3, -0.15, 0.0, 0.15, 0.3, 0.5]))
    print("  trials by tau: " + ", ".join(f"{iv}: {c}" for iv, c in
                                          by_tau.groupby("tb", observed=False).size().items()))


def _clock() -> float:
    """CPU seconds of this process: the baseline and the breakdown run here, serially, and
    CPU time does not count the time other users of a shared machine take."""
    return time.process_time()


def _cpu() -> float:
    """CPU seconds of this process (all its threads) and its finished children."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


if __name__ == "__main__":
    main()
