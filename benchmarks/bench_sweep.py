"""W2: ``encircle sweep examples/monte-carlo-1000.toml`` from the command line (1000 runs of
the paper's four UAVs, tau = -0.1, 100 s, random starts), against doing the same runs one by
one with scipy ``solve_ivp`` (RK45, rtol = atol = 1e-6) on the numpy reference model,
measured in the same benchmark run.

    python benchmarks/bench_sweep.py [--sample 5] [--repeats 3]

The sweep is timed as a whole fresh process (interpreter start, imports, loading the
compiled kernels from numba's on-disk cache, 1000 runs, metrics, the store and the summary
tables), best of ``--repeats``, after one warm-up run that fills the cache. The baseline
runs ``--sample`` of the same 1000 runs (ids spread over the sweep) and scales to 1000. The
sample's metrics are compared with the sweep's rows for the same runs (both integrate at
1e-6, with different step sequences, so they agree to about the tolerance, not exactly).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "examples" / "monte-carlo-1000.toml"
TARGET_S = 3.0


def encircle_cmd() -> list[str]:
    exe = Path(sys.executable).with_name("encircle")
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from encircle.cli import main; "
                                            "raise SystemExit(main())"]


def time_sweep(out: Path, extra=()) -> float:
    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    subprocess.run(encircle_cmd() + ["sweep", str(FILE), "--out", str(out), "--quiet", *extra],
                   check=True)
    return time.perf_counter() - t0


def baseline(sample: int):
    """scipy RK45 on the numpy reference model, one run at a time: (seconds per run, runs,
    their final formation errors)."""
    from encircle.paper.reference import ReferenceModel
    from encircle.studies.sweep import load_sweep

    sw = load_sweep(FILE)
    runs = np.linspace(0, sw.n_runs - 1, sample).round().astype(int)
    t0 = time.perf_counter()
    finals = []
    for r in runs:
        spec = sw.run_spec(int(r))
        ts = np.round(np.arange(0.0, spec.t_end + 1e-9, 0.1), 10)
        states = ReferenceModel(spec.scenario).solve_ivp(spec.t_end, rtol=1e-6, atol=1e-6, t_sample=ts)
        p_t = spec.scenario.target.sample(ts[-1:])[0][0]
        err = np.linalg.norm(states[-1, :, :2] - p_t - spec.scenario.formation.offsets, axis=-1)
        finals.append(float(err.max()))
    return (time.perf_counter() - t0) / len(runs), runs, np.array(finals)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=5, help="baseline runs to time (default 5)")
    ap.add_argument("--repeats", type=int, default=3, help="timed sweeps, best kept (default 3)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mc"
        warm = time_sweep(out)  # fills numba's cache if needed
        times = [time_sweep(out) for _ in range(args.repeats)]
        t_sweep = min(times)
        table = pd.read_parquet(out / "summary.parquet")
        t1 = min(time_sweep(out, ["--workers", "1"]) for _ in range(max(1, args.repeats - 1)))
    per_run, runs, finals = baseline(args.sample)
    t_base = per_run * 1000
    print("W2: encircle sweep examples/monte-carlo-1000.toml (1000 runs x 100 s, rtol = atol = 1e-6)")
    print(f"  sweep, whole command, best of {len(times)}: {t_sweep:7.2f} s  "
          f"(all: {', '.join(f'{t:.2f}' for t in times)}; warm-up {warm:.2f} s; "
          f"target <= {TARGET_S:g} s: {'met' if t_sweep <= TARGET_S else 'NOT met'})")
    print(f"  sweep, --workers 1 (one process, the batch's threads):  {t1:7.2f} s")
    print(f"  scipy solve_ivp RK45 one by one, {len(runs)} runs scaled to 1000: {t_base:7.1f} s "
          f"({per_run:.2f} s per run)")
    print(f"  ratio baseline / sweep: {t_base / t_sweep:,.0f}x")
    ours = table.set_index("run").loc[runs, "final_error"].to_numpy()
    print("  final formation error of the sampled runs (m), sweep vs scipy: "
          + ", ".join(f"{a:.2e}/{b:.2e}" for a, b in zip(ours, finals))
          + f"; max |diff| = {np.max(np.abs(ours - finals)):.1e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
