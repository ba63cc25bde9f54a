"""Why the "previous" neighbour-acceleration mode fails for large, well-connected swarms, and
how m rounds of neighbour-to-neighbour messages converge to the exact mode.

    python benchmarks/study_rounds.py [--quick]

1. The Jacobi iteration matrix ``J = D^-1 A`` of the exact solve (``d_i p''_i - sum_j a_ij
   p''_j = a_it p''_t + c_i``, NOTES.md decision 3) at the final formation: its spectral
   radius against n. "previous" is one sweep of ``x <- J x + D^-1 b`` per memory refresh,
   i.e. a first-order lag of time constant ``T = -h / ln rho(J)`` between the law and the
   acceleration it applies (``h``: the refresh interval; under continuous control the
   engine refreshes at every integrator step). On the common mode (``J 1 = (1 - beta) 1``,
   ``beta = a_it / d_i``) the error obeys ``T e''' + e'' + k2 e' + k1 e = 0``, stable
   (Routh-Hurwitz) only if ``T < k2 / k1``: the refresh step must be below
   ``h* = -ln(rho) k2 / k1``. ``rho`` grows towards 1 with n when the range covers the swarm
   (``d_i`` grows like n, ``a_it`` does not), so ``h*`` shrinks like 1/n.
2. The current engine in "previous" mode, the paper's law (``tau = -0.1``), regular
   n-gon of radius 100 m, 100 s: adaptive steps (the default) against RK4 at several ``dt``.
3. The m-round mode (``MODE_ROUNDS``: ``m`` Jacobi sweeps per refresh from the previous
   accelerations; ``rho`` becomes ``rho^m``): the static error against the exact solve, and
   the closed loop's final formation error against n and m.
4. Rounds needed against n, Jacobi (``"rounds"``) against Chebyshev semi-iteration
   (``"chebyshev"``, its bound the planned formation's ``rho``): on the lattice scenario of
   ``examples/lattice-1024.toml`` at a 10 Hz control update (``sample_period = 0.1``), the
   smallest power of two m whose run settles within 1 m no later than 10 % after the exact
   mode's own run (same update rate). Prints the exact mode's time beside each, the
   Chebyshev bound used and the fitted growth exponents; ``--needed-only`` runs this alone,
   ``--ns`` picks the sizes (default 64 256 1024 4096: minutes of computing).
5. ``--calibrate``: whether ``rounds_tol`` (the residual after the rounds above which a law
   update counts in ``Result.integrator["rounds_short"]``) warns of the runs of 4 that
   fall short: for each m, the verdict of 4 beside the fraction of the control updates
   counted short, for several ``rounds_floor`` (``--ns``, default 64 256).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import encircle
from encircle.model.laws import FractionalPower
from encircle.engine.neighbours import NeighbourList
from encircle.engine.sparse_law import MODE_EXACT, MODE_ROUNDS, new_work, sparse_control_law
from encircle.engine.rhs import target_at
from encircle.run.simulation import _pack_params
from encircle.model.targets import tabulate

sys.path.insert(0, str(Path(__file__).parent))
from bench_swarm import run_sparse  # noqa: E402

NOPRE, NOAGG = np.zeros((0, 0)), np.zeros(0, dtype=np.int64)


def polygon_scenario(n: int, mode: str = "exact", seed: int = 0, delta: float = 100.0):
    """Regular n-gon of radius ``delta`` around the paper's target, W3-like starts."""
    rng = np.random.default_rng(seed)
    f = encircle.Formation.regular(n, delta)
    xy = f.offsets + rng.uniform(-30.0, 30.0, (n, 2))
    init = np.column_stack([xy, rng.uniform(8.0, 12.0, n), rng.uniform(-0.3, 0.3, n)])
    return encircle.Scenario(initial=init, formation=f,
                             controller=encircle.Controller(tau=-0.1, neighbour_accel=mode))


def jacobi_radius(offsets, R=300.0, sigma=10.0):
    """``rho(D^-1 A)`` and ``min beta_i = a_it / d_i`` at the formation (target at 0)."""
    from encircle.model.graph import weights

    P = np.vstack([offsets, [[0.0, 0.0]]])
    A = weights(P, R, sigma)
    n = offsets.shape[0]
    d = A[:n].sum(axis=1)
    J = A[:n, :n] / d[:, None]
    return float(np.max(np.abs(np.linalg.eigvals(J)))), float(np.min(A[:n, n] / d))


def final_error(r, s):
    e = r.positions[-1, :-1] - r.positions[-1, -1] - s.formation.offsets
    return float(np.hypot(e[:, 0], e[:, 1]).max())


#: the needed-rounds study's settings (section 4)
NEEDED = dict(t_end=20.0, t_sample=0.25, rtol=1e-6, atol=1e-6)
NEEDED_PERIOD = 0.1  # s: a 10 Hz control update
NEEDED_SLACK = 1.1   # "within the exact mode's time": settled no later than 10 % after it
NEEDED_MAX_M = 8192
#: where the searches of a size start when it is the first one asked for (a smaller size's
#: answer, measured: a size alone needs no rerun of the smaller ones)
START = {1024: (32, 8), 4096: (512, 32)}


def _settled(r, threshold=1.0):
    from encircle.outputs.report.beyond import settled_time

    return settled_time(r, threshold)


def rounds_needed(n, mode, t_exact, start=1, threshold=1.0, max_m=NEEDED_MAX_M):
    """The smallest power of two ``m >= start`` whose ``mode`` run of the lattice scenario
    settles by ``NEEDED_SLACK * t_exact`` (None beyond ``max_m``), and its run's time and
    ``rounds_short`` count: searched upwards from ``start`` (the previous size's answer),
    then downwards while the smaller one still makes it."""
    from encircle.outputs.report.beyond import lattice_scenario

    def ok(m):
        s = lattice_scenario(n, 0, mode, m).replace(sample_period=NEEDED_PERIOD)
        r = encircle.simulate(s, **NEEDED)
        tc = _settled(r, threshold)
        return (np.isfinite(tc) and tc <= NEEDED_SLACK * t_exact), tc, r

    m = max(1, int(start))
    good, tc, r = ok(m)
    while not good and m < max_m:
        m *= 2
        good, tc, r = ok(m)
    if not good:
        return None, float("nan"), None
    while m > 1:
        g2, tc2, r2 = ok(m // 2)
        if not g2:
            break
        m, tc, r = m // 2, tc2, r2
    return m, tc, r.integrator.get("rounds_short")


def needed_study(ns, threshold=1.0):
    """Section 4: rows ``(n, rho, t_exact, m_jacobi, t_jacobi, m_cheb, t_cheb)``, ``rho`` the
    planned formation's (the Chebyshev mode caps it at ``1 / cosh(2 / m)``)."""
    from encircle.model.rounds_bound import planned_jacobi_radius
    from encircle.outputs.report.beyond import lattice_scenario

    print("\n4. Rounds needed for formation within the exact mode's time (lattice W3, "
          f"tau = -0.1, {NEEDED_PERIOD:g} s control update, settled within {threshold:g} m "
          f"by {NEEDED_SLACK:g} x the exact mode's time)")
    print(f"{'n':>6s} {'rho':>10s} {'1-rho':>9s} {'t_exact':>8s} {'m_jacobi':>9s} {'t':>6s}"
          f" {'short':>6s} {'m_cheb':>7s} {'t':>6s} {'short':>6s} {'seconds':>8s}")
    rows = []
    mj, mc = START.get(ns[0], (1, 1))
    for n in ns:
        t0 = time.perf_counter()
        se = lattice_scenario(n).replace(sample_period=NEEDED_PERIOD)
        t_ex = _settled(encircle.simulate(se, **NEEDED), threshold)
        sc = lattice_scenario(n, 0, "chebyshev", 1)
        rho = planned_jacobi_radius(sc.formation.offsets, sc.graph.R, sc.graph.sigma)
        mj_, tj, sj = rounds_needed(n, "rounds", t_ex, mj, threshold)
        mc_, tcb, sc = rounds_needed(n, "chebyshev", t_ex, mc, threshold)
        mj, mc = mj_ or mj, mc_ or mc
        rows.append((n, rho, t_ex, mj_, tj, mc_, tcb))
        fmt = lambda m, w: f"{m:>{w}d}" if m else f"{'>' + str(NEEDED_MAX_M):>{w}s}"  # noqa: E731
        print(f"{n:6d} {rho:10.7f} {1 - rho:9.2e} {t_ex:8.2f} {fmt(mj_, 9)} {tj:6.2f} {sj!s:>6s}"
              f" {fmt(mc_, 7)} {tcb:6.2f} {sc!s:>6s} {time.perf_counter() - t0:8.1f}",
              flush=True)
    nn = np.array([r[0] for r in rows], float)
    for k, name in ((3, "Jacobi"), (5, "Chebyshev")):
        m = np.array([r[k] or np.nan for r in rows], float)
        ok = np.isfinite(m)
        if ok.sum() >= 2:
            slope = np.polyfit(np.log(nn[ok]), np.log(m[ok]), 1)[0]
            print(f"   {name}: rounds needed grow like n^{slope:.2f}")
    return rows


#: the least demands (``rounds_floor``, m/s^2) the calibration (section 5) measures the
#: residual against, at the default ``rounds_tol``
CALIBRATE_FLOORS = (0.0, 0.1, 0.5, 1.0, 2.0)


def calibrate_study(ns, floors=CALIBRATE_FLOORS, threshold=1.0):
    """Section 5: is ``rounds_short`` a fair alarm for "too few rounds"? For each size, mode
    and ``m`` (powers of two from 1 to twice the rounds needed), the run of section 4's
    lattice scenario and whether it settles by ``NEEDED_SLACK`` x the exact mode's time
    (the verdict ``rounds_short`` is meant to warn of), beside the fraction of its control
    updates counted short at the default ``rounds_tol`` for each ``rounds_floor`` of
    ``floors``. The count changes no state, so each level is one more run of the same
    states. Rows ``(n, mode, m, settled_time, ok, {floor: fraction short})``."""
    from encircle.outputs.report.beyond import lattice_scenario

    print("\n5. rounds_short against the verdict (lattice W3, tau = -0.1, "
          f"{NEEDED_PERIOD:g} s control update): fraction of the control updates counted short"
          " at rounds_tol = 1e-2, by rounds_floor (m/s^2)")
    print(f"{'n':>6s} {'mode':>10s} {'m':>5s} {'t':>7s} {'ok':>4s} "
          + " ".join(f"{format(f, 'g'):>8s}" for f in floors))
    rows = []
    for n in ns:
        se = lattice_scenario(n).replace(sample_period=NEEDED_PERIOD)
        t_ex = _settled(encircle.simulate(se, **NEEDED), threshold)
        for mode in ("rounds", "chebyshev"):
            m, top = 1, None
            while m <= NEEDED_MAX_M and (top is None or m <= top):
                s = lattice_scenario(n, 0, mode, m).replace(sample_period=NEEDED_PERIOD)
                frac = {}
                updates = NEEDED["t_end"] / NEEDED_PERIOD + 1
                for f in floors:
                    r = encircle.simulate(s.replace(**{"controller.rounds_floor": f}), **NEEDED)
                    frac[f] = r.integrator["rounds_short"] / updates
                tc = _settled(r, threshold)
                ok = bool(np.isfinite(tc) and tc <= NEEDED_SLACK * t_ex)
                if ok and top is None:
                    top = 2 * m
                rows.append((n, mode, m, tc, ok, frac))
                print(f"{n:6d} {mode:>10s} {m:5d} {tc:7.2f} {'yes' if ok else 'no':>4s} "
                      + " ".join(f"{frac[f]:8.3f}" for f in floors), flush=True)
                m *= 2
    bad = [r for r in rows if not r[4]]
    good = [r for r in rows if r[4]]
    for f in floors:
        print(f"   rounds_floor {f:g}: of {len(bad)} runs that miss, the fewest short: "
              f"{min(r[5][f] for r in bad):.3f}; of {len(good)} that settle, the most: "
              f"{max(r[5][f] for r in good):.3f}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--needed-only", action="store_true",
                    help="only section 4 (rounds needed against n)")
    ap.add_argument("--ns", type=int, nargs="+", default=None,
                    help="swarm sizes of section 4 (default 64 256 1024 4096)")
    ap.add_argument("--calibrate", action="store_true",
                    help="only section 5 (rounds_short against the verdict; --ns, default 64 256)")
    args = ap.parse_args(argv)
    if args.calibrate:
        calibrate_study(args.ns or [64, 256])
        return
    if args.needed_only:
        needed_study(args.ns or ([64, 256] if args.quick else [64, 256, 1024, 4096]))
        return
    k1, k2 = 1.0, 1.6
    ns = [4, 8, 16, 32, 64] if not args.quick else [4, 16, 32]

    print("1. Jacobi iteration matrix J = D^-1 A of the exact solve at the formation "
          "(R = 300 m, sigma = 10)")
    print(f"{'formation':>22s} {'n':>5s} {'rho(J)':>9s} {'beta_min':>9s} {'h* (s)':>8s}"
          f" {'m for h=0.05':>13s}")
    for name, make in (("n-gon, radius 100 m", lambda n: encircle.Formation.regular(n, 100.0)),
                       ("lattice, spacing 120 m", lambda n: encircle.Formation.lattice(n, 120.0))):
        for n in ns + ([256, 1024] if "lattice" in name and not args.quick else []):
            rho, beta = jacobi_radius(make(n).offsets)
            hstar = -np.log(rho) * k2 / k1
            m_needed = max(1, int(np.ceil(0.05 / hstar)))  # rho^m: h* grows m-fold
            print(f"{name:>22s} {n:5d} {rho:9.5f} {beta:9.5f} {hstar:8.4f} {m_needed:13d}")

    print("\n2. The current engine, 'previous' mode, n-gon radius 100 m, tau = -0.1, 100 s: "
          "final formation error (m)")
    dts = [0.01, 0.05, 0.1, 0.2]
    print(f"{'n':>4s} {'adaptive':>10s} {'(mean h)':>9s} " + " ".join(f"{'rk4 ' + str(d):>10s}" for d in dts)
          + f" {'exact':>10s}")
    for n in ns:
        s = polygon_scenario(n, "previous")
        r = encircle.simulate(s, t_end=100.0)
        row = [final_error(r, s), 100.0 / max(r.integrator["steps"], 1)]
        for dt in dts:
            row.append(final_error(encircle.simulate(s, t_end=100.0, method="rk4", dt=dt), s))
        se = polygon_scenario(n, "exact")
        row.append(final_error(encircle.simulate(se, t_end=100.0), se))
        print(f"{n:4d} {row[0]:10.3g} {row[1]:9.3f} " + " ".join(f"{v:10.3g}" for v in row[2:]),
              flush=True)

    print("\n3a. m rounds against the exact solve at a fixed state (n-gon, n = 32, memory = 0):"
          " max |p''_m - p''_exact| (m/s^2)")
    n = 32
    s = polygon_scenario(n, "exact", seed=3)
    y = np.ascontiguousarray(s.initial)
    par = _pack_params(s, 0.01)
    tgt = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.2])
    lp = FractionalPower(tau=-0.1, k1=k1, k2=k2).pack()
    nl = NeighbourList(n, 300.0, 10.0)
    nl.rebuild(y)

    def law(mode, m):
        u, acc = np.zeros((n, 2)), np.zeros((n, 2))
        sparse_control_law(y, par, np.ascontiguousarray(s.formation.offsets), tgt, FractionalPower.code(), lp,
                           nl.nbr, nl.cnt, 300.0, 10.0, 0.0, mode, np.zeros((n, 2)),
                           np.zeros((n, 2)), 1e-14, 10000, m, u, acc,
                           np.zeros(n + 1, dtype=np.int64), nl.wgt, nl.tw, np.zeros(n),
                           new_work(n), NOAGG, NOPRE, 0)
        return acc

    ex = law(MODE_EXACT, 1)
    rho, _ = jacobi_radius(s.formation.offsets)
    print(f"{'m':>6s} {'error':>10s} {'rho^m * error(0)':>17s}")
    e0 = np.abs(ex).max()
    for m in (1, 2, 4, 8, 16, 32, 64, 128, 256):
        print(f"{m:6d} {np.abs(law(MODE_ROUNDS, m) - ex).max():10.3e} {rho ** m * e0:17.3e}")

    print("\n3b. Closed loop (standalone RK4 over the sparse law, memory refreshed every step),"
          " n-gon radius 100 m, tau = -0.1, 100 s: final formation error (m)")
    ms = [1, 2, 4, 8, 16, 32]
    for dt in (0.01, 0.05):
        print(f"  dt = {dt}")
        print(f"{'n':>6s} " + " ".join(f"{'m=' + str(m):>9s}" for m in ms) + f" {'exact':>9s}"
              f" {'seconds':>8s}")
        for n in ns:
            s = polygon_scenario(n)
            tgt_end = np.zeros(6)
            target_at(100.0, tabulate(s.target, 100.1, 0.01), 0.01, tgt_end)
            tgt_end = tgt_end[:2]
            t0 = time.perf_counter()
            errs = []
            for m in ms + [0]:
                mode = MODE_EXACT if m == 0 else MODE_ROUNDS
                y, _, _ = run_sparse(s, 1e-10, t_end=100.0, mode=mode, m_rounds=max(m, 1),
                                     dt=dt, two_level=False)
                e = y[:, :2] - tgt_end - s.formation.offsets
                err = float(np.hypot(e[:, 0], e[:, 1]).max())
                errs.append(err if np.isfinite(err) else np.inf)
            print(f"{n:6d} " + " ".join(f"{v:9.3g}" for v in errs)
                  + f" {time.perf_counter() - t0:8.1f}", flush=True)

    needed_study(args.ns or ([64, 256] if args.quick else [64, 256, 1024, 4096]))


if __name__ == "__main__":
    main()
