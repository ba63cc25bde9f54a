"""W1's baseline: a plain compiled adaptive Dormand-Prince 5(4) on the paper's closed loop.

What a competent first implementation with numba would be, sharing no code with
``encircle.engine``: the right-hand side is :class:`encircle.paper.reference.ReferenceModel`'s
(``eqn:adj``, ``eqn:controllerCJ``, ``eqn:model``: the exact neighbour accelerations, each
UAV's speed held at its bounds by ``v' = 0``) transcribed into one compiled function; the
integrator is the textbook method (Hairer, Norsett & Wanner, *Solving ODEs I*, II.4: the
Dormand-Prince tableau, an RMS error norm on ``atol + rtol max(|y|, |y_new|)``, the step
``0.9 h err^(-1/5)`` within ``[h/5, 5 h]``, no growth right after a rejection), the speed
clipped onto its bounds after each step, samples by cubic Hermite interpolation of the
accepted steps, the runs spread over the cores. The target's path comes from the same
table the engine reads (cubic Hermite position and velocity, linear acceleration), so both
fly the same model.

Used by ``bench_engine.py`` as the same-run baseline of issue 30's W1 target.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["pack", "run_all"]

# Dormand-Prince 5(4) (Hairer, Norsett & Wanner, Table II.5.2)
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.zeros((7, 7))
_A[1, 0] = 1 / 5
_A[2, :2] = [3 / 40, 9 / 40]
_A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
_A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
_A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
_A[6, :6] = [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
_B = _A[6].copy()
_E = _B - np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100,
                    1 / 40])


def pack(scenario, t_end: float, h_tab: float = 0.01):
    """The arrays one run needs: ``(y0 (4 n,), offsets (n, 2), law (8,), table (K, 6))``;
    ``law = [alpha1, alpha2, k1, k2, R, sigma, v_min, v_max]``."""
    c, g, u = scenario.controller, scenario.graph, scenario.uav
    law = np.array([c.alpha1, c.alpha2, c.k1, c.k2, g.R, g.sigma, float(u.v_min), float(u.v_max)])
    tt = np.arange(0.0, t_end + 2 * h_tab, h_tab)
    p, v, a = scenario.target.sample(tt)
    table = np.concatenate([p, v, a], axis=1)
    return (scenario.initial.ravel().astype(float), np.asarray(scenario.formation.offsets, float),
            law, table)


@njit(cache=True, inline="always")
def _sig(x, a):
    return np.sign(x) * np.abs(x) ** a


@njit(cache=True)
def _target(t, tab, h, out):
    k = min(int(t / h), tab.shape[0] - 2)
    th = t / h - k
    h00 = (1 + 2 * th) * (1 - th) ** 2
    h10 = th * (1 - th) ** 2
    h01 = th * th * (3 - 2 * th)
    h11 = th * th * (th - 1)
    for d in range(2):
        out[d] = (h00 * tab[k, d] + h10 * h * tab[k, 2 + d] + h01 * tab[k + 1, d]
                  + h11 * h * tab[k + 1, 2 + d])
        out[2 + d] = (h00 * tab[k, 2 + d] + h10 * h * tab[k, 4 + d] + h01 * tab[k + 1, 2 + d]
                      + h11 * h * tab[k + 1, 4 + d])
        out[4 + d] = (1 - th) * tab[k, 4 + d] + th * tab[k + 1, 4 + d]


@njit(cache=True)
def _solve(G, b, x):
    """``G x = b`` for ``b (n, 2)``: Gaussian elimination with partial pivoting, in place."""
    n = G.shape[0]
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(G[i, k]) > abs(G[p, k]):
                p = i
        if p != k:
            for j in range(n):
                G[k, j], G[p, j] = G[p, j], G[k, j]
            for d in range(2):
                b[k, d], b[p, d] = b[p, d], b[k, d]
        for i in range(k + 1, n):
            f = G[i, k] / G[k, k]
            for j in range(k, n):
                G[i, j] -= f * G[k, j]
            for d in range(2):
                b[i, d] -= f * b[k, d]
    for k in range(n - 1, -1, -1):
        for d in range(2):
            acc = b[k, d]
            for j in range(k + 1, n):
                acc -= G[k, j] * x[j, d]
            x[k, d] = acc / G[k, k]


@njit(cache=True)
def _rhs(t, s, off, law, tab, h_tab, ds, wk):
    """``ds = f(t, s)``: ReferenceModel.__call__, transcribed (``wk``: work arrays)."""
    n = off.shape[0]
    a1, a2, k1, k2, R, sgm, vmin, vmax = law
    tg, pos, vel, ph, a, reach, G, b, acc = wk
    _target(t, tab, h_tab, tg)
    for i in range(n):
        v, phi = s[4 * i + 2], s[4 * i + 3]
        pos[i, 0], pos[i, 1] = s[4 * i], s[4 * i + 1]
        vel[i, 0], vel[i, 1] = v * np.cos(phi), v * np.sin(phi)
        ph[i, 0], ph[i, 1] = pos[i, 0] - off[i, 0], pos[i, 1] - off[i, 1]
    pos[n, 0], pos[n, 1], vel[n, 0], vel[n, 1] = tg[0], tg[1], tg[2], tg[3]
    ph[n, 0], ph[n, 1] = tg[0], tg[1]
    for i in range(n + 1):
        for j in range(n + 1):
            r = np.hypot(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1])
            a[i, j] = np.exp(-sgm * r / R) if (i != j and r <= R) else 0.0
    reach[:] = False
    reach[n] = True
    for _ in range(n):
        for i in range(n):
            for j in range(n + 1):
                if a[i, j] > 0 and reach[j]:
                    reach[i] = True
    for i in range(n):
        b[i, 0], b[i, 1] = 0.0, 0.0
    # the pair term once per unordered pair (it is odd: j gets the opposite)
    for i in range(n):
        for j in range(i + 1, n + 1):
            if a[i, j] == 0:
                continue
            for d in range(2):
                f = a[i, j] * (k1 * _sig(ph[i, d] - ph[j, d], a1)
                               + k2 * _sig(vel[i, d] - vel[j, d], a2))
                b[i, d] -= f
                if j < n:
                    b[j, d] += f
    for i in range(n):
        for j in range(n):
            G[i, j] = 1.0 if i == j else 0.0
        if not reach[i]:
            b[i, 0], b[i, 1] = 0.0, 0.0
            continue
        G[i, i] = a[i].sum()
        for j in range(n):
            if a[i, j] != 0:
                G[i, j] = -a[i, j]
        b[i, 0] += a[i, n] * tg[4]
        b[i, 1] += a[i, n] * tg[5]
    _solve(G, b, acc)
    for i in range(n):
        v, phi = s[4 * i + 2], s[4 * i + 3]
        ds[4 * i] = vel[i, 0]
        ds[4 * i + 1] = vel[i, 1]
        dv, dphi = 0.0, 0.0
        if reach[i]:
            c, sn = np.cos(phi), np.sin(phi)
            dv = c * acc[i, 0] + sn * acc[i, 1]
            dphi = (-sn * acc[i, 0] + c * acc[i, 1]) / v
            if (v >= vmax and dv > 0) or (v <= vmin and dv < 0):
                dv = 0.0
        ds[4 * i + 2] = dv
        ds[4 * i + 3] = dphi


@njit(cache=True)
def _run(y0, off, law, tab, h_tab, t_end, ts, rtol, atol, out):
    """One run; the states at ``ts`` into ``out (T, 4 n)``. Returns the steps taken."""
    m = y0.shape[0]
    n = m // 4
    A, B, C, E = _A, _B, _C, _E
    K = np.zeros((7, m))
    y = y0.copy()
    yt = np.empty(m)
    yn = np.empty(m)
    wk = (np.empty(6), np.empty((n + 1, 2)), np.empty((n + 1, 2)), np.empty((n + 1, 2)),
          np.empty((n + 1, n + 1)), np.empty(n + 1, np.bool_), np.empty((n, n)),
          np.empty((n, 2)), np.empty((n, 2)))
    t, h, steps, k = 0.0, 0.01, 0, 0
    _rhs(t, y, off, law, tab, h_tab, K[0], wk)
    while k < ts.shape[0] and ts[k] <= 0.0:
        out[k] = y
        k += 1
    rejected = False
    while t < t_end:
        h = min(h, t_end - t)
        while True:
            for st in range(1, 7):
                for q in range(m):
                    acc = 0.0
                    for r in range(st):
                        acc += A[st, r] * K[r, q]
                    yt[q] = y[q] + h * acc
                _rhs(t + C[st] * h, yt, off, law, tab, h_tab, K[st], wk)
            for q in range(m):
                yn[q] = yt[q]
            err = 0.0
            for q in range(m):
                e = 0.0
                for r in range(7):
                    e += E[r] * K[r, q]
                sc = atol + rtol * max(abs(y[q]), abs(yn[q]))
                err += (h * e / sc) ** 2
            err = np.sqrt(err / m)
            if err <= 1.0 or h < 1e-12:
                break
            h *= max(0.2, 0.9 * err ** -0.2)
            rejected = True
        clipped = False
        for i in range(n):  # the speed onto its bounds
            v = min(max(yn[4 * i + 2], law[6]), law[7])
            clipped = clipped or v != yn[4 * i + 2]
            yn[4 * i + 2] = v
        t_new = t + h
        while k < ts.shape[0] and ts[k] <= t_new + 1e-12:  # cubic Hermite samples
            th = (ts[k] - t) / h
            h00 = (1 + 2 * th) * (1 - th) ** 2
            h10 = th * (1 - th) ** 2
            h01 = th * th * (3 - 2 * th)
            h11 = th * th * (th - 1)
            for q in range(m):
                out[k, q] = h00 * y[q] + h10 * h * K[0, q] + h01 * yn[q] + h11 * h * K[6, q]
            k += 1
        for q in range(m):
            y[q] = yn[q]
        if clipped:
            _rhs(t_new, y, off, law, tab, h_tab, K[0], wk)
        else:  # first same as last
            for q in range(m):
                K[0, q] = K[6, q]
        t = t_new
        steps += 1
        fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        if rejected:
            fac = min(fac, 1.0)
        rejected = False
        h *= fac
    return steps


@njit(cache=True, parallel=True)
def _run_all(Y0, OFF, LAW, TAB, h_tab, t_end, ts, rtol, atol, OUT, steps):
    for r in prange(Y0.shape[0]):
        steps[r] = _run(Y0[r], OFF[r], LAW[r], TAB[r], h_tab, t_end, ts, rtol, atol, OUT[r])


def run_all(scenarios, t_end: float, ts: np.ndarray, rtol: float = 1e-9, atol: float = 1e-9):
    """All runs (same ``n``) over the cores: positions ``(R, T, n, 2)`` and steps ``(R,)``."""
    packs = [pack(s, t_end) for s in scenarios]
    Y0, OFF, LAW, TAB = (np.stack([p[i] for p in packs]) for i in range(4))
    n = OFF.shape[1]
    out = np.zeros((len(scenarios), ts.shape[0], 4 * n))
    steps = np.zeros(len(scenarios), dtype=np.int64)
    _run_all(Y0, OFF, LAW, TAB, 0.01, t_end, ts, rtol, atol, out, steps)
    return out.reshape(len(scenarios), ts.shape[0], n, 4)[..., :2], steps
