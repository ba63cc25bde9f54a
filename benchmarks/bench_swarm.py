"""W3: swarms of n = 4 ... 4096 UAVs on a hexagonal-lattice disc, the sparse (neighbour-list,
conjugate-gradient) control law against the current dense engine, measured in one run.

    python benchmarks/bench_swarm.py [--quick] [--max-n 4096] [--dense-max-n 512]

Scenario (issue 9, W3): ``Formation.lattice(n, 120 m)`` around the paper's target,
``R = 300 m``, ``sigma = 10``, ``tau = -0.1``, ``k1 = 1``, ``k2 = 1.6``, exact neighbour
accelerations; UAVs start at their slot + U(-30, 30) m, speed 10 +- 2 m/s, heading
U(-0.3, 0.3) rad; classical RK4, ``dt = 0.01 s``, 2 s of flight (800 right-hand-side
evaluations). The sparse path runs a minimal compiled RK4 loop over
:func:`encircle.engine.sparse_law.sparse_control_law` (serial; neighbour lists with a
20 m skin; CG with the two-level preconditioner of :mod:`encircle.numerics.preconditioner`,
refactored at list rebuilds, warm-started by extrapolating the last two solves, relative
tolerance ``--tol``); the dense path is
``encircle.simulate(..., method="rk4")``, with output only at 0 and 2 s (so its per-sample
dense ``lambda_2`` costs two eigendecompositions, not more).

Prints per n: total and per-evaluation time of each path, CG iterations per evaluation,
the sparse path's working memory (its arrays) and the process's peak RSS, the largest
position difference between the two paths where both ran, and the cost-growth exponent
between the two largest n.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
from numba import njit

import encircle
from encircle.engine import layout as L
from encircle.engine.connectivity import lambda2_positions
from encircle.engine.neighbours import NeighbourList, build_lists, max_displacement
from encircle.numerics.preconditioner import build_two_level
from encircle.engine.rhs import target_at
from encircle.model.limits import DENSE_MAX_N
from encircle.engine.sparse_law import (
    MODE_EXACT,
    MODE_PREVIOUS,
    MODE_ROUNDS,
    new_work,
    sparse_control_law,
    warm_guess,
    warm_store,
    WarmStart,
)
from encircle.model.graph import laplacian, weights
from encircle.run.simulation import _pack_params
from encircle.model.targets import tabulate

DT, T_END = 0.01, 2.0
SKIN = 20.0


def w3_scenario(n: int, seed: int = 0) -> encircle.Scenario:
    """The W3 scenario with ``n`` UAVs (module docstring)."""
    rng = np.random.default_rng(seed)
    form = encircle.Formation.lattice(n, 120.0)
    xy = form.offsets + rng.uniform(-30.0, 30.0, (n, 2))
    init = np.column_stack([xy, rng.uniform(8.0, 12.0, n), rng.uniform(-0.3, 0.3, n)])
    return encircle.Scenario(initial=init, formation=form,
                             graph=encircle.Graph(R=300.0, sigma=10.0),
                             controller=encircle.Controller(tau=-0.1, k1=1.0, k2=1.6))


@njit(cache=True)
def _stage(t, y, par, offsets, ttab, pair, lp, nbr, cnt, ref, R, sigma, skin, tol, maxiter,
           u, acc, rooted, wgt, tw, wsum, work, guess, acc_mem, tgt, dy, stats, parallel, warm,
           hist, th, agg, Lc, bw, mode, m_rounds):
    """One right-hand-side evaluation ``dy = f(t, y)``, rebuilding the lists when some UAV
    moved more than ``skin / 2``. Returns 0, 1 on list overflow (the caller grows it), 2
    after a rebuild (the caller refreshes the preconditioner)."""
    n = y.shape[0]
    status = 0
    if max_displacement(y, ref) > 0.5 * skin:
        mx = build_lists(y, R + skin, nbr, cnt)
        stats[2] += 1
        if mx > nbr.shape[1]:
            return 1
        for i in range(n):
            ref[i, 0] = y[i, 0]
            ref[i, 1] = y[i, 1]
        status = 2
    target_at(t, ttab, par[L.TAB_H], tgt)
    if warm:
        warm_guess(t, hist, th, guess)
    its, rel = sparse_control_law(y, par, offsets, tgt, pair, lp, nbr, cnt, R, sigma, 0.0,
                                  mode, acc_mem, guess, tol, maxiter, m_rounds, u, acc, rooted,
                                  wgt, tw, wsum, work, agg, Lc, bw, parallel)
    if warm:
        warm_store(t, guess, hist, th)
    stats[0] += its
    stats[1] += 1
    if rel > stats[3]:
        stats[3] = rel
    for i in range(n):
        v, ph = y[i, L.V], y[i, L.PHI]
        dy[i, 0] = v * np.cos(ph)
        dy[i, 1] = v * np.sin(ph)
        dy[i, 2] = u[i, 0]
        dy[i, 3] = u[i, 1]
    return status


@njit(cache=True)
def rk4_sparse(y, s0, n_steps, dt, par, offsets, ttab, pair, lp, nbr, cnt, ref, R, sigma, skin,
               tol, maxiter, guess, stats, parallel, warm, hist, th, two_level, side, mode,
               m_rounds, acc_mem):
    """Classical RK4 over the sparse law from step ``s0`` to ``n_steps`` (state ``y (n, 4)``
    updated in place, speeds projected onto their bounds after every step, as the engine).
    In ``MODE_PREVIOUS`` / ``MODE_ROUNDS`` the accelerations ``acc_mem (n, 2)`` are sampled
    at every step start, as the engine's continuous control does. Returns the step at which
    the lists overflowed, or ``n_steps`` when done."""
    n = y.shape[0]
    u, acc = np.zeros((n, 2)), np.zeros((n, 2))
    rooted = np.zeros(n + 1, dtype=np.int64)
    wgt = np.zeros(nbr.shape)
    tw, wsum = np.zeros(n), np.zeros(n)
    work = np.zeros((8, n, 2))
    tgt = np.zeros(6)
    agg = np.full(n, -1, dtype=np.int64)
    Lc = np.zeros((0, 0))
    bw = 0
    coarse = np.zeros(16 * n + 4096)
    fresh = two_level
    K = np.zeros((4, n, 4))
    yt = np.zeros_like(y)
    cs = np.array([0.0, 0.5, 0.5, 1.0])
    for s in range(s0, n_steps):
        t = s * dt
        if mode == MODE_PREVIOUS or mode == MODE_ROUNDS:  # sample the memory, as the engine
            yt[:, :] = y
            code = _stage(t, yt, par, offsets, ttab, pair, lp, nbr, cnt, ref, R, sigma, skin,
                          tol, maxiter, u, acc, rooted, wgt, tw, wsum, work, guess, acc_mem,
                          tgt, K[0], stats, parallel, warm, hist, th, agg, Lc, bw, mode,
                          m_rounds)
            if code == 1:
                return s
            acc_mem[:, :] = acc
        for st in range(4):
            if st == 0:
                yt[:, :] = y
            else:
                yt[:, :] = y + cs[st] * dt * K[st - 1]
            code = _stage(t + cs[st] * dt, yt, par, offsets, ttab, pair, lp, nbr, cnt, ref, R,
                          sigma, skin, tol, maxiter, u, acc, rooted, wgt, tw, wsum, work, guess,
                          acc_mem, tgt, K[st], stats, parallel, warm, hist, th, agg, Lc, bw,
                          mode, m_rounds)
            if code == 1:
                return s
            if two_level and (code == 2 or fresh):
                m, bw = build_two_level(yt, rooted, nbr, cnt, wgt, wsum, side, agg, coarse)
                if m < 0:  # no room for the band: Jacobi alone
                    m, bw = 0, 0
                Lc = coarse[: m * (bw + 1)].reshape((m, bw + 1))
                fresh = False
        for i in range(n):
            for q in range(4):
                y[i, q] += dt / 6.0 * (K[0, i, q] + 2.0 * K[1, i, q] + 2.0 * K[2, i, q]
                                       + K[3, i, q])
            y[i, L.V] = min(max(y[i, L.V], par[L.VMIN]), par[L.VMAX])
    return n_steps


def run_sparse(s: encircle.Scenario, tol: float, t_end: float = T_END, parallel=False,
               warm=True, two_level=True, mode=MODE_EXACT, m_rounds=1, dt=DT):
    """A run of scenario ``s`` on the sparse path (exact mode by default). Returns final states ``(n, 4)``, stats
    ``[CG iterations, evaluations, rebuilds, worst CG residual]`` and working bytes."""
    n = s.n
    tab_h = dt / 2.0  # RK4 stages on table nodes, as the engine's RK4
    par = _pack_params(s, tab_h)
    ttab = tabulate(s.target, t_end + 0.1, tab_h)
    lp = s.controller.pack()
    nl = NeighbourList(n, s.graph.R, s.graph.sigma, skin=SKIN, capacity=16)
    y = np.ascontiguousarray(s.initial.copy())
    nl.rebuild(y)
    ref = nl.ref.copy()
    guess = np.zeros((n, 2))
    ws = WarmStart(n)
    stats = np.zeros(4)
    n_steps = int(round(t_end / dt))
    acc_mem = np.zeros((n, 2))
    step = 0
    while step < n_steps:
        step = rk4_sparse(y, step, n_steps, dt, par, np.ascontiguousarray(s.formation.offsets),
                          ttab, s.controller.code(), lp, nl.nbr, nl.cnt, ref, s.graph.R, s.graph.sigma,
                          SKIN, tol, 20 * n + 200, guess, stats, parallel, warm,
                          ws.hist, ws.th, two_level, s.graph.R, mode, m_rounds, acc_mem)
        if step < n_steps:  # overflow: grow the capacity, rebuild at the step start
            nl.rebuild(y)
            ref[:] = nl.ref
    nbytes = (nl.nbr.nbytes * 2 + nl.cnt.nbytes + y.nbytes * 7 + new_work(n).nbytes
              + guess.nbytes * 4 + ref.nbytes)
    return y, stats, nbytes


def run_dense(s: encircle.Scenario, t_end: float = T_END):
    """The W3 run on the current dense engine (RK4, same step); final states ``(n, 4)``."""
    r = encircle.simulate(s, t_end=t_end, method="rk4", dt=DT, t_sample=t_end, parallel=False)
    return np.column_stack([r.positions[-1, :-1], r.speeds[-1, :-1], r.headings[-1, :-1]])


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n up to 1024, dense up to 128")
    ap.add_argument("--max-n", type=int, default=4096)
    ap.add_argument("--dense-max-n", type=int, default=512)
    ap.add_argument("--tol", type=float, default=1e-10, help="CG relative residual tolerance")
    ap.add_argument("--only", type=int, nargs="*", help="run only these n")
    ap.add_argument("--parallel", action="store_true",
                    help="consensus terms in parallel over UAVs (prange) for n >= 1024")
    args = ap.parse_args(argv)
    max_n = 1024 if args.quick else args.max_n
    dense_max = 128 if args.quick else args.dense_max_n
    ns = [4 ** k for k in range(1, 7) if 4 ** k <= max_n]
    ns = sorted(set(ns) | {n for n in (32, 48, 128, 512, 2048) if n <= max_n})
    if args.only:
        ns = sorted(args.only)
    evals = 4 * int(round(T_END / DT))

    # compile and load both paths once, outside the timings
    run_sparse(w3_scenario(8), args.tol, t_end=0.02)
    run_sparse(w3_scenario(8), args.tol, t_end=0.02, parallel=True)
    run_dense(w3_scenario(8), t_end=0.02)

    print(f"W3: hexagonal lattice, spacing 120 m, R = 300 m, RK4 dt = {DT}, {T_END:g} s "
          f"({evals} evaluations), exact mode, CG tol {args.tol:g}; "
          f"numba threads: {__import__('numba').get_num_threads()}")
    print("sparse/dense: wall seconds for the 2 s run; cpu: this process's CPU seconds (the "
          "machine is shared: cpu is the steadier figure); ms/eval from cpu; lam2: one lambda_2 "
          "(sparse Lanczos / dense eigvalsh), ms")
    head = (f"{'n':>5s} {'sparse s':>9s} {'cpu s':>7s} {'ms/eval':>8s} {'CG it/ev':>8s}"
            f" {'rebuild':>7s} {'CG res':>7s} {'mem MB':>7s} {'RSS MB':>6s} {'dense s':>8s}"
            f" {'cpu s':>7s} {'ms/eval':>8s} {'x dense':>7s} {'max|dp| m':>9s}"
            f" {'lam2 sp':>8s} {'lam2 de':>8s}")
    print(head)
    rows = []
    for n in ns:
        s = w3_scenario(n)
        t0, c0 = time.perf_counter(), time.process_time()
        ys, st, nbytes = run_sparse(s, args.tol, parallel=args.parallel and n >= 1024)
        ts, cs = time.perf_counter() - t0, time.process_time() - c0
        td, cd, dp = float("nan"), float("nan"), float("nan")
        if n <= dense_max:
            t0, c0 = time.perf_counter(), time.process_time()
            yd = run_dense(s)
            td, cd = time.perf_counter() - t0, time.process_time() - c0
            dp = float(np.abs(ys[:, :2] - yd[:, :2]).max())
        pos = np.vstack([ys[:, :2], [[20.0, 0.0]]])
        t0 = time.process_time()
        lam_sp = lambda2_positions(pos, 300.0, 10.0, method="sparse")[0]
        l_sp = time.process_time() - t0
        l_de = float("nan")
        if n <= 1024:
            t0 = time.process_time()
            lam_de = np.linalg.eigvalsh(laplacian(weights(pos, 300.0, 10.0)))[1]
            l_de = time.process_time() - t0
            assert abs(lam_de - lam_sp) <= 1e-9 * abs(lam_de) + 1e-14
        rows.append((n, cs))
        print(f"{n:5d} {ts:9.3f} {cs:7.3f} {1e3 * cs / evals:8.3f} {st[0] / st[1]:8.1f}"
              f" {int(st[2]):7d} {st[3]:7.0e} {nbytes / 1e6:7.2f} {peak_rss_mb():6.0f} {td:8.3f}"
              f" {cd:7.3f} {1e3 * cd / evals:8.3f} {cd / cs:7.1f} {dp:9.1e}"
              f" {1e3 * l_sp:8.2f} {1e3 * l_de:8.2f}", flush=True)
    if len(rows) >= 2:
        (na, ta), (nb, tb) = rows[-2], rows[-1]
        big = {n: t for n, t in rows}
        if 1024 in big and 4096 in big:
            na, ta, nb, tb = 1024, big[1024], 4096, big[4096]
        expo = np.log(tb / ta) / np.log(nb / na)
        print(f"cost (cpu) growth between n = {na} and {nb}: n^{expo:.2f} (target <= n^1.2: "
              f"{'met' if expo <= 1.2 else 'MISSED'})")
    big = {n: t for n, t in rows}
    for n, lim in ((1024, 4.0), (4096, 20.0)):
        if n in big:
            print(f"n = {n}: {big[n]:.2f} cpu s (target <= {lim:g} s: "
                  f"{'met' if big[n] <= lim else 'MISSED'})")
    print(f"dispatch: the engine's dense law for n <= {DENSE_MAX_N} "
          "(compare the two ms/eval columns)")


if __name__ == "__main__":
    main()
