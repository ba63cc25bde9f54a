"""A two-level preconditioner for the exact neighbour-acceleration solve of large swarms.

Jacobi-preconditioned CG on ``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c``
(reading decision 3) needs O(diameter) iterations: the target is only within ``R`` of a few
UAVs, so ``lambda_min(L_n + B_n)`` falls like 1 / hops^2 and slow, smooth error modes
spread one hop per iteration. A coarse correction removes them: UAVs are aggregated by
square cells of side ``side`` (about ``R``), ``P (n, m)`` is the 0/1 aggregation matrix
(rooted UAVs only), and the additive two-level preconditioner

    M^-1 = D^-1 + P (P^T G P)^-1 P^T ,     G = L_n + B_n ,  D = diag(G)

is symmetric positive definite, so CG stays CG. The coarse matrix ``P^T G P`` (one row per
aggregate, coupled to neighbouring cells only) is numbered by cell, row-major, so it is
banded with half-bandwidth about the number of cells per grid row; it is factored once
(banded Cholesky, O(m bw^2), kept in band storage: O(m bw) numbers) when the neighbour
lists are rebuilt, and each application costs O(n + m bw). A stale factor (weights drift
between rebuilds) keeps ``M`` SPD and only costs iterations.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["build_two_level", "band_view", "apply_two_level"]


@njit(cache=True)
def build_two_level(pos, rooted, nbr, cnt, wgt, wsum, side, agg, buf):
    """Aggregate the rooted UAVs by cells of side ``side`` and factor the coarse matrix into
    ``buf``, in band storage.

    Parameters
    ----------
    pos : (n, >=2) positions (metres)
    rooted : (n+1,) int64 rooted flags (unrooted UAVs get no aggregate)
    nbr, cnt, wgt : neighbour list and current weights; ``wsum (n,)`` the degrees ``d_i``
    side : float, aggregate cell side in metres (``> 0``)
    agg : (n,) int64 out, aggregate of each UAV (``-1``: none)
    buf : (capacity,) float64 out, the factor: :func:`band_view` of ``(m, bw)``

    Returns
    -------
    m : int, the number of aggregates; -1 if the factor (``m (bw + 1)`` numbers) does not
        fit ``buf`` (then the preconditioner is Jacobi alone, still SPD: only slower)
    bw : int, the factor's half-bandwidth

    The factor ``Lc`` of ``P^T G P = Lc Lc^T`` (lower triangular, band ``bw``) is stored
    as ``B (m, bw + 1)`` with ``Lc[a, b] = B[a, b - a + bw]`` for ``a - bw <= b <= a``.
    """
    n = pos.shape[0]
    cap = nbr.shape[1]
    x0, y0 = np.inf, np.inf
    x1 = -np.inf
    for i in range(n):
        x0 = min(x0, pos[i, 0])
        x1 = max(x1, pos[i, 0])
        y0 = min(y0, pos[i, 1])
    nx = int((x1 - x0) / side) + 1 if n > 0 else 1
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        key[i] = int((pos[i, 0] - x0) / side) + nx * int((pos[i, 1] - y0) / side)
    # compress the occupied cells (of rooted UAVs) to 0..m-1, keeping the row-major order
    order = np.argsort(key)
    m = 0
    last = -1
    for s in range(n):
        i = order[s]
        if rooted[i] == 1:
            if key[i] != last:
                last = key[i]
                m += 1
            agg[i] = m - 1
        else:
            agg[i] = -1
    bw = 0
    for i in range(n):
        a = agg[i]
        if a < 0:
            continue
        for k in range(min(cnt[i], cap)):
            if wgt[i, k] > 0.0:
                b = agg[nbr[i, k]]
                if b >= 0:
                    bw = max(bw, abs(a - b))
    if m * (bw + 1) > buf.shape[0]:
        return -1, 0
    B = band_view(buf, m, bw)
    B[:, :] = 0.0
    # the lower triangle of P^T G P (each coupling seen from both ends: keep b <= a)
    for i in range(n):
        a = agg[i]
        if a < 0:
            continue
        B[a, bw] += wsum[i]
        for k in range(min(cnt[i], cap)):
            w = wgt[i, k]
            if w > 0.0:
                b = agg[nbr[i, k]]
                if 0 <= b <= a:
                    B[a, b - a + bw] -= w
    # banded Cholesky in place: P^T G P = Lc Lc^T
    for j in range(m):
        s = B[j, bw]
        for k in range(max(0, j - bw), j):
            s -= B[j, k - j + bw] * B[j, k - j + bw]
        if s <= 0.0:  # cannot happen for an SPD coarse matrix; keep M SPD anyway
            s = 1e-300 if s == 0.0 else -s
        d = np.sqrt(s)
        B[j, bw] = d
        for i in range(j + 1, min(m, j + bw + 1)):
            t = B[i, j - i + bw]
            for k in range(max(0, i - bw), j):
                t -= B[i, k - i + bw] * B[j, k - j + bw]
            B[i, j - i + bw] = t / d
    return m, bw


@njit(cache=True, inline="always")
def band_view(buf, m, bw):
    """The factor's band ``(m, bw + 1)`` as a view of the front of ``buf``."""
    return buf[: m * (bw + 1)].reshape((m, bw + 1))


@njit(cache=True)
def apply_two_level(r, dinv, agg, Lc, bw, z, rc):
    """``z = D^-1 r + P (P^T G P)^-1 P^T r`` for ``r, z: (n, 2)``; ``rc (>= m, 2)`` is work.

    ``Lc (m, bw + 1)`` is the band of the coarse factor (:func:`build_two_level`); with no
    aggregate (``m = 0``) this is the Jacobi preconditioner ``z = D^-1 r``.
    """
    n = r.shape[0]
    m = Lc.shape[0]
    for i in range(n):
        z[i, 0] = dinv[i] * r[i, 0]
        z[i, 1] = dinv[i] * r[i, 1]
    if m == 0:
        return
    for a in range(m):
        rc[a, 0] = 0.0
        rc[a, 1] = 0.0
    for i in range(n):
        a = agg[i]
        if a >= 0:
            rc[a, 0] += r[i, 0]
            rc[a, 1] += r[i, 1]
    # Lc Lc^T yc = rc: forward then backward substitution within the band
    for a in range(m):
        sx, sy = rc[a, 0], rc[a, 1]
        for k in range(max(0, a - bw), a):
            sx -= Lc[a, k - a + bw] * rc[k, 0]
            sy -= Lc[a, k - a + bw] * rc[k, 1]
        rc[a, 0] = sx / Lc[a, bw]
        rc[a, 1] = sy / Lc[a, bw]
    for a in range(m - 1, -1, -1):
        sx, sy = rc[a, 0], rc[a, 1]
        for k in range(a + 1, min(m, a + bw + 1)):
            sx -= Lc[k, a - k + bw] * rc[k, 0]
            sy -= Lc[k, a - k + bw] * rc[k, 1]
        rc[a, 0] = sx / Lc[a, bw]
        rc[a, 1] = sy / Lc[a, bw]
    for i in range(n):
        a = agg[i]
        if a >= 0:
            z[i, 0] += rc[a, 0]
            z[i, 1] += rc[a, 1]
