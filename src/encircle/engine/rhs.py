"""The closed-loop right-hand side, compiled: controller (``eqn:controllerCJ``), the UAV
model (``eqn:model``) and the speed observer (NOTES.md decision 5) for one run.

All arrays are one run's: ``y: (n, NSTATE)``; ``par: (NPAR,)``; ``offsets: (n, 2)``;
``ttab: (K, 6)`` the tabulated target; ``noise: (Kn, n, 3)``.
"""

import numpy as np
from numba import njit

from ..analysis import sig_scalar as sig  # sign(x)|x|^a: a plain power of x < 0 is NaN
from ..dynamics import saturate_input
from ..graph import edge_weight
from ..observers import observer_correction
from .layout import (A1, A2, K1, K2, L1, L2, MAXACC, MAXTURN, MODE, MODE_EXACT,
                     MODE_PREVIOUS, NOISE_PERIOD, OBS, OTAU, PHI, RANGE, SIGMA, TAB_H,
                     V, VH, VMAX, VMIN, X, Y, ZH)

__all__ = ["hermite_basis", "target_at", "kinematics", "control_law", "lambda2", "held_input",
           "derivatives", "observer_rhs"]


@njit(cache=True, inline="always")
def hermite_basis(th):
    """Cubic Hermite basis ``(h00, h10, h01, h11)`` at ``th`` in [0, 1]."""
    th2 = th * th
    th3 = th2 * th
    return 2.0 * th3 - 3.0 * th2 + 1.0, th3 - 2.0 * th2 + th, -2.0 * th3 + 3.0 * th2, th3 - th2


@njit(cache=True)
def target_at(t, ttab, h, out):
    """Target ``[px, py, vx, vy, ax, ay]`` at time ``t`` into ``out (6,)``: cubic Hermite for
    position and velocity, linear for acceleration; exact at table nodes."""
    K = ttab.shape[0]
    s = t / h
    k = int(np.floor(s))
    if k < 0:
        k = 0
    elif k > K - 2:
        k = K - 2
    th = s - k
    h00, h10, h01, h11 = hermite_basis(th)
    for d in range(2):
        out[d] = (h00 * ttab[k, d] + h10 * h * ttab[k, 2 + d]
                  + h01 * ttab[k + 1, d] + h11 * h * ttab[k + 1, 2 + d])
        out[2 + d] = (h00 * ttab[k, 2 + d] + h10 * h * ttab[k, 4 + d]
                      + h01 * ttab[k + 1, 2 + d] + h11 * h * ttab[k + 1, 4 + d])
        out[4 + d] = (1.0 - th) * ttab[k, 4 + d] + th * ttab[k + 1, 4 + d]


@njit(cache=True)
def kinematics(y, c):
    """Cache per-UAV ``cos phi, sin phi, v cos phi, v sin phi`` in ``c[:, 2:6]``."""
    for i in range(y.shape[0]):
        ci, si = np.cos(y[i, PHI]), np.sin(y[i, PHI])
        c[i, 2] = ci
        c[i, 3] = si
        c[i, 4] = y[i, V] * ci
        c[i, 5] = y[i, V] * si


@njit(cache=True)
def control_law(t, y, par, offsets, ttab, acc_mem, u, acc, rooted, W, G, c, tgt):
    """Inputs of every UAV at state ``y`` (``eqn:controllerCJ``; ``tau = 0`` is
    ``eqn:controlIP``), after actuator limits and the speed bound.

    Writes ``u (n, 2)`` = applied ``[v', phi']``, ``acc (n, 2)`` = applied ``p''``,
    ``rooted (n+1,)`` = 1 where a UAV has a path to the target (the target itself is 1).
    ``acc_mem (n, 2)`` holds neighbours' accelerations for the ``"previous"`` mode.
    Work arrays: ``W (n+1, n+1)``, ``G (n, n)``, ``c (n, 6)`` (columns 2-5 filled by
    :func:`kinematics` beforehand), ``tgt (6,)``.
    """
    n = y.shape[0]
    a1, a2, k1, k2 = par[A1], par[A2], par[K1], par[K2]
    R, sgm = par[RANGE], par[SIGMA]
    mode = int(par[MODE])
    target_at(t, ttab, par[TAB_H], tgt)

    # pairwise weights (eqn:adj) and consensus terms, each unordered pair once:
    # c_i = -sum_j a_ij [k1 sig(ph_i - ph_j)^a1 + k2 sig(p'_i - p'_j)^a2]
    for i in range(n):
        c[i, 0] = 0.0
        c[i, 1] = 0.0
        W[i, i] = 0.0
    W[n, n] = 0.0
    for i in range(n):
        vix, viy = c[i, 4], c[i, 5]
        phx, phy = y[i, X] - offsets[i, 0], y[i, Y] - offsets[i, 1]
        for j in range(i + 1, n + 1):
            if j < n:
                px, py = y[j, X], y[j, Y]
                vjx, vjy = c[j, 4], c[j, 5]
                qx, qy = px - offsets[j, 0], py - offsets[j, 1]
            else:  # the target: its offset is zero (ph_t = p_t)
                px, py = tgt[0], tgt[1]
                vjx, vjy = tgt[2], tgt[3]
                qx, qy = px, py
            dx, dy = y[i, X] - px, y[i, Y] - py
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sgm)
            W[i, j] = w
            W[j, i] = w
            if w > 0.0:
                fx = w * (k1 * sig(phx - qx, a1) + k2 * sig(vix - vjx, a2))
                fy = w * (k1 * sig(phy - qy, a1) + k2 * sig(viy - vjy, a2))
                c[i, 0] -= fx
                c[i, 1] -= fy
                if j < n:
                    c[j, 0] += fx
                    c[j, 1] += fy

    # which UAVs have a path to the target (Theorem 1's spanning-tree condition)
    for i in range(n):
        rooted[i] = 0
    rooted[n] = 1
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if rooted[i] == 0:
                for j in range(n + 1):
                    if rooted[j] == 1 and W[i, j] > 0.0:
                        rooted[i] = 1
                        changed = True
                        break

    # desired accelerations p''_i: W_i p''_i - sum_j a_ij p''_j = a_it p''_t + c_i
    if mode == MODE_EXACT:
        # [(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c  (NOTES.md decision 3)
        for i in range(n):
            for j in range(n):
                G[i, j] = 0.0
            if rooted[i] == 1:
                wsum = W[i, n]
                for j in range(n):
                    if j != i:
                        G[i, j] = -W[i, j]
                        wsum += W[i, j]
                G[i, i] = wsum
                acc[i, 0] = W[i, n] * tgt[4] + c[i, 0]
                acc[i, 1] = W[i, n] * tgt[5] + c[i, 1]
            else:  # no path to the target: the group holds speed and heading
                G[i, i] = 1.0
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
        # G is weakly diagonally dominant and irreducible on each rooted group:
        # Gaussian elimination without pivoting is stable.
        for k in range(n):
            piv = G[k, k]
            for i in range(k + 1, n):
                f = G[i, k] / piv
                if f != 0.0:
                    for j in range(k, n):
                        G[i, j] -= f * G[k, j]
                    acc[i, 0] -= f * acc[k, 0]
                    acc[i, 1] -= f * acc[k, 1]
        for k in range(n - 1, -1, -1):
            sx, sy = acc[k, 0], acc[k, 1]
            for j in range(k + 1, n):
                sx -= G[k, j] * acc[j, 0]
                sy -= G[k, j] * acc[j, 1]
            acc[k, 0] = sx / G[k, k]
            acc[k, 1] = sy / G[k, k]
    else:
        for i in range(n):
            wsum = W[i, n]
            ax = W[i, n] * tgt[4] + c[i, 0]
            ay = W[i, n] * tgt[5] + c[i, 1]
            for j in range(n):
                if j != i:
                    wsum += W[i, j]
                    if mode == MODE_PREVIOUS:
                        ax += W[i, j] * acc_mem[j, 0]
                        ay += W[i, j] * acc_mem[j, 1]
            if wsum > 0.0:
                acc[i, 0] = ax / wsum
                acc[i, 1] = ay / wsum
            else:  # no neighbour at all: hold speed and heading
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0

    # u_i = M_i^-1 p''_i (eqn:model), then limits and the speed bound
    for i in range(n):
        ci, si = c[i, 2], c[i, 3]
        v = y[i, V]
        if (mode == MODE_EXACT and rooted[i] == 0) or (acc[i, 0] == 0.0 and acc[i, 1] == 0.0):
            dv, dphi = 0.0, 0.0
        else:
            dv = ci * acc[i, 0] + si * acc[i, 1]
            dphi = (-si * acc[i, 0] + ci * acc[i, 1]) / v
        dv, dphi = saturate_input(v, dv, dphi, par[VMIN], par[VMAX], par[MAXACC], par[MAXTURN])
        u[i, 0] = dv
        u[i, 1] = dphi
        acc[i, 0] = ci * dv - v * si * dphi
        acc[i, 1] = si * dv + v * ci * dphi


@njit(cache=True)
def lambda2(y, tgt, R, sigma):
    """Algebraic connectivity of the (n+1)-agent graph (``eqn:adj``, ``eqn:lapc``) at state
    ``y`` with the target at ``tgt[:2]``: second-smallest eigenvalue of ``L = D - A``."""
    n = y.shape[0]
    L = np.zeros((n + 1, n + 1))
    for i in range(n):
        for j in range(i + 1, n + 1):
            if j < n:
                dx, dy = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
            else:
                dx, dy = y[i, X] - tgt[0], y[i, Y] - tgt[1]
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
            L[i, j] = -w
            L[j, i] = -w
            L[i, i] += w
            L[j, j] += w
    return np.linalg.eigvalsh(L)[1]


@njit(cache=True)
def held_input(y, par, u_hold, u):
    """Zero-order-held inputs ``u_hold`` with the speed bound applied at state ``y``."""
    for i in range(y.shape[0]):
        dv, dphi = saturate_input(y[i, V], u_hold[i, 0], u_hold[i, 1], par[VMIN], par[VMAX],
                                  np.inf, np.inf)
        u[i, 0] = dv
        u[i, 1] = dphi


@njit(cache=True)
def derivatives(t, y, u, par, noise, c, dy):
    """``dy = f(y, u)``: unicycle with speed state (``eqn:model``) and the speed observer.

    Observer (NOTES.md decision 5, the corrected ``eqn:stateTrnsfmEstm`` and
    ``eqn:nonlnrObs``): from measured ``x, y, phi``,
    ``z = x cos phi + y sin phi``, ``w = (y cos phi - x sin phi) phi'`` so ``z' = v + w``;
    ``zh' = vh + w + l1 sig(z - zh)^(1 + tau_o)``, ``vh' = v' + l2 sig(z - zh)^(1 + 2 tau_o)``.
    """
    n = y.shape[0]
    has_obs = par[OBS] > 0.0
    for i in range(n):
        dy[i, X] = c[i, 4]
        dy[i, Y] = c[i, 5]
        dy[i, V] = u[i, 0]
        dy[i, PHI] = u[i, 1]
        if has_obs:
            dy[i, ZH], dy[i, VH] = observer_rhs(t, i, y[i, X], y[i, Y], y[i, PHI], u[i, 0],
                                                u[i, 1], y[i, ZH], y[i, VH], par, noise)
        else:
            dy[i, ZH] = 0.0
            dy[i, VH] = 0.0


@njit(cache=True, inline="always")
def observer_rhs(t, i, x, y, phi, dv, dphi, zh, vh, par, noise):
    """Speed observer of UAV ``i`` (NOTES.md decision 5; ``eqn:nonlnrObs`` corrected):
    measured ``x, y, phi`` (plus seeded noise), known ``phi'`` and applied ``v'``."""
    kn = 0
    if noise.shape[0] > 1:
        kn = int(t / par[NOISE_PERIOD])
        if kn > noise.shape[0] - 1:
            kn = noise.shape[0] - 1
    xm = x + noise[kn, i, 0]
    ym = y + noise[kn, i, 1]
    phm = phi + noise[kn, i, 2]
    cm, sm = np.cos(phm), np.sin(phm)
    z = xm * cm + ym * sm  # eqn:stateTrnsfmEstm (corrected): z' = v + w
    w = (ym * cm - xm * sm) * dphi
    c1, c2 = observer_correction(z - zh, par[OTAU], par[L1], par[L2])
    return vh + w + c1, dv + c2
