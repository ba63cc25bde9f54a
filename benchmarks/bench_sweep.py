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

Also in the same run: the plain loop, the same 1000 runs in this already-warm process by the
engine's batch call alone (``simulate_runs``, the batch entry the sweep uses, threads over
the cores, kernels loaded before timing; no command, no store, no metrics), best of
``--repeats``; the whole command against it is issue 30's start-up target (ratio <= 1.56,
1.4 s against 0.9 s when the issue was written). And the whole command's breakdown, from one
more run with timestamps (``_sweep_probe.py``): imports, to the fork, each worker's first
chunk (numba loading its registries and kernels after the fork), the compiled loops, the
engine's Python around them, the metrics, the store's writes, the summary, the pool's
shutdown.
"""

from __future__ import annotations

import argparse
import json
import os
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
#: issue 30: the whole command against the plain loop over the same runs (1.4 s / 0.9 s)
START_RATIO, START_S = 1.56, 1.4
PROBE = Path(__file__).resolve().with_name("_sweep_probe.py")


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


def plain_loop():
    """The same runs by the engine's batch call alone, in this process (threads over the
    cores), kernels loaded first: a function timing one pass, returning (seconds of the
    batch call, seconds of its compiled loops: the threaded section)."""
    import encircle.engine.batch as eb
    from encircle.run.batch_metrics import simulate_runs
    from encircle.studies.sweep import load_sweep

    sw = load_sweep(FILE)
    specs = [sw.run_spec(r) for r in range(sw.n_runs)]
    kw = specs[0].simulate_kwargs()
    assert len({s.group_key() for s in specs}) == 1  # one batch, as the sweep's chunks
    scen = [s.scenario for s in specs]
    simulate_runs(scen[:2], parallel=True, **kw)  # loads the kernels
    loops = []

    def once():
        batch = eb.batch_dopri

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return batch(*a, **k)
            finally:
                loops.append(time.perf_counter() - t0)

        eb.batch_dopri, loops[:] = timed, []
        try:
            t0 = time.perf_counter()
            simulate_runs(scen, parallel=True, **kw)
            return time.perf_counter() - t0, sum(loops)
        finally:
            eb.batch_dopri = batch

    return once


def breakdown(out: Path) -> dict:
    """One whole command with timestamps (``_sweep_probe.py``): seconds of each part."""
    if out.exists():
        shutil.rmtree(out)
    rec = out.with_name("probe.jsonl")
    rec.unlink(missing_ok=True)
    t0 = time.time()
    subprocess.run([sys.executable, str(PROBE), str(rec), "--", "sweep", str(FILE), "--out",
                    str(out), "--quiet"], check=True)
    t_exit = time.time()
    ev = [json.loads(line) for line in rec.read_text().splitlines()]
    one = {e["event"]: e for e in ev if e["event"] in ("start", "imported", "fork", "end",
                                                       "shutdown")}
    chunks = [e for e in ev if e["event"] == "chunk"]
    workers = sorted({e["pid"] for e in chunks})
    first = [min((e for e in chunks if e["pid"] == w), key=lambda e: e["t0"]) for w in workers]
    rest = [e for e in chunks if e not in first]

    def per_run(key, es):
        return sum(e[key] for e in es) / max(1, sum(e["runs"] for e in es))

    summaries = [e for e in ev if e["event"] == "summary"]
    b = {
        "total": t_exit - t0,
        "interpreter": one["start"]["t0"] - t0,
        "imports": one["imported"]["t"] - one["start"]["t0"],
        "to_fork": one["fork"]["t"] - one["imported"]["t"],
        "fork_to_first_chunk_start": max(e["t0"] for e in first) - one["fork"]["t"],
        "first_chunk_extra": max(e["s"] - e["runs"] * per_run("s", rest) for e in first),
        "first_chunk_numba_load": max(e["numba_load"] for e in first),
        "first_chunk_engine_python_extra": max(e["engine_python"] - e["runs"]
                                               * per_run("engine_python", rest) for e in first),
        "first_chunk_metrics_extra": max(e["metrics"] - e["runs"] * per_run("metrics", rest)
                                         for e in first),
        "kernel": sum(e["kernel"] for e in chunks) / len(workers),
        "engine_python": sum(e["engine_python"] for e in rest) / len(workers),
        "metrics": sum(e["metrics"] for e in rest) / len(workers),
        "chunks_per_worker": sum(e["s"] for e in chunks) / len(workers),
        "last_chunk_to_shutdown": one["shutdown"]["t0"] - max(e["t"] for e in chunks),
        "writes": sum(e["s"] for e in ev if e["event"] == "write"),
        "first_write": min((e for e in ev if e["event"] == "write"), key=lambda e: e["t0"])["s"],
        "partial_summaries": sum(e["s"] for e in summaries if e["partial"]),
        "summary": sum(e["s"] for e in summaries if not e["partial"]),
        "shutdown": one["shutdown"]["s"],
        "exit": t_exit - one["end"]["t"],
        "workers": len(workers),
    }
    return b


def print_breakdown(b: dict, indent="    "):
    rows = [
        ("interpreter start-up", "interpreter"),
        ("imports (encircle.cli, encircle.studies.sweep)", "imports"),
        ("load the sweep file, build the plan, open the store: to the fork", "to_fork"),
        ("fork to the last worker's first chunk starting", "fork_to_first_chunk_start"),
        ("first chunk's extra over a later one (worker start-up), slowest worker", "first_chunk_extra"),
        ("  of which numba loading compiled code from its cache", "first_chunk_numba_load"),
        ("  of which the engine's Python (numba's registries, imports)", "first_chunk_engine_python_extra"),
        ("  of which the metrics (imports, first calls)", "first_chunk_metrics_extra"),
        ("per worker: chunks in all", "chunks_per_worker"),
        ("  of which compiled loops", "kernel"),
        ("  of which engine Python around them (later chunks)", "engine_python"),
        ("  of which metrics (later chunks)", "metrics"),
        ("parent: store writes, all chunks (overlapping the workers)", "writes"),
        ("  of which the first (imports)", "first_write"),
        ("parent: partial summaries (overlapping the workers)", "partial_summaries"),
        ("last chunk to pool shutdown", "last_chunk_to_shutdown"),
        ("pool shutdown", "shutdown"),
        ("final summary (summary.parquet, summary.csv)", "summary"),
        ("command returned to process exit", "exit"),
        ("whole command (this run, with the probe)", "total"),
    ]
    w = max(len(r[0]) for r in rows)
    for label, k in rows:
        print(f"{indent}{label:<{w}}  {b[k]:6.3f} s")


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
        plain = plain_loop()
        times, plain_times, loop_times = [], [], []
        for _ in range(args.repeats):  # interleaved: the machine's load moves
            times.append(time_sweep(out))
            a, b = plain()
            plain_times.append(a)
            loop_times.append(b)
        t_sweep, t_plain = min(times), min(plain_times)
        table = pd.read_parquet(out / "summary.parquet")
        t1 = min(time_sweep(out, ["--workers", "1"]) for _ in range(max(1, args.repeats - 1)))
        b = breakdown(out)
    per_run, runs, finals = baseline(args.sample)
    t_base = per_run * 1000
    print("W2: encircle sweep examples/monte-carlo-1000.toml (1000 runs x 100 s, rtol = atol = 1e-6)")
    print(f"  sweep, whole command, best of {len(times)}: {t_sweep:7.2f} s  "
          f"(all: {', '.join(f'{t:.2f}' for t in times)}; warm-up {warm:.2f} s; "
          f"target <= {TARGET_S:g} s: {'met' if t_sweep <= TARGET_S else 'NOT met'})")
    print(f"  sweep, --workers 1 (one process, the batch's threads):  {t1:7.2f} s")
    ratio = t_sweep / t_plain
    print(f"  plain loop, the same 1000 runs by the engine's batch call in a warm process "
          f"(threads over {os.cpu_count()} cores; no command, store, metrics), best of "
          f"{len(plain_times)}: {t_plain:7.2f} s (all: {', '.join(f'{t:.2f}' for t in plain_times)}; "
          f"its compiled loops alone, best {min(loop_times):.2f} s)")
    print(f"  whole command / plain loop: {ratio:.2f}x (issue 30 target <= {START_RATIO:g}x: "
          f"{'met' if ratio <= START_RATIO else 'NOT met'}; absolute {t_sweep:.2f} s vs the "
          f"issue's {START_S:g} s on its machine, load average "
          f"{os.getloadavg()[0]:.2f})")
    print(f"  breakdown of one whole command ({b['workers']} workers, timestamps):")
    print_breakdown(b)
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
