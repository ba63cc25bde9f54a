"""``encircle tune examples/tune-smooth.toml``: 200 trials of 50 runs each (150 s horizons),
against the same trials evaluated one run at a time, measured in the same benchmark run.

    python benchmarks/bench_tune.py [--trials 200] [--sample 8] [--set KEY=VALUE ...]

1. The tune is timed as a whole (``encircle.tune``: optuna, the batched engine over the
   local worker pool, the outputs), after a warm-up of one trial that loads the kernels.
2. Baseline: ``--sample`` of its trials (spread over the study), each run simulated alone
   with ``encircle.simulate`` and its metrics taken, one after another in this process,
   scaled to all trials, in CPU seconds (on a shared machine wall time measures the other
   users too; the tune's wall and CPU times are both printed). The baseline's metrics must equal the tune's statistics exactly
   (the batched engine is bit-identical to single runs).
3. Where the time goes, on the same sample: the compiled engine (one batched
   ``simulate_many`` per trial, serial kernel), the per-run post-processing (metrics), the
   integrator steps per run, and what is left for optuna and the outputs.
"""

from __future__ import annotations

import argparse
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
    args = ap.parse_args(argv)

    from encircle.simulation import simulate, simulate_many
    from encircle.sweep import _plan_for
    from encircle.tune import load_tune, tune

    problem = load_tune(FILE, args.overrides)
    n = problem.n_runs
    print(f"{problem.describe()}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory() as tmp:
        tune(problem, Path(tmp) / "warm", trials=1, progress=False, workers=args.workers)
        cpu0 = _cpu()
        t0 = time.perf_counter()
        tune(problem, Path(tmp) / "tune", trials=args.trials, progress=False, workers=args.workers)
        t_tune = time.perf_counter() - t0
        cpu_tune = _cpu() - cpu0
        trials = pd.read_csv(Path(tmp) / "tune" / "trials.csv")
    ok = trials[trials["state"] == "complete"]
    pick = ok.iloc[np.linspace(0, len(ok) - 1, min(args.sample, len(ok))).round().astype(int)]

    # baseline: one run at a time; and the same trials batched, split into engine / metrics
    t_single = t_engine = t_post = t_plan = t_coarse = 0.0
    steps = []
    for _, row in pick.iterrows():
        values = {k: row[k] for k in problem.keys}
        t0 = _clock()
        plan = _plan_for(problem.definition(values))
        specs = [plan.run_spec(r) for r in range(n)]
        t_plan += _clock() - t0
        kw = specs[0].simulate_kwargs()
        t0 = _clock()  # the same runs with 5x fewer output samples
        simulate_many([s.scenario for s in specs], parallel=False,
                      **dict(kw, t_sample=5 * (kw["t_sample"] or 0.1)))
        t_coarse += _clock() - t0
        t0 = _clock()
        single = [simulate(s.scenario, parallel=False, **kw).metrics() for s in specs]
        t_single += _clock() - t0
        t0 = _clock()
        res = simulate_many([s.scenario for s in specs], parallel=False, **kw)
        t1 = _clock()
        batched = [r.metrics() for r in res]
        t2 = _clock()
        t_engine, t_post = t_engine + (t1 - t0), t_post + (t2 - t1)
        steps += [r.integrator["steps"] for r in res]
        for m in ("peak_dv", "disconnections"):
            assert max(b[m] for b in single) == row[f"{m}.max"], (m, row["trial"])
        assert [b["peak_dv"] for b in single] == [b["peak_dv"] for b in batched]
    k = len(pick)
    scale = args.trials / k
    print(f"\ntune, {args.trials} trials x {n} runs = {args.trials * n} runs: {t_tune:.1f} s "
          f"({t_tune / args.trials * 1e3:.0f} ms per trial, {args.trials * n / t_tune:,.0f} runs/s;"
          f" {cpu_tune:.1f} s CPU in this process and its workers)"
          f"   target <= {TARGET_S:g} s: {'met' if t_tune <= TARGET_S else 'NOT met'}")
    print(f"baseline, the same trials one run at a time (serial, {k} sampled trials scaled): "
          f"{t_single * scale:.1f} s CPU = {t_single * scale / t_tune:.1f}x the tune's wall time, "
          f"{t_single * scale / cpu_tune:.2f}x its CPU time")
    print(f"\nwhere the time goes (the {k} sampled trials, one process, serial kernel; "
          f"scaled to {args.trials} trials):")
    print(f"  compiled engine (batched simulate_many): {t_engine * scale:7.1f} s CPU "
          f"({t_engine / (k * n) * 1e3:.1f} ms per run; steps per run: median "
          f"{np.median(steps):.0f}, p90 {np.percentile(steps, 90):.0f}, max {max(steps)})")
    est = (t_engine - t_coarse) / 0.8 * scale
    print(f"    of which output sampling at t_sample = {kw['t_sample']}: "
          + (f"{est:.1f} s CPU" if est > 0 else "below the measurement noise")
          + f" (from the same runs at 5x the spacing: {t_coarse * scale:.1f} s)")
    print(f"  per-run metrics                        : {t_post * scale:7.1f} s CPU "
          f"({t_post / (k * n) * 1e3:.2f} ms per run)")
    print(f"  building the runs (plan, initial draws): {t_plan * scale:7.1f} s CPU "
          f"(in each worker, per trial)")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    ideal = (t_engine + t_post + t_plan) * scale / max(1, min(cores, args.workers or cores))
    print(f"  = {(t_engine + t_post + t_plan) * scale:.1f} s CPU, {ideal:.1f} s on {cores} free cores; "
          f"the tune took {t_tune:.1f} s (the rest: optuna, pool transfers, outputs, other "
          f"users of the cores; load average now {os.getloadavg()[0]:.2f})")
    by_tau = ok.assign(tb=pd.cut(ok["controller.tau"], [-0.5, -0.3, -0.15, 0.0, 0.15, 0.3, 0.5]))
    print(f"  trials by tau: " + ", ".join(f"{iv}: {c}" for iv, c in
                                           by_tau.groupby("tb", observed=False).size().items()))


def _clock() -> float:
    """CPU seconds of this process: the baseline and the breakdown run here, serially, and
    CPU time does not count the time other users of a shared machine take."""
    return time.process_time()


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the pool workers)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


if __name__ == "__main__":
    main()
