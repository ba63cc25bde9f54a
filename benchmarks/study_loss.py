"""Lost messages and the law's power under held messages: the steady offset behind a moving
target against the quasi-static balance of encircle.measure.linear_margin.

    python benchmarks/study_loss.py [--quick] [--out out/bench]

The paper's set A (four UAVs, 100 m square) behind a target at a constant 10 m/s, broadcasts
every 0.1 s, 0.2 s of latency, ``comm.hold = "hold"``:

1. The lag of the message in use, in broadcasts, against a Monte-Carlo of the comm model's
   own delivery draws (:func:`encircle.model.comm.delivered`), with and without jitter.
2. ``tau = 0``: the along-track offset (mean over the UAVs and the last 20 s of a 120 s
   run, then over seeds) against the exact sampled-hold offset at the ages that loss
   lengthens (:func:`encircle.measure.linear_margin.hold_offset` with ``loss``).
3. ``tau`` in {-0.2, -0.1, 0, 0.1, 0.2} by loss in {0, 0.3, 0.5}: the same offset (and
   over 50-400 s of 400 s runs, where the seeds' spread is smaller) against the quasi-static
   balance of the signed powers (:func:`encircle.measure.linear_margin.balance_offset`), the
   ages at their ``alpha1``-power means and at their plain means, and the fluctuation of
   the errors about their means.
4. The sign of the effect of ``tau`` follows the formation's ratio of neighbour weight to
   target weight, ``(1 - beta) / beta``: below 1 for the paper's square (``sigma = 10``),
   above 1 for ``sigma = 1``, where ``tau > 0`` should trail less.

Prints the tables and writes ``loss.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import encircle
from encircle.measure import linear_margin as lm
from encircle.model.comm import delivered
from encircle.model.targets import ConstantVelocity
from encircle.paper.scenarios import paper_scenario

V = (10.0, 0.0)
T, LAT = 0.1, 0.2


def scenario(tau, loss, seed=0, **extra):
    return paper_scenario("A", tau=tau, **{"comm.period": T, "comm.latency": LAT,
                                           "comm.loss": loss, "comm.seed": seed,
                                           "target": ConstantVelocity(V), **extra})


def along(tau, loss, seeds, t_end=120.0, window=20.0, swing=False, **extra):
    """Mean along-track offset over the UAVs and the last ``window`` s of a ``t_end`` run,
    per seed; with ``swing`` also the largest distance of a UAV's error from its mean over
    that window (the formation's fluctuation about its offset), the largest over the seeds."""
    out, sw = [], 0.0
    for seed in seeds:
        sc = scenario(tau, loss, seed, **extra)
        r = encircle.simulate(sc, t_end=t_end)
        P = np.asarray(sc.formation.offsets)
        e = r.positions[:, :-1, :] - P[None] - r.positions[:, -1:, :]
        w = e[r.t > t_end - window]
        out.append(w[:, :, 0].mean())
        sw = max(sw, float(np.linalg.norm(w - w.mean(axis=0), axis=-1).max()))
    return (np.array(out), sw) if swing else np.array(out)


def lags(loss, jitter, reads):
    out = []
    for i, j in ((0, 1), (1, 0), (2, 3), (3, 2)):
        for m in range(40, 40 + reads):
            k = m
            while not delivered(5, k, i, j, m, loss, jitter, T):
                k -= 1
            out.append(m - k)
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and draws")
    ap.add_argument("--out", default="out/bench")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seeds = range(2) if args.quick else range(5)

    print("loss  jitter  lag E K: formula  Monte-Carlo   mean age (s)")
    mc = []
    for jit in (0.0, 0.25):
        for p in (0.1, 0.3, 0.5, 0.7):
            K = lags(p, jit, 3000 if args.quick else 20000)
            f = lm.missed_reads(T, p, jit)
            mc.append((jit, p, f, K.mean()))
            print(f"{p:4.1f}  {jit:6.2f}  {f:15.3f}  {K.mean():11.3f}   "
                  f"{lm.expected_age(LAT, T, p, jit):.3f}")

    print(f"\ntau = 0, along-track offset (m), mean over {len(seeds)} seeds (min..max)")
    print("loss  mean age  simulated              linear at the mean ages")
    for p in (0.0, 0.1, 0.3, 0.5):
        s = along(0.0, p, seeds)
        want = lm.hold_offset(scenario(0.0, p), V, loss=p)[:, 0].mean()
        print(f"{p:4.1f}  {lm.expected_age(LAT, T, p):8.3f}  {s.mean():7.3f} "
              f"({s.min():.3f}..{s.max():.3f})  {want:8.3f}")

    taus = (-0.2, -0.1, 0.0, 0.1, 0.2)
    losses = (0.0, 0.3, 0.5)
    print("\nalong-track offset (m): 'simulated' over the last 20 s of 120 s runs (seeds' mean, "
          "min..max), 'long' over 50-400 s (seeds' mean); swing: the largest distance of a "
          "UAV's error from its mean over the last 20 s")
    print(" tau  loss  simulated (min..max)        long    balance, power-mean ages  "
          "balance, mean ages  linear (tau = 0)  swing")
    rows = []
    for tau in taus:
        for p in losses:
            s, sw = along(tau, p, seeds if p > 0 else [0], swing=True)
            lg = along(tau, p, seeds if p > 0 else [0], t_end=400.0, window=350.0).mean()
            sc = scenario(tau, p)
            bp = lm.balance_offset(sc, V, loss=p)[:, 0].mean()
            bm = lm.balance_offset(sc, V, loss=p, spread=False)[:, 0].mean()
            lin = lm.hold_offset(sc, V, loss=p)[:, 0].mean()
            rows.append((tau, p, s.mean(), s.min(), s.max(), bp, bm, lin, lg, sw))
            print(f"{tau:4.1f}  {p:4.1f}  {s.mean():7.3f} ({s.min():.3f}..{s.max():.3f})"
                  f"  {lg:7.3f}{'':10s}{bp:8.3f}{'':18s}{bm:8.3f}{'':10s}{lin:8.3f}"
                  f"{sw:7.2f}")

    print("\nsigma  (1 - beta) / beta   tau   simulated   balance  (loss 0.3)")
    sig_rows = []
    for sigma in (10.0, 1.0):
        _, beta = lm.formation_jacobi(scenario(0.0, 0.3, **{"graph.sigma": sigma}))
        for tau in (-0.2, 0.0, 0.2):
            s = along(tau, 0.3, seeds, **{"graph.sigma": sigma})
            b = lm.balance_offset(scenario(tau, 0.3, **{"graph.sigma": sigma}), V,
                                  loss=0.3)[:, 0].mean()
            sig_rows.append((sigma, tau, s.mean(), b))
            print(f"{sigma:5.1f}  {(1 - beta[0]) / beta[0]:17.3f}  {tau:4.1f}  "
                  f"{s.mean():10.3f}  {b:8.3f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
    pl = np.linspace(0.0, 0.75, 60)
    for jit, c in ((0.0, "C0"), (0.25, "C2")):
        a1.plot(pl, [lm.missed_reads(T, p, jit) for p in pl], "-", color=c,
                label=f"formula, jitter {jit:g} s")
        mm = np.array([m for m in mc if m[0] == jit])
        a1.plot(mm[:, 1], mm[:, 3], "o", color=c, label=f"Monte-Carlo, jitter {jit:g} s")
    a1.set_xlabel("loss probability per message")
    a1.set_ylabel("mean lag of the message in use (broadcasts)")
    a1.set_title(f"age = latency + period/2 + period x lag (period {T:g} s)", fontsize=9)
    a1.legend(frameon=False, fontsize=8)
    rows = np.array(rows)
    pl = np.linspace(0.0, 0.6, 40)
    ages = [lm.expected_age(LAT, T, p) for p in pl]
    for k, tau in enumerate(taus):
        c = f"C{k}"
        sc = scenario(tau, 0.0)
        a2.plot(ages, [-lm.balance_offset(sc, V, loss=p)[:, 0].mean() for p in pl], "-",
                color=c, label=f"tau = {tau:g}, balance")
        a2.plot(ages, [-lm.balance_offset(sc, V, loss=p, spread=False)[:, 0].mean()
                       for p in pl], ":", color=c)
        rr = rows[rows[:, 0] == tau]
        x = [lm.expected_age(LAT, T, p) for p in rr[:, 1]]
        a2.errorbar(x, -rr[:, 2], yerr=[rr[:, 2] - rr[:, 3], rr[:, 4] - rr[:, 2]], fmt="o",
                    color=c, capsize=3, ms=4)
        a2.plot(x, -rr[:, 8], "x", color=c, ms=7)
    a2.plot([], [], "k:", label="balance at the plain mean ages")
    a2.plot([], [], "ko", ms=4, label="simulated, last 20 s (seeds' range)")
    a2.plot([], [], "kx", ms=7, label="simulated, 50-400 s")
    for p in losses:
        a2.annotate(f"loss {p:g}", (lm.expected_age(LAT, T, p), 0.8), ha="center", fontsize=8,
                    color="0.4")
    a2.set_xlabel("mean age of the message in use (s)")
    a2.set_ylabel("trailing offset (m)")
    a2.set_ylim(0.7, None)
    a2.set_title(f"steady offset behind a 10 m/s target, latency {LAT:g} s, held messages",
                 fontsize=9)
    a2.legend(frameon=False, fontsize=7, ncol=2, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "loss.png", dpi=120)
    print(f"\nwrote {out / 'loss.png'} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
