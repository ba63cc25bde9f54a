"""Cost of the real-conditions models against the ideal run, measured in one process.

    python benchmarks/bench_conditions.py [--t-end 150] [--swarm-n 1024 4096]
                                          [--swarm-t-end 100] [--no-paper] [--no-swarm]
                                          [--swarm-case observer ...]

CPU time (``time.process_time``, serial, best of 3: the machine is shared) of the paper's ten
runs (sets A and B x five tau) ideal, then with each condition switched on, and the ratio to
the ideal batch measured in the same run (per integrator). The full communication model
(broadcast every 0.1 s, latency 0.2 s, jitter 0.1 s, loss 20 %) should cost at most 2x the
ideal run (issue 10).

Then the large-swarm path (issue 28): ``examples/lattice-1024.toml`` (a hexagonal-lattice
disc, 100 s adaptive) with ``n`` UAVs, ideal and under each condition, one run each (CPU
seconds, once: a 4096-UAV run takes minutes), beside the ideal run of the same ``n`` measured
in the same process, and the growth exponent of each case's cost from one ``n`` to the next
(``log(t2 / t1) / log(n2 / n1)``). Messages every 0.1 s with 0.2 s latency and 20 % loss
should cost at most 3x the ideal run, wind alone at most 2x. The final error is the largest
formation error of the UAVs still flying at the end; steps, evaluations and the steps with an arrival on a
speed bound (handled inside the step on this path, :mod:`encircle.engine.speed_bound`) say
where the time went. ``--swarm-case`` keeps the cases whose name contains one of its words
(the ideal run, the baseline, always runs).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

import encircle
from encircle.io.scenario_file import load_scenario
from encircle.model.integrator import RK4, Adaptive
from encircle.model.comm import Comm
from encircle.model.faults import Fault, Faults
from encircle.model.wind import Wind

FULL_COMM = Comm(period=0.1, latency=0.2, jitter=0.1, loss=0.2, seed=1)
LATTICE = Path(__file__).resolve().parents[1] / "examples" / "lattice-1024.toml"


def cpu(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def early(s, t: float):
    """``s`` with its faults struck by ``t`` at the latest: a warm-up's short run must hold
    them (a fault after the horizon is an error)."""
    if not s.faults:
        return s
    return s.replace(faults=Faults(faults=tuple(Fault(uav=f.uav, t=min(f.t, t), kind=f.kind)
                                                for f in s.faults.faults),
                                   reslot=s.faults.reslot))


def swarm_cases(n: int, t_end: float):
    """The large-swarm cases ``(name, scenario, its warm-up scenario)`` and the lattice's
    spec."""
    spec = load_scenario(LATTICE, [f"initial.n={n}"])
    s = spec.scenario
    rng = np.random.default_rng(0)
    k = max(1, n // 20)  # 5 % of the UAVs fail, at random times in [0.2, 0.6] t_end, mixed kinds
    failing = Faults(faults=tuple(Fault(uav=int(u), t=float(t), kind=str(kind)) for u, t, kind
                                  in zip(rng.choice(n, k, replace=False) + 1,
                                         rng.uniform(0.2 * t_end, 0.6 * t_end, k),
                                         rng.choice(["drop", "silent", "stuck"], k))),
                     reslot="redistribute")
    cases = [
        ("ideal", s),
        ("wind [3, -2] m/s (target <= 2x)", s.replace(wind=Wind(velocity=(3.0, -2.0)))),
        ("wind + OU gusts (1 m/s, 2 s)", s.replace(wind=Wind(velocity=(3.0, -2.0),
                                                               gust_std=1.0))),
        ("comm 0.1 s, latency 0.2, loss 0.2 (<= 3x)",
         s.replace(comm=Comm(period=0.1, latency=0.2, loss=0.2, seed=1))),
        ("5 % failing (drop/silent/stuck), re-slotted", s.replace(faults=failing)),
        ("observer in the loop, linear", s.replace(observer="linear", speed_source="observer")),
    ]
    return [(name, sc, early(sc, 0.1)) for name, sc in cases], spec


def bench_swarm(ns, t_end, only=()):
    """The large-swarm cases at each ``n`` (module docstring), those whose name contains a
    word of ``only`` if given (and the ideal run)."""
    def chosen(n):
        cases, spec = swarm_cases(n, t_end)
        return [c for k, c in enumerate(cases)
                if k == 0 or not only or any(w in c[0] for w in only)], spec

    cost: dict = {}
    print(f"\nlarge-swarm path: examples/lattice-1024.toml with n UAVs, {t_end:g} s adaptive, "
          "serial CPU seconds (one run each)")
    print(f"{'n':>5s} {'case':46s} {'cpu s':>8s} {'x ideal':>8s} {'steps':>7s} {'rhs':>7s} "
          f"{'bound':>6s} {'final err m':>11s}")
    for n in ns:
        cases, spec = chosen(n)
        kw = dict(method=spec.integrator, t_sample=spec.t_sample, parallel=False)
        for _, _, warm in cases:  # load (or compile) every kernel first
            encircle.simulate(warm, t_end=0.5, **kw)
        base = None
        for name, sc, _ in cases:
            t0 = time.process_time()
            r = encircle.simulate(sc, t_end=t_end, **kw)
            t = time.process_time() - t0
            base = t if base is None else base
            cost[(n, name)] = t
            info = r.integrator
            err = float(np.nanmax(r.formation_error[-1]))
            print(f"{n:5d} {name:46s} {t:8.2f} {t / base:8.2f} {info['steps']:7d} "
                  f"{info['rhs_evaluations']:7d} {info['bound_events']:6d} {err:11.3g}",
                  flush=True)
    if len(ns) > 1:
        print("\ngrowth exponent of the cost, log(t2 / t1) / log(n2 / n1)")
        names = [name for name, _, _ in chosen(ns[0])[0]]
        for a, b in zip(ns, ns[1:]):
            for name in names:
                e = math.log(cost[(b, name)] / cost[(a, name)]) / math.log(b / a)
                print(f"  n {a} -> {b}  {name:46s} {e:6.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=150.0)
    ap.add_argument("--swarm-n", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--swarm-t-end", type=float, default=100.0)
    ap.add_argument("--no-paper", action="store_true", help="skip the paper's ten runs")
    ap.add_argument("--no-swarm", action="store_true", help="skip the large-swarm cases")
    ap.add_argument("--swarm-case", nargs="+", default=(),
                    help="only the large-swarm cases whose name contains one of these words")
    args = ap.parse_args(argv)
    if not args.no_paper:
        bench_paper(args.t_end)
    if not args.no_swarm:
        bench_swarm(sorted(args.swarm_n), args.swarm_t_end, tuple(args.swarm_case))


def bench_paper(T):
    """The paper's ten runs under each condition (module docstring)."""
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
         [s.replace(faults=Faults(faults=(Fault(uav=2, t=min(20.0, 0.4 * T), kind="silent"),
                                          Fault(uav=3, t=min(40.0, 0.8 * T))),
                                  reslot="redistribute"))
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
        ("observer in the loop, fractional (adaptive)",
         [s.replace(observer="fractional", speed_source="observer") for s in ideal], Adaptive()),
    ]
    for _, scen, meth in cases:  # load the compiled kernels of every path
        encircle.simulate_many([early(scen[0], 0.5)], t_end=1.0, method=meth, parallel=False)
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
