"""W3 through the engine: how the cost of a run grows with the number of UAVs.

    python benchmarks/bench_scale.py [--max-n 4096] [--dense-max-n 512] [--out out/bench]
    python benchmarks/bench_scale.py --bounds [4096 16384]

``--bounds`` (issue 30, item 3: speed-bound arrivals at any n) runs instead
``examples/lattice-1024.toml`` with n UAVs under its adaptive method (rtol = atol = 1e-6),
20 s of flight at n = 4096 and 100 s at n = 16384, once each with the scenario's speed
bounds ``[5, 25] m/s`` and once, as the same-run baseline, with the bounds widened to
``[0.001, 1e4] m/s`` so that no UAV reaches one; targets: 4096 within 2x of its baseline,
16384 faster than real time (wall < 100 s).

Scenario (issue W3): ``Formation.lattice(n, 120 m)`` around the paper's target, ``R = 300``,
``sigma = 10``, ``tau = -0.1``, ``k1 = 1``, ``k2 = 1.6``, exact neighbour accelerations; UAVs
at slot + U(-30, 30) m, speed 10 +- 2 m/s, heading U(-0.3, 0.3); ``encircle.simulate`` with
RK4, ``dt = 0.01``, 2 s of flight (801 right-hand-side evaluations), output at 0, 1 and 2 s.
The engine picks its path by n (dense all-pairs up to ``engine.swarm.DENSE_MAX_N``, neighbour
lists and conjugate gradients beyond); the baseline is the dense path forced at every n up to
``--dense-max-n``, in the same run. Each point is timed warm (the kernels of both paths are
compiled by a first small run). Prints wall and CPU seconds, time per evaluation, CG
products per evaluation, the process's peak memory, the growth exponent between the two
largest n, and writes a log-log figure ``scaling.png``.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import numpy as np

import encircle
from encircle.engine import swarm

from bench_swarm import w3_scenario  # the one W3 scenario (benchmarks/ is on sys.path)


def run(n: int, dense: bool = False):
    orig = swarm.use_sparse
    if dense:
        swarm.use_sparse = lambda n: False
    try:
        s = w3_scenario(n)
        t0, c0 = time.perf_counter(), time.process_time()
        r = encircle.simulate(s, t_end=2.0, method="rk4", dt=0.01, t_sample=1.0)
        return time.perf_counter() - t0, time.process_time() - c0, r
    finally:
        swarm.use_sparse = orig


LATTICE = Path(__file__).resolve().parents[1] / "examples" / "lattice-1024.toml"
WIDE = ["uav.v_min=0.001", "uav.v_max=10000"]  # no UAV of the lattice reaches these


def bound_run(n: int, t_end: float, wide: bool):
    """``examples/lattice-1024.toml`` with ``n`` UAVs for ``t_end`` s (``wide``: the
    bounds widened, :data:`WIDE`); returns wall and CPU seconds and the result."""
    from encircle.io.scenario_file import load_scenario

    spec = load_scenario(LATTICE, [f"initial.n={n}"] + (WIDE if wide else []))
    t0, c0 = time.perf_counter(), time.process_time()
    r = encircle.simulate(spec.scenario, t_end=t_end, method=spec.integrator,
                          t_sample=spec.t_sample, parallel=False)
    return time.perf_counter() - t0, time.process_time() - c0, r


def bench_bounds(ns):
    """Speed-bound arrivals at scale against the same runs with no arrival (docstring)."""
    bound_run(swarm.DENSE_MAX_N + 8, 0.5, False)  # compile the path before timing
    print("speed-bound arrivals: examples/lattice-1024.toml with n UAVs, adaptive 1e-6, "
          "one run each")
    print(f"{'n':>6s} {'t_end':>6s} {'bounds':>14s} {'wall s':>8s} {'cpu s':>8s} "
          f"{'steps':>6s} {'rhs':>6s} {'arrival steps':>13s} {'v range m/s':>15s}")
    for n in ns:
        t_end = 20.0 if n <= 4096 else 100.0
        walls, cpus = {}, {}
        for wide in (False, True):
            wall, cpu, r = bound_run(n, t_end, wide)
            walls[wide], cpus[wide] = wall, cpu
            i = r.integrator
            print(f"{n:6d} {t_end:6g} {'widened' if wide else '[5, 25]':>14s} {wall:8.2f} "
                  f"{cpu:8.2f} {i['steps']:6d} {i['rhs_evaluations']:6d} "
                  f"{i['bound_events']:13d} "
                  f"{np.min(r.speeds):7.3f}-{np.max(r.speeds):7.3f}", flush=True)
        # on a shared machine the CPU seconds are the fairer measure; both are printed
        ratio, cratio = walls[False] / walls[True], cpus[False] / cpus[True]
        if n <= 4096:
            print(f"  n = {n}: {ratio:.2f}x wall, {cratio:.2f}x CPU the run whose bounds are "
                  f"never reached (target <= 2x: {'met' if max(ratio, cratio) <= 2.0 else 'MISSED'})")
        else:
            print(f"  n = {n}: {walls[False]:.1f} s wall, {cpus[False]:.1f} s CPU for {t_end:g} s "
                  f"of flight (target: faster than real time: "
                  f"{'met' if walls[False] < t_end else 'MISSED'}); {ratio:.2f}x wall, "
                  f"{cratio:.2f}x CPU the run whose bounds are never reached")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=4096)
    ap.add_argument("--dense-max-n", type=int, default=512)
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--bounds", type=int, nargs="*", default=None,
                    help="speed-bound arrivals at these n instead (default 4096 16384)")
    args = ap.parse_args(argv)
    if args.bounds is not None:
        bench_bounds(args.bounds or [4096, 16384])
        return
    run(swarm.DENSE_MAX_N + 8)  # compile both paths before timing
    run(8, dense=True)
    ns = [n for n in (4, 16, 64, 256, 1024, 2048, 4096) if n <= args.max_n]
    rows = []
    print("W3: hexagonal lattice, RK4 dt = 0.01, 2 s of flight (801 evaluations)")
    print(f"{'n':>5s} {'path':>6s} {'wall s':>8s} {'cpu s':>8s} {'ms/eval':>8s} {'CG/eval':>8s} "
          f"{'dense wall s':>12s} {'dense/engine':>12s} {'peak RSS MB':>11s}")
    for n in ns:
        wall, cpu, r = run(n)
        ev = r.integrator["rhs_evaluations"]
        cg = r.integrator.get("cg_products", 0) / ev
        dwall = float("nan")
        if n <= args.dense_max_n and swarm.use_sparse(n):
            dwall, _, rd = run(n, dense=True)
            diff = np.abs(rd.positions - r.positions).max()
            assert diff < 1e-6, f"paths disagree by {diff} m at n = {n}"
        elif not swarm.use_sparse(n):
            dwall = wall
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        rows.append((n, wall, cpu, ev))
        print(f"{n:5d} {r.integrator.get('path', 'dense'):>6s} {wall:8.3f} {cpu:8.3f} "
              f"{1e3 * cpu / ev:8.3f} {cg:8.1f} {dwall:12.3f} {dwall / wall:12.1f} {rss:11.0f}")
    by_n = {r[0]: r for r in rows}
    # the measure is 1024 -> 4096; the two largest n as well when they differ
    for a, b in {(1024, 4096), tuple(r[0] for r in rows[-2:])}:
        if a in by_n and b in by_n and a < b:
            (n1, w1, c1, _), (n2, w2, c2, _) = by_n[a], by_n[b]
            k = np.log(n2 / n1)
            print(f"growth {n1} -> {n2}: wall n^{np.log(w2 / w1) / k:.2f}, "
                  f"cpu n^{np.log(c2 / c1) / k:.2f}"
                  + (" (target: no steeper than n^1.2)" if (a, b) == (1024, 4096) else ""))
    targets = {1024: 4.0, 4096: 20.0}
    for n, lim in targets.items():
        hit = [w for m, w, _, _ in rows if m == n]
        if hit:
            print(f"n = {n}: {hit[0]:.2f} s wall (target <= {lim:g} s: "
                  f"{'met' if hit[0] <= lim else 'MISSED'})")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    n_arr = np.array([r[0] for r in rows], float)
    ax.loglog(n_arr, [1e3 * r[2] / r[3] for r in rows], "o-", label="engine (CPU ms per evaluation)")
    ref = n_arr / n_arr[-1] * rows[-1][2] / rows[-1][3] * 1e3  # through the largest n
    ax.loglog(n_arr, ref, "k:", label="slope 1 (cost ~ n)")
    ax.axvline(swarm.DENSE_MAX_N, color="0.6", lw=0.8)
    ax.text(swarm.DENSE_MAX_N * 1.1, ax.get_ylim()[0] * 2, "dense | neighbour lists",
            fontsize=8, color="0.4")
    ax.set_xlabel("UAVs n")
    ax.set_ylabel("ms per right-hand-side evaluation")
    ax.set_title("W3 cost per evaluation against n")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    print(f"wrote {out / 'scaling.png'}")


if __name__ == "__main__":
    main()
