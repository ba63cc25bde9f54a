"""W2 with the safety filter (issue 31): ``encircle sweep examples/monte-carlo-1000.toml``
with ``safety.filter = "cbf"`` against the same sweep without it, in the same benchmark
run, and the no-collision certificate over the 1000 starts.

    python benchmarks/bench_safety.py [--repeats 2] [--no-certificate]

The two sweeps are timed as whole fresh processes (:mod:`bench_sweep`'s ``time_sweep``),
best of ``--repeats``, after one warm-up each that fills numba's cache. The certificate
runs the 1000 starts with the filter through :func:`encircle.simulate_many` (100 s,
W2's tolerances, output every 0.02 s, in chunks) and takes each run's closest pair between
the samples too (cubic Hermite on the sampled positions and velocities,
``tests/test_safety_filter.py``'s ``refined_min_distance``): over the starts whose pairs
are all at least ``2 d`` apart none may come closer than ``d``; for the others it says
which the filter kept apart and which it could not (a pair that starts closer than ``d``
cannot be helped; the speed cannot drop below ``v_min``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from bench_sweep import FILE, time_sweep  # noqa: E402

TARGET_RATIO = 1.5


def filtered_file(tmp: Path) -> Path:
    """examples/monte-carlo-1000.toml with ``safety.filter = "cbf"`` in its ``[scenario]``
    (the base resolved against the examples folder)."""
    text = FILE.read_text()
    text = text.replace('base = "paper-A.toml"', f'base = "{(FILE.parent / "paper-A.toml").as_posix()}"')
    text = text.replace("[scenario]\n", '[scenario]\nsafety.filter = "cbf"\n', 1)
    text = text.replace('name = "monte-carlo-1000"', 'name = "monte-carlo-1000-cbf"')
    out = tmp / "monte-carlo-1000-cbf.toml"
    out.write_text(text)
    return out


def certificate(chunk: int = 100) -> dict:
    import encircle
    from encircle.measure.separation import pair_distances
    from encircle.studies.sweep import load_sweep
    from test_safety_filter import refined_min_distance

    sw = load_sweep(FILE)
    specs = [sw.run_spec(r) for r in range(sw.n_runs)]
    rows = []
    for a in range(0, len(specs), chunk):
        part = specs[a:a + chunk]
        scen = [s.scenario.replace(**{"safety.filter": "cbf"}, name=s.scenario.name) for s in part]
        res = encircle.simulate_many(scen, t_end=part[0].t_end, rtol=1e-6, atol=1e-6,
                                     t_sample=0.02)
        for s, r in zip(scen, res):
            d = s.safety.distance or s.uav.safety_radius
            start = pair_distances(s.initial[None, :, :2]).min()
            rows.append({"start": start, "d": d, "closest": refined_min_distance(r, s.n),
                         "slack": sum(e["event"] == "safety_slack" for e in r.events)})
    return pd.DataFrame(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="timed sweeps, best kept")
    ap.add_argument("--no-certificate", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cbf = filtered_file(tmp)
        out = tmp / "mc"
        warm_plain = time_sweep(out)
        plain = min(time_sweep(out) for _ in range(args.repeats))
        t_plain = pd.read_parquet(out / "summary.parquet")
        out_cbf = tmp / "mc-cbf"
        import bench_sweep

        bench_sweep.FILE = cbf  # time_sweep sweeps bench_sweep.FILE
        warm_cbf = time_sweep(out_cbf)
        filt = min(time_sweep(out_cbf) for _ in range(args.repeats))
        t_cbf = pd.read_parquet(out_cbf / "summary.parquet")
        bench_sweep.FILE = FILE
    ratio = filt / plain
    print("W2: encircle sweep examples/monte-carlo-1000.toml, safety.filter = 'cbf' vs none")
    print(f"  none: {plain:7.2f} s   cbf: {filt:7.2f} s   (best of {args.repeats}; warm-ups "
          f"{warm_plain:.1f} / {warm_cbf:.1f} s)  ratio {ratio:.2f}x (target <= "
          f"{TARGET_RATIO:g}x: {'met' if ratio <= TARGET_RATIO else 'NOT met'})")
    for col in ("convergence_time", "final_error", "effort", "min_separation"):
        if col in t_plain and col in t_cbf:
            a, b = t_plain[col].to_numpy(float), t_cbf[col].to_numpy(float)
            print(f"  {col:>18}: median none {np.nanmedian(a):.4g}, cbf {np.nanmedian(b):.4g};"
                  f" max none {np.nanmax(a):.4g}, cbf {np.nanmax(b):.4g}")
    if "min_separation" in t_plain:
        for r in (10.0, 5.0, 1.0):
            print(f"  runs with a sampled pair closer than {r:g} m: none "
                  f"{int((t_plain['min_separation'] < r).sum())}, cbf "
                  f"{int((t_cbf['min_separation'] < r).sum())}")
    if args.no_certificate:
        return 0
    t0 = time.perf_counter()
    cert = certificate()
    far = cert["start"] >= 2 * cert["d"]
    ok = cert["closest"] >= cert["d"] * (1 - 1e-5)
    print(f"certificate over {len(cert)} starts ({time.perf_counter() - t0:.0f} s): "
          f"{int(far.sum())} start with every pair >= 2 d apart, of which "
          f"{int((far & ~ok).sum())} come closer than d (closest "
          f"{cert.loc[far, 'closest'].min():.6g} m); of the {int((~far).sum())} others, "
          f"{int((~far & ok).sum())} kept >= d, {int((~far & ~ok).sum())} not (closest "
          f"{cert.loc[~far, 'closest'].min():.4g} m; {int((cert['start'] < cert['d']).sum())} "
          f"start closer than d); runs with slack episodes: {int((cert['slack'] > 0).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
