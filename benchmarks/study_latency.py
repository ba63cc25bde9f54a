"""Why latency costs a steady offset under held messages and stability under extrapolated
ones: the linearised loop at tau = 0 (encircle.measure.linear_margin) against simulations.

    python benchmarks/study_latency.py [--quick] [--out out/bench]

The paper's set A at ``tau = 0`` (four UAVs, 100 m square), broadcasts every ``period`` s,
the target at a constant 10 m/s (so the extrapolation follows it without error and the
offset has its steady value):

1. Onset of instability under ``comm.hold = "extrapolate"``, for several periods: the
   linear onset (the mean age ``latency + period / 2`` at which the extrapolated loop loses
   stability, minus ``period / 2``) against the simulated one, the least latency at which
   the formation error over the last 20 s of a 100 s run is above 1 m and above half of its
   value at 40-60 s (bisection to 0.01 s). Under ``"hold"`` the linear loop is stable at
   every latency: the runs are checked at the largest latency swept.
2. Offset under ``"hold"``: the along-track offset of each UAV, its mean over the last
   20 s of a 120 s run, against the exact sampled-hold formula and its zero-order-hold
   approximation (:func:`encircle.measure.linear_margin.hold_offset`).

Prints both tables and writes ``latency.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import encircle
from encircle.measure import linear_margin as lm
from encircle.model.targets import ConstantVelocity
from encircle.paper.scenarios import paper_scenario

V = (10.0, 0.0)
K1, K2 = 1.0, 1.6


def scenario(period, latency, hold):
    return paper_scenario("A", tau=0.0, **{"comm.period": period, "comm.latency": latency,
                                           "comm.hold": hold, "target": ConstantVelocity(V)})


def unstable(period, latency, hold="extrapolate", t_end=100.0):
    sc = scenario(period, round(latency, 4), hold)
    r = encircle.simulate(sc, t_end=t_end)
    early, late = swing(r, sc, (t_end - 40.0, t_end - 20.0)), swing(r, sc, (t_end - 20.0, t_end))
    return bool(late > 0.5 or (late > 0.01 and late > 0.9 * early)) or not np.isfinite(late)


def swing(r, sc, window):
    """The largest distance of a UAV's error vector from its mean over ``window`` (m): an
    oscillation, blind to a steady offset."""
    P = np.asarray(sc.formation.offsets)
    w = (r.t > window[0]) & (r.t <= window[1])
    e = r.positions[w, :-1, :] - P[None] - r.positions[w, -1:, :]
    return float(np.linalg.norm(e - e.mean(axis=0), axis=-1).max())


def simulated_onset(period, lo=0.0, hi=2.0, tol=0.01):
    if not unstable(period, hi):
        return np.inf
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not unstable(period, mid) else (lo, mid)
    return 0.5 * (lo + hi)


def offsets(period, latency):
    sc = scenario(period, latency, "hold")
    r = encircle.simulate(sc, t_end=120.0)
    P = np.asarray(sc.formation.offsets)
    e = r.positions[:, :-1, :] - P[None] - r.positions[:, -1:, :]
    return e[r.t > 100.0].mean(axis=0)[:, 0], sc


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer periods and latencies")
    ap.add_argument("--out", default="out/bench")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    lams = lm.mode_gains(scenario(0.1, 0.0, "hold"))
    age = lm.onset_age(K1, K2, lams, extrapolate=True)
    print(f"J's eigenvalues at the formation: {np.round(lams, 4)}")
    print(f"held messages: linear delay margin {lm.onset_age(K1, K2, lams)} "
          "(the loop is -lambda, |lambda| < 1)")
    print(f"extrapolated messages: linear onset at the mean age {age:.3f} s "
          f"(closed form {min(lm.neutral_onset_age(K1, K2, x) for x in lams):.3f} s)")
    print(f"reference loop (k2 s + k1) / s^2 with a delay: margin "
          f"{lm.second_order_delay_margin(K1, K2):.4f} s closed form, "
          f"{lm.delay_margin(lm.second_order_loop(K1, K2)):.4f} s python-control")

    periods = [0.05, 0.2] if args.quick else [0.02, 0.05, 0.1, 0.2, 0.4]
    print("\nperiod  linear onset  simulated onset  (latency, s; extrapolate)")
    onsets = []
    for T in periods:
        sim = simulated_onset(T)
        onsets.append((T, age - T / 2.0, sim))
        print(f"{T:6.2f}  {age - T / 2.0:12.3f}  {sim:15.3f}")
    hmax = 3.0
    held = [unstable(T, hmax, "hold", t_end=100.0) for T in periods]
    print(f"held messages at latency {hmax} s: unstable in {sum(held)} of {len(held)} periods")

    lats = [0.0, 0.5, 1.0, 2.0] if args.quick else [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0]
    print("\nperiod latency  simulated along-track offset (mean; min..max over UAVs)  "
          "exact  ZOH mean age")
    rows = []
    for T in (0.1, 0.5):
        for L in lats:
            m, sc = offsets(T, L)
            ex = lm.hold_offset(sc, V)[:, 0].mean()
            zoh = lm.hold_offset(sc, V, exact=False)[:, 0].mean()
            rows.append((T, L, m.mean(), m.min(), m.max(), ex, zoh))
            print(f"{T:6.2f} {L:7.2f}  {m.mean():8.3f} ({m.min():.3f}..{m.max():.3f})"
                  f"{'':22s}{ex:8.3f}  {zoh:8.3f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    T = np.array([o[0] for o in onsets])
    Tl = np.linspace(0.0, max(T) * 1.05, 50)
    a1.plot(Tl, age - Tl / 2.0, "-", color="C0", label="linear, mean age L + T/2")
    a1.plot(Tl, age - Tl, "--", color="C0", label="linear, oldest age L + T")
    a1.plot(T, [o[2] for o in onsets], "o", color="C3", label="simulated onset")
    a1.set_xlabel("broadcast period T (s)")
    a1.set_ylabel("latency at the onset (s)")
    a1.set_title("extrapolated messages: onset of instability")
    a1.legend(frameon=False)
    for k, (Tp, c) in enumerate(((0.1, "C0"), (0.5, "C2"))):
        rr = np.array([r for r in rows if r[0] == Tp])
        a2.errorbar(rr[:, 1], -rr[:, 2], yerr=[rr[:, 4] - rr[:, 2], rr[:, 2] - rr[:, 3]],
                    fmt="o", color=c, capsize=3, label=f"simulated, T = {Tp:g} s")
        a2.plot(rr[:, 1], -rr[:, 5], "-", color=c, label=f"linear, exact hold, T = {Tp:g} s")
        a2.plot(rr[:, 1], -rr[:, 6], ":", color=c, label=f"linear, mean age, T = {Tp:g} s")
    a2.set_xlabel("latency (s)")
    a2.set_ylabel("trailing offset (m)")
    a2.set_title("held messages: steady offset behind a 10 m/s target")
    a2.legend(frameon=False, fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "latency.png", dpi=120)
    print(f"\nwrote {out / 'latency.png'} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
