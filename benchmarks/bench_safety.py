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
cannot be helped; the speed cannot drop below ``v_min``). ``--conditions`` repeats the
certificate under late and lost messages (0.1 s broadcasts, 0.3 s late, 30 % lost: the
law reads the messages, the filter the sensed states) and with one UAV per start stuck or
dropping out at a seeded time in 1-15 s (the others keep the whole pair condition against
it), each against the same starts without the filter; there a pair of which neither UAV
acts any more is not the filter's (no filter separates two UAVs that both no longer
act), and the closest pair with at least one UAV under control is reported.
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


def _faults(count: int, seed: int = 5):
    """One fault per start: a random UAV stuck or dropping out at a time in 1-15 s."""
    from encircle.model.faults import Fault, Faults

    rng = np.random.default_rng(seed)
    return [Faults(faults=(Fault(uav=int(rng.integers(1, 5)), t=float(rng.uniform(1, 15)),
                                 kind=str(rng.choice(["stuck", "drop"]))),))
            for _ in range(count)]


def _controlled_closest(r, s) -> float:
    """The closest sampled pair with at least one UAV whose filter still acts."""
    from encircle.engine.safety_filter import filter_acts
    from encircle.measure.separation import pair_distances

    d = pair_distances(r.positions[:, :s.n])
    acts = filter_acts(s, r.t)
    if acts is not None:
        i, j = np.triu_indices(s.n, 1)
        d = np.where((acts[:, i] > 0) | (acts[:, j] > 0), d, np.inf)
    return float(d.min())


def certificate(chunk: int = 100, condition: str = "ideal", filt: str = "cbf") -> pd.DataFrame:
    """The W2 starts with ``safety.filter = filt`` under ``condition`` ("ideal",
    "messages" or "faults"): per start, the closest pair at the start, ``d``, the closest
    approach (between the samples; under faults, of the pairs with a UAV under control, on
    the samples) and the slack episodes."""
    import encircle
    from encircle.measure.separation import pair_distances
    from encircle.model.comm import Comm
    from encircle.studies.sweep import load_sweep
    from test_safety_filter import refined_min_distance

    sw = load_sweep(FILE)
    specs = [sw.run_spec(r) for r in range(sw.n_runs)]
    faults = _faults(len(specs))
    rows = []
    for a in range(0, len(specs), chunk):
        part = specs[a:a + chunk]
        scen = []
        for k, s in enumerate(part):
            ch = {"safety.filter": filt}
            if condition == "messages":
                ch["comm"] = Comm(period=0.1, latency=0.3, loss=0.3, seed=2)
            elif condition == "faults":
                ch["faults"] = faults[a + k]
            scen.append(s.scenario.replace(**ch, name=s.scenario.name))
        res = encircle.simulate_many(scen, t_end=part[0].t_end, rtol=1e-6, atol=1e-6,
                                     t_sample=0.02)
        for s, r in zip(scen, res):
            d = s.safety.distance or s.uav.safety_radius
            start = pair_distances(s.initial[None, :, :2]).min()
            near = (_controlled_closest(r, s) if condition == "faults"
                    else refined_min_distance(r, s.n))
            rows.append({"start": start, "d": d, "closest": near,
                         "slack": sum(e["event"] == "safety_slack" for e in r.events)})
    return pd.DataFrame(rows)


def report(cert: pd.DataFrame, label: str, seconds: float) -> None:
    """Print the certificate's line for one table of :func:`certificate`."""
    far = cert["start"] >= 2 * cert["d"]
    ok = cert["closest"] >= cert["d"] * (1 - 1e-5)
    clean = far & (cert["slack"] == 0)
    print(f"certificate, {label}, over {len(cert)} starts ({seconds:.0f} s): "
          f"{int(far.sum())} start with every pair >= 2 d apart, of which "
          f"{int((far & ~ok).sum())} come closer than d (closest "
          f"{cert.loc[far, 'closest'].min():.6g} m; without a slack episode "
          f"{cert.loc[clean, 'closest'].min():.6g} m); of the {int((~far).sum())} others, "
          f"{int((~far & ok).sum())} kept >= d, {int((~far & ~ok).sum())} not (closest "
          f"{cert.loc[~far, 'closest'].min():.4g} m; {int((cert['start'] < cert['d']).sum())} "
          f"start closer than d); runs with slack episodes: {int((cert['slack'] > 0).sum())}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="timed sweeps, best kept")
    ap.add_argument("--no-certificate", action="store_true")
    ap.add_argument("--conditions", action="store_true",
                    help="the certificate under messages and faults too")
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
    report(certificate(), "ideal", time.perf_counter() - t0)
    if args.conditions:
        for cond in ("messages", "faults"):
            t0 = time.perf_counter()
            base = certificate(condition=cond, filt="none")
            t1 = time.perf_counter()
            cert = certificate(condition=cond)
            t2 = time.perf_counter()
            print(f"{cond}: without the filter {int((base['closest'] < base['d']).sum())} of "
                  f"{len(base)} runs come closer than d (closest {base['closest'].min():.3g} m;"
                  f" {t1 - t0:.0f} s), with it {int((cert['closest'] < cert['d']).sum())} "
                  f"({t2 - t1:.0f} s, {(t2 - t1) / (t1 - t0):.2f}x)")
            report(cert, cond, t2 - t1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
