"""Cost of the real-conditions models against the ideal run, measured in one process.

    python benchmarks/bench_conditions.py [--t-end 150]

CPU time (``time.process_time``, serial, best of 3: the machine is shared) of the paper's ten
runs (sets A and B x five tau) ideal, then with each condition switched on, and the ratio to
the ideal batch measured in the same run (per integrator). The full communication model
(broadcast every 0.1 s, latency 0.2 s, jitter 0.1 s, loss 20 %) should cost at most 2x the
ideal run (issue 10).
"""

from __future__ import annotations

import argparse
import time

import encircle
from encircle.engine.methods import RK4, Adaptive
from encircle.comm import Comm
from encircle.faults import Fault, Faults
from encircle.wind import Wind

FULL_COMM = Comm(period=0.1, latency=0.2, jitter=0.1, loss=0.2, seed=1)


def cpu(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=150.0)
    args = ap.parse_args(argv)
    T = args.t_end
    ideal = encircle.paper_scenarios()
    cases = [
        ("ideal (adaptive)", ideal, Adaptive()),
        ("constant wind [3, -2] m/s", [s.replace(wind=Wind(velocity=(3.0, -2.0))) for s in ideal],
         Adaptive()),
        ("wind + OU gusts (1 m/s, 2 s)", [s.replace(wind=Wind(velocity=(3.0, -2.0), gust_std=1.0))
                                          for s in ideal], Adaptive()),
        ("fractional observer riding", [s.replace(observer="fractional") for s in ideal],
         Adaptive()),
        ("comm: 0.1 s, latency 0.2, jitter 0.1, loss 0.2",
         [s.replace(comm=FULL_COMM) for s in ideal], Adaptive()),
        ("comm, extrapolated", [s.replace(comm=FULL_COMM.__class__(
            **{**FULL_COMM.values(), "hold": "extrapolate"})) for s in ideal], Adaptive()),
        ("faults: UAV 2 silent at 20 s, 3 drops at 40 s",
         [s.replace(faults=Faults(faults=(Fault(uav=2, t=20.0, kind="silent"),
                                          Fault(uav=3, t=40.0)), reslot="redistribute"))
          for s in ideal], Adaptive()),
        ("ideal (rk4 dt=0.01)", ideal, RK4()),
        ("observer in the loop, fractional (rk4)",
         [s.replace(observer="fractional", speed_source="observer") for s in ideal], RK4()),
        ("observer in the loop, linear (rk4)",
         [s.replace(observer="linear", speed_source="observer") for s in ideal], RK4()),
        ("comm: 0.1 s, latency 0.2, jitter 0.1, loss 0.2 (rk4)",
         [s.replace(comm=FULL_COMM) for s in ideal], RK4()),
        ("observer in the loop, linear (adaptive)",
         [s.replace(observer="linear", speed_source="observer") for s in ideal], Adaptive()),
    ]
    for _, scen, meth in cases:  # load the compiled kernels of every path
        encircle.simulate_many(scen[:1], t_end=1.0, method=meth, parallel=False)
    base = {}
    print(f"10 paper runs x {T:g} s, serial CPU seconds (best of 3)")
    print(f"{'case':52s} {'cpu s':>8s} {'x ideal':>8s} {'steps':>9s}")
    for name, scen, meth in cases:
        reps = 1 if "in the loop" in name and meth.name == "adaptive" else 3
        t, res = cpu(lambda: encircle.simulate_many(scen, t_end=T, method=meth, parallel=False),
                     reps)
        base.setdefault(meth.name, t)
        steps = sum(r.integrator["steps"] for r in res)
        print(f"{name:52s} {t:8.3f} {t / base[meth.name]:8.2f} {steps:9d}")


if __name__ == "__main__":
    main()
