"""What per-UAV limits cost: the same runs with the limits as one number (no per-UAV table)
and as lists of one value per UAV (the table, the same run bit for bit), measured in the
same process, alternated.

    python benchmarks/bench_fleet.py [--repeats 5] [--n 64]

Two runs: the paper's set A at tau = -0.1 with a 30 degree bank limit and +-2 m/s^2 (150 s,
the dense path), and a ring of ``--n`` UAVs on the large-swarm path (20 s). The median wall
time of each and the ratio table/scalar are printed; the kernels are compiled before the
timing starts.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

import encircle

LIMITS = dict(max_accel=2.0, max_bank=math.radians(30.0))


def _listed(s):
    return s.replace(**{k: [v] * s.n for k, v in LIMITS.items()})


def _ring(n):
    ang = 2 * np.pi * np.arange(n) / n
    init = np.column_stack([300 * np.cos(ang), 300 * np.sin(ang), np.full(n, 12.0), ang])
    return encircle.Scenario(initial=init, formation=encircle.Formation.regular(n, delta=250.0),
                             target=encircle.ConstantVelocity(velocity=(10.0, 0.0)),
                             uav=encircle.UAVModel(**LIMITS), name=f"ring {n}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="alternated pairs (default 5)")
    ap.add_argument("--n", type=int, default=64, help="UAVs of the large-swarm run (default 64)")
    args = ap.parse_args(argv)
    cases = [("paper set A, dense, 150 s",
              encircle.paper_scenario("A", -0.1).replace(**LIMITS), dict(t_end=150.0)),
             (f"ring of {args.n}, large-swarm path, 20 s", _ring(args.n),
              dict(t_end=20.0, path="sparse"))]
    for name, s, kw in cases:
        m = _listed(s)
        a, b = encircle.simulate(s, **kw), encircle.simulate(m, **kw)  # compile, and check
        same = np.array_equal(a.positions, b.positions) and np.array_equal(a.inputs, b.inputs)
        times = {"scalar": [], "table": []}
        for _ in range(args.repeats):
            for key, sc in (("scalar", s), ("table", m)):
                t0 = time.perf_counter()
                encircle.simulate(sc, **kw)
                times[key].append(time.perf_counter() - t0)
        ts, tt = statistics.median(times["scalar"]), statistics.median(times["table"])
        print(f"{name}: scalar {ts * 1e3:.1f} ms, per-UAV table {tt * 1e3:.1f} ms, "
              f"ratio {tt / ts:.3f} (median of {args.repeats}; bit for bit: {same})")


if __name__ == "__main__":
    main()
