"""The consensus control law on neighbour lists, for large swarms (``eqn:controllerCJ``;
``tau = 0`` is ``eqn:controlIP``), with a sparse exact solve of the neighbour-acceleration
loop and a decentralised m-round approximation of it.

This computes exactly what the dense :func:`encircle.engine.rhs.control_law` writes
(``u``, ``acc``, ``rooted``), in O(n d) work per evaluation instead of O(n^2) pairs and an
O(n^3) elimination. The law's pair term is a plug-in (:mod:`encircle.model.laws.base`), received
as its compiled code ``law`` (:data:`encircle.numerics.callbacks.LawCode`) with its
parameters ``lp``: the *unweighted* consensus term ``f(dp, dv)`` of UAV i from neighbour
j, ``dp = ph_i - ph_j`` (formation-corrected positions, ``ph_t = p_t``), ``dv = p'_i -
p'_j``, odd in ``(dp, dv)``. The law then is ``c_i = -sum_j a_ij f(ph_i - ph_j, p'_i -
p'_j)`` over UAV neighbours and the target.

Neighbour-acceleration modes (reading decision 3; codes as :mod:`encircle.engine.layout` plus one):

``MODE_EXACT``
    ``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c`` solved by Jacobi-preconditioned
    conjugate gradients (:func:`cg_solve`) on the rooted UAVs, warm-started from ``guess``.
    ``L_n + B_n`` restricted to a rooted group is a symmetric, irreducibly diagonally
    dominant M-matrix, so symmetric positive definite. Unrooted UAVs hold (``u = 0``).
``MODE_PREVIOUS``
    ``p''_i = (a_it p''_t + c_i + sum_j a_ij p''_j(prev)) / d_i``: one Jacobi sweep per update.
    Why it fails for large, well-connected swarms (``benchmarks/study_rounds.py``): the sweep
    ``x <- J x + D^-1 b``, ``J = D^-1 A``, is a first-order lag of time constant
    ``T = -h / ln rho(J)`` between the law and the applied acceleration, ``h`` the memory
    refresh interval (under continuous control the engine refreshes at every *integrator
    step*, so the closed loop depends on the step size). On the common mode the formation
    error ``e`` obeys ``T e^(3) + e^(2) + k2 e^(1) + k1 e = 0``, stable (Routh-Hurwitz) only
    for ``T < k2 / k1``, i.e. ``h < h* = -ln(rho(J)) k2 / k1``. When the range covers the
    swarm, ``d_i`` grows like n and ``a_it`` does not, so ``rho(J) = 1 - a_it / d_i -> 1``:
    for the paper's n-gon of radius 100 m, ``h*`` = 1.68, 0.29, 0.071, 0.025, 0.011 s for
    n = 4, 8, 16, 32, 64, while the adaptive integrator's mean step is 0.03-0.14 s: n >= 16
    loses stability (final errors of metres), and RK4 with ``dt = 0.01 < h*`` converges
    (slowly) up to n = 32. ``MODE_ROUNDS`` replaces ``rho`` by ``rho^m``, multiplying ``h*``
    by ``m``.
``MODE_TARGET``
    Only the target's acceleration is fed forward.
``MODE_ROUNDS``
    ``m`` Jacobi sweeps (``m`` rounds of neighbour-to-neighbour messages) from the previous
    accelerations: ``m = 1`` is ``MODE_PREVIOUS``, ``m -> inf`` converges to ``MODE_EXACT``
    (``rho(D^-1 A) < 1`` on every rooted group). See :func:`jacobi_rounds`.
``MODE_CHEBYSHEV``
    ``m`` rounds of the same messages combined by Chebyshev semi-iteration on the same
    Jacobi splitting, with the bound ``rho = par[RHO_BOUND]``: the error after ``m`` rounds
    is ``T_m(J / rho) / T_m(1 / rho)`` times the first, so about ``1 / sqrt(1 - rho)``
    rounds (the graph's diameter) do what Jacobi needs ``1 / (1 - rho)`` for. See
    :func:`chebyshev_rounds`.

In both rounds modes the law returns the relative residual after the rounds
(:func:`rounds_residual`), which the engine compares to ``rounds_tol``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from encircle.model.graph import edge_weight
from encircle.numerics.callbacks import call_one
from encircle.numerics.kernels import copy_into
from encircle.numerics.pairs import BLOCKS, apply_pair_terms, pad, queue_pair
from encircle.engine.layout import (
    MODE_CHEBYSHEV,
    MODE_EXACT,
    MODE_PREVIOUS,
    MODE_ROUNDS,
    MODE_TARGET,
    PHI,
    RHO_BOUND,
    ROUNDS_FLOOR,
    SF_KIND,
    V,
    X,
    Y,
)
from encircle.engine.neighbours import rooted_bfs
from encircle.engine.moving_slots import (list_slot_terms, relative_state, slot_at, slot_velocity_x,
                                          slot_velocity_y)
from encircle.engine.safety_filter import list_filter
from encircle.engine.formation_tail import tail_accelerations
from encircle.engine.rhs import apply_input, relative_residual
from encircle.numerics.preconditioner import apply_two_level
from encircle.model.limits import DENSE_MAX_N

__all__ = ["MODE_EXACT", "MODE_PREVIOUS", "MODE_TARGET", "MODE_ROUNDS", "MODE_CHEBYSHEV",
           "DENSE_MAX_N", "chebyshev_rounds", "rounds_residual", "jacobi_row",
           "consensus_terms", "consensus_terms_parallel",
           "edge_list", "edge_matvec", "cg_solve", "jacobi_rounds", "sparse_control_law", "tail_control_law", "WarmStart",
           "warm_guess", "warm_store", "new_work", "use_sparse", "PAIR_CHUNK", "SKIN_FRACTION",
           "MAX_CG_ITERATIONS"]



#: largest n for which the dense :func:`~encircle.engine.rhs.control_law` is used: measured
#: by ``benchmarks/bench_swarm.py`` (W3 lattice, exact mode, CPU time per evaluation of the
#: whole RK4 run on the 2-core development machine): dense 0.067 ms vs sparse 0.087 ms at
#: n = 48, dense 0.198 ms vs sparse 0.162 ms at n = 64; the crossover's midpoint
#: pairs evaluated per block by :func:`consensus_terms` (at least two neighbour lists' worth)
PAIR_CHUNK = 256
#: neighbour-list skin as a fraction of the range R (:mod:`.neighbours`)
SKIN_FRACTION = 0.1
#: CG iteration limit per solve
MAX_CG_ITERATIONS = 2000


def use_sparse(n: int) -> bool:
    """Dispatch rule: the neighbour-list law for ``n > DENSE_MAX_N`` UAVs, else dense."""
    return n > DENSE_MAX_N


def new_work(n: int) -> np.ndarray:
    """Work array ``(8, n, 2)`` of :func:`sparse_control_law` (right-hand side, CG vectors,
    velocities, heading cosines/sines)."""
    return np.zeros((8, n, 2))


@njit(cache=True, inline="always")
def _row_weights(i, y, tgt, nbr, cnt, R, sigma, floor, wgt, tw, wsum):
    """UAV ``i``'s edge weights (``eqn:adj``) into ``wgt[i]`` (zero past its list), its
    target weight (at least ``floor`` beyond ``R``) into ``tw[i]`` and ``d_i = sum_j a_ij +
    a_it`` into ``wsum[i]``. Returns the length of its list."""
    cap = nbr.shape[1]
    xi, yi = y[i, X], y[i, Y]
    ws = 0.0
    m = min(cnt[i], cap)
    for k in range(m):
        j = nbr[i, k]
        dx, dy = xi - y[j, X], yi - y[j, Y]
        w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
        wgt[i, k] = w
        if w > 0.0:
            ws += w
    for k in range(m, cap):
        wgt[i, k] = 0.0
    dx, dy = xi - tgt[0], yi - tgt[1]
    w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
    if w == 0.0:
        w = floor
    tw[i] = w
    if w > 0.0:
        ws += w
    wsum[i] = ws
    return m


@njit(cache=True, inline="always")
def _consensus_row(i, y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw, wsum, c,
                   vel, cs=1.0, sn=0.0, om=0.0):
    """Weights and consensus term of UAV ``i`` alone, evaluating each of its pairs (``vel``
    of every UAV filled beforehand): rows are independent, in any order or in parallel
    (:func:`consensus_terms_parallel`). ``cs, sn, om``: as :func:`consensus_terms`."""
    m = _row_weights(i, y, tgt, nbr, cnt, R, sigma, floor, wgt, tw, wsum)
    # ph_i = p_i - P_i(t), p'_i - P'_i(t) (.moving_slots; the fixed P_i when om = 0)
    phx, phy, vix, viy = relative_state(y[i, X], y[i, Y], vel[i, 0], vel[i, 1], offsets, i,
                                        cs, sn, om)
    cx, cy = 0.0, 0.0
    for k in range(m):
        w = wgt[i, k]
        if w > 0.0:
            j = nbr[i, k]
            if om != 0.0:
                ox, oy = slot_at(offsets, j, cs, sn)
                fx, fy = call_one(law, phx - (y[j, X] - ox), phy - (y[j, Y] - oy),
                                  vix - (vel[j, 0] - slot_velocity_x(om, ox, oy)),
                                  viy - (vel[j, 1] - slot_velocity_y(om, ox, oy)), lp)
            else:
                fx, fy = call_one(law, phx - (y[j, X] - offsets[j, 0]),
                                  phy - (y[j, Y] - offsets[j, 1]), vix - vel[j, 0],
                                  viy - vel[j, 1], lp)
            cx -= w * fx
            cy -= w * fy
    w = tw[i]
    if w > 0.0:  # the target: ph_t = p_t
        fx, fy = call_one(law, phx - tgt[0], phy - tgt[1], vix - tgt[2], viy - tgt[3], lp)
        cx -= w * fx
        cy -= w * fy
    c[i, 0] = cx
    c[i, 1] = cy


@njit(cache=True)
def consensus_terms(y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw, wsum, c,
                    vel, cs=1.0, sn=0.0, om=0.0):
    """Weights (``eqn:adj``) and consensus terms ``c_i = -sum_j a_ij f(ph_i - ph_j,
    p'_i - p'_j)`` over each UAV's list and the target (serial: each unordered pair's term
    is evaluated once, from its lower-index end, and applied to both ends, ``c_i -= a_ij f``,
    ``c_j += a_ij f``, as the dense law; the terms a block at a time, :mod:`.pairs`; see
    :func:`consensus_terms_parallel`).

    Parameters
    ----------
    y : (n, >=4) states ``[x, y, v, phi, ...]``
    offsets : (n, 2) formation offsets ``P_i`` (``eqn:obj``)
    tgt : (>=4,) target ``[px, py, vx, vy, ...]``
    nbr, cnt : the neighbour list (:mod:`.neighbours`)
    R, sigma : range and decay (``eqn:adj``); ``floor``: target weight beyond ``R``
    law, lp : the law's compiled code (:data:`encircle.numerics.callbacks.LawCode`) and its
        parameters
    wgt : (n, cap) out, edge weights; ``tw (n,)`` out, target weights
    wsum : (n,) out, ``d_i = a_it + sum_j a_ij`` (diagonal of ``L_n + B_n``)
    c : (n, 2) out, consensus terms; ``vel (n, 2)`` out, ``p'_i = v [cos phi, sin phi]``
    cs, sn, om : float
        Cosine and sine of the slots' angle and their rotation rate (:mod:`.moving_slots`;
        ``om = 0``, the default: the fixed offsets).
    """
    n = y.shape[0]
    cap = nbr.shape[1]
    for i in range(n):
        vel[i, 0] = y[i, V] * np.cos(y[i, PHI])
        vel[i, 1] = y[i, V] * np.sin(y[i, PHI])
        c[i, 0] = 0.0
        c[i, 1] = 0.0
    # the pair terms a block at a time (.pairs): rows are walked in order, each linked pair
    # j > i (and the target) queued, and the queue evaluated and applied when a row might
    # not fit in it any more
    chunk = max(PAIR_CHUNK, 2 * (cap + 1))
    S = pad(2 * chunk)
    P = np.ones(BLOCKS * S)
    qi = np.empty(chunk, dtype=np.int64)
    qj = np.empty(chunk, dtype=np.int64)
    m = 0
    for i in range(n):
        if m + cap + 1 > chunk:
            apply_pair_terms(law, lp, P, S, m, qi, qj, c, n)
            m = 0
        k_end = _row_weights(i, y, tgt, nbr, cnt, R, sigma, floor, wgt, tw, wsum)
        # ph_i = p_i - P_i(t), p'_i - P'_i(t) (.moving_slots; the fixed P_i when om = 0)
        phx, phy, vix, viy = relative_state(y[i, X], y[i, Y], vel[i, 0], vel[i, 1], offsets,
                                            i, cs, sn, om)
        for k in range(k_end):
            j = nbr[i, k]
            w = wgt[i, k]
            if w > 0.0 and j > i:
                if om != 0.0:
                    ox, oy = slot_at(offsets, j, cs, sn)
                    m = queue_pair(P, S, qi, qj, m, i, j, w, phx - (y[j, X] - ox),
                                   phy - (y[j, Y] - oy),
                                   vix - (vel[j, 0] - slot_velocity_x(om, ox, oy)),
                                   viy - (vel[j, 1] - slot_velocity_y(om, ox, oy)))
                else:
                    m = queue_pair(P, S, qi, qj, m, i, j, w, phx - (y[j, X] - offsets[j, 0]),
                                   phy - (y[j, Y] - offsets[j, 1]), vel[i, 0] - vel[j, 0],
                                   vel[i, 1] - vel[j, 1])
        w = tw[i]
        if w > 0.0:  # the target: ph_t = p_t
            m = queue_pair(P, S, qi, qj, m, i, n, w, phx - tgt[0], phy - tgt[1],
                           vix - tgt[2], viy - tgt[3])
    apply_pair_terms(law, lp, P, S, m, qi, qj, c, n)


@njit(cache=True)
def warm_guess(t, hist, th, out):
    """Initial guess ``out (n, 2)`` for the exact solve at time ``t``: the linear extrapolation
    in time of the last two solves at distinct times, ``hist (2, n, 2)`` at times ``th (2,)``
    (``hist[1]`` the latest), or the latest when the times coincide. Across RK4 stages this
    cuts the initial residual from O(h) to O(h^2), and with it a third or more of the CG
    iterations."""
    n = out.shape[0]
    f = 0.0
    if th[1] != th[0] and np.isfinite(th[0]):
        f = (t - th[1]) / (th[1] - th[0])
        f = min(max(f, 0.0), 2.0)  # never extrapolate further than two intervals
    for i in range(n):
        out[i, 0] = hist[1, i, 0] + f * (hist[1, i, 0] - hist[0, i, 0])
        out[i, 1] = hist[1, i, 1] + f * (hist[1, i, 1] - hist[0, i, 1])


@njit(cache=True)
def warm_store(t, x, hist, th):
    """Record the solve ``x (n, 2)`` at time ``t`` in ``hist (2, n, 2)``, ``th (2,)`` (a new
    time shifts the history; the same time overwrites the latest)."""
    if t != th[1]:  # (copy_into: a slice assignment compiles numba's shape-error path)
        copy_into(hist[0], hist[1])
        th[0] = th[1]
    copy_into(hist[1], x)
    th[1] = t


class WarmStart:
    """History of exact solves for :func:`warm_guess` / :func:`warm_store`.

    Attributes
    ----------
    hist : (2, n, 2) the last two solves at distinct times
    th : (2,) their times (``-inf`` before the first)
    """

    def __init__(self, n: int):
        self.hist = np.zeros((2, n, 2))
        self.th = np.array([-np.inf, -np.inf])


@njit(cache=True, parallel=True)
def consensus_terms_parallel(y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw,
                             wsum, c, vel, cs=1.0, sn=0.0, om=0.0):
    """:func:`consensus_terms` in parallel over UAVs (``prange``; rows are independent, the
    list being full, at the price of evaluating each pair's term from both ends). Worth it
    only for large n on idle cores: a parallel region costs tens of microseconds, and
    milliseconds on an oversubscribed machine."""
    n = y.shape[0]
    for i in prange(n):
        vel[i, 0] = y[i, V] * np.cos(y[i, PHI])
        vel[i, 1] = y[i, V] * np.sin(y[i, PHI])
    for i in prange(n):
        _consensus_row(i, y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw, wsum,
                       c, vel, cs, sn, om)


@njit(cache=True)
def edge_list(nbr, cnt, wgt, rooted):
    """The linked pairs ``i < j`` between rooted UAVs, each once, by rows: ``(start, ej,
    ew)``, row ``i``'s pairs at ``start[i]:start[i+1]`` (half the lists' entries, so half the
    memory a product streams: the solve's products are memory-bound beyond a thousand
    UAVs). A rooted UAV's neighbours are all rooted, so no link joins a rooted UAV to an
    unrooted one."""
    n = nbr.shape[0]
    cap = nbr.shape[1]
    total = 0
    for i in range(n):
        total += min(cnt[i], cap)
    start = np.empty(n + 1, dtype=np.int64)
    ej = np.empty(total, dtype=np.int32)
    ew = np.empty(total)
    m = 0
    for i in range(n):
        start[i] = m
        if rooted[i] == 1:
            for k in range(min(cnt[i], cap)):
                j = nbr[i, k]
                w = wgt[i, k]
                if j > i and w > 0.0:
                    ej[m] = j
                    ew[m] = w
                    m += 1
    start[n] = m
    return start, ej[:m], ew[:m]


@njit(cache=True)
def edge_matvec(start, ej, ew, wsum, rooted, p, q):
    """``q = [(L_n + B_n) kron I2] p`` from the edge list of :func:`edge_list`: ``q_i = d_i
    p_i - sum_j a_ij p_j`` on rooted rows, each edge applied to both ends, ``q_i = p_i`` on
    unrooted rows (their identity block). Returns ``(p . q)`` per column ``(sx, sy)``."""
    n = p.shape[0]
    for i in range(n):
        d = wsum[i] if rooted[i] == 1 else 1.0
        q[i, 0] = d * p[i, 0]
        q[i, 1] = d * p[i, 1]
    for i in range(n):
        pix, piy = p[i, 0], p[i, 1]
        ax, ay = 0.0, 0.0
        for k in range(start[i], start[i + 1]):
            j, w = ej[k], ew[k]
            ax += w * p[j, 0]
            ay += w * p[j, 1]
            q[j, 0] -= w * pix
            q[j, 1] -= w * piy
        q[i, 0] -= ax
        q[i, 1] -= ay
    sx, sy = 0.0, 0.0
    for i in range(n):
        sx += p[i, 0] * q[i, 0]
        sy += p[i, 1] * q[i, 1]
    return sx, sy


@njit(cache=True)
def _cg_update(x, r, z, p, q, dinv, ax, ay, first, agg, Lc, bw, rc):
    """``x += alpha p``, ``r -= alpha q`` (skipped when ``first``), ``z = M^-1 r``; returns
    ``r . z`` and ``r . r`` per column."""
    n = x.shape[0]
    rrx, rry = 0.0, 0.0
    for i in range(n):
        if not first:
            x[i, 0] += ax * p[i, 0]
            x[i, 1] += ay * p[i, 1]
            r[i, 0] -= ax * q[i, 0]
            r[i, 1] -= ay * q[i, 1]
        rrx += r[i, 0] * r[i, 0]
        rry += r[i, 1] * r[i, 1]
    apply_two_level(r, dinv, agg, Lc, bw, z, rc)
    rzx, rzy = 0.0, 0.0
    for i in range(n):
        rzx += r[i, 0] * z[i, 0]
        rzy += r[i, 1] * z[i, 1]
    return rzx, rzy, rrx, rry


@njit(cache=True)
def _cg_direction(p, z, bx, by):
    n = p.shape[0]
    for i in range(n):
        p[i, 0] = z[i, 0] + bx * p[i, 0]
        p[i, 1] = z[i, 1] + by * p[i, 1]


@njit(cache=True)
def cg_solve(nbr, cnt, wgt, wsum, rooted, b, x, tol, maxiter, work, agg, Lc, bw):
    """Solve ``[(L_n + B_n) kron I2] x = b`` on the rooted UAVs by preconditioned conjugate
    gradients, one independent CG per column (x and y): Jacobi, or Jacobi plus a coarse
    correction (:mod:`.preconditioner`).

    Parameters
    ----------
    nbr, cnt, wgt : the neighbour list and its weights; ``wsum (n,)`` the diagonal ``d_i``
    rooted : (n+1,) int64, rooted flags; unrooted rows get ``x_i = 0``
    b : (n, 2) right-hand side (0 on unrooted rows)
    x : (n, 2) in: initial guess (warm start), out: the solution
    tol : float, relative residual tolerance ``||b - G x||_2 <= tol ||b||_2`` per column
    maxiter : int, iteration limit (per call, both columns together)
    work : (>=5, n, 2) work array (rows 1-4 used; row 0 may hold ``b``)
    agg, Lc, bw : the two-level preconditioner from
        :func:`~encircle.numerics.preconditioner.build_two_level` (``Lc``: the band of its
        factor, :func:`~encircle.numerics.preconditioner.band_view`); ``Lc`` of shape ``(0, 0)``
        for Jacobi alone

    Returns
    -------
    iterations : int
        Matrix-vector products done (excluding the residual checks).
    relres : float
        Largest relative *true* residual ``||b - G x|| / ||b||`` over the columns at exit
        (recomputed, not the recursion's), 0 when ``b = 0``.
    """
    n = x.shape[0]
    r, z, p, q = work[1], work[2], work[3], work[4]
    es, ej, ew = edge_list(nbr, cnt, wgt, rooted)
    rc = np.empty((Lc.shape[0], 2))
    dinv = np.empty(n)
    bbx, bby = 0.0, 0.0
    for i in range(n):
        if rooted[i] == 1 and wsum[i] > 0.0:
            dinv[i] = 1.0 / wsum[i]
        else:
            dinv[i] = 1.0
            x[i, 0] = 0.0
            x[i, 1] = 0.0
        bbx += b[i, 0] * b[i, 0]
        bby += b[i, 1] * b[i, 1]
    tx2 = tol * tol * bbx
    ty2 = tol * tol * bby
    its = 0
    for restart in range(4):
        # true residual r = b - G x
        edge_matvec(es, ej, ew, wsum, rooted, x, q)
        for i in range(n):
            r[i, 0] = b[i, 0] - q[i, 0]
            r[i, 1] = b[i, 1] - q[i, 1]
        rzx, rzy, rrx, rry = _cg_update(x, r, z, p, q, dinv, 0.0, 0.0, True, agg, Lc, bw, rc)
        donex = rrx <= tx2
        doney = rry <= ty2
        if (donex and doney) or its >= maxiter:
            break
        for i in range(n):
            p[i, 0] = z[i, 0]
            p[i, 1] = z[i, 1]
        while its < maxiter and not (donex and doney):
            pqx, pqy = edge_matvec(es, ej, ew, wsum, rooted, p, q)
            its += 1
            ax = 0.0 if donex or pqx <= 0.0 else rzx / pqx
            ay = 0.0 if doney or pqy <= 0.0 else rzy / pqy
            nrzx, nrzy, rrx, rry = _cg_update(x, r, z, p, q, dinv, ax, ay, False, agg, Lc, bw,
                                                rc)
            donex = donex or rrx <= tx2
            doney = doney or rry <= ty2
            bx = 0.0 if donex or rzx == 0.0 else nrzx / rzx
            by = 0.0 if doney or rzy == 0.0 else nrzy / rzy
            rzx, rzy = nrzx, nrzy
            _cg_direction(p, z, bx, by)
    # the true residual at exit (r holds it unless the recursion ran last)
    edge_matvec(es, ej, ew, wsum, rooted, x, q)
    rrx, rry = 0.0, 0.0
    for i in range(n):
        ex = b[i, 0] - q[i, 0]
        ey = b[i, 1] - q[i, 1]
        rrx += ex * ex
        rry += ey * ey
    rel = 0.0
    if bbx > 0.0:
        rel = max(rel, np.sqrt(rrx / bbx))
    if bby > 0.0:
        rel = max(rel, np.sqrt(rry / bby))
    return its, rel


@njit(cache=True)
def jacobi_rounds(nbr, cnt, wgt, wsum, b, x0, m, x, tmp):
    """``m`` Jacobi sweeps ``x <- D^-1 (b + A x)`` from ``x0 (n, 2)``: ``m`` rounds of
    neighbour-to-neighbour messages, each UAV sending its current estimate of ``p''_i``.

    The fixed point is the exact solve's. The error contracts by the Jacobi iteration matrix
    ``J = D^-1 A`` per round, with ``||J||_inf = max_i (1 - a_it / d_i) <= 1``, so the error's
    max-norm never grows, and ``rho(J) < 1`` on every rooted group (irreducible, diagonally
    dominant with a strict row): the rounds converge, slowly when ``rho(J)`` is near 1. UAVs
    with no neighbour (``d_i = 0``) get 0. Writes ``x (n, 2)``; ``tmp (n, 2)`` is work.
    """
    n = x.shape[0]
    cap = nbr.shape[1]
    for i in range(n):
        x[i, 0] = x0[i, 0]
        x[i, 1] = x0[i, 1]
    for _ in range(m):
        _jacobi_sweep(nbr, cnt, wgt, wsum, b, x, tmp, cap)
        for i in range(n):
            x[i, 0] = tmp[i, 0]
            x[i, 1] = tmp[i, 1]


@njit(cache=True, inline="always")
def jacobi_row(i, nbr, cnt, wgt, wsum, b, x, cap):
    """UAV ``i``'s Jacobi update ``(b_i + sum_j a_ij x_j) / d_i`` from its neighbours'
    messages ``x``, one round (``wsum[i] > 0``)."""
    sx, sy = b[i, 0], b[i, 1]
    for k in range(min(cnt[i], cap)):
        w = wgt[i, k]
        if w > 0.0:
            j = nbr[i, k]
            sx += w * x[j, 0]
            sy += w * x[j, 1]
    return sx / wsum[i], sy / wsum[i]


@njit(cache=True)
def _jacobi_sweep(nbr, cnt, wgt, wsum, b, x, out, cap):
    for i in range(x.shape[0]):
        if wsum[i] > 0.0:
            out[i, 0], out[i, 1] = jacobi_row(i, nbr, cnt, wgt, wsum, b, x, cap)
        else:
            out[i, 0] = 0.0
            out[i, 1] = 0.0


@njit(cache=True)
def chebyshev_rounds(nbr, cnt, wgt, wsum, b, x0, m, rho, x, tmp):
    """``m`` rounds of Chebyshev semi-iteration on the Jacobi splitting ``D x = A x + b``
    from ``x0 (n, 2)`` (Golub & Varga 1961; Saad, *Iterative Methods for Sparse Linear
    Systems*, 2nd ed., Alg. 12.1, for ``x = J x + f``, ``J = D^-1 A``, ``f = D^-1 b``, the
    spectrum of ``J`` in ``[-rho, rho]``)::

        x_1 = J x_0 + f,   x_(k+1) = w_(k+1) (J x_k + f - x_(k-1)) + x_(k-1),
        w_2 = 1 / (1 - rho^2 / 2),   w_(k+1) = 1 / (1 - rho^2 w_k / 4)

    Each round is one message per UAV (its current estimate ``x_k,i``), as in
    :func:`jacobi_rounds`; UAV ``i`` also keeps its own ``x_(k-1),i``. The error is
    ``T_m(J / rho) / T_m(1 / rho) e_0`` (``T_m`` the Chebyshev polynomial), which is below
    ``e_0`` in size for every real eigenvalue in ``(-1, 1)`` whatever ``0 < rho < 1``.
    ``m = 1`` is one Jacobi round. Writes ``x (n, 2)``; ``tmp (n, 2)`` is work.
    """
    n = x.shape[0]
    cap = nbr.shape[1]
    for i in range(n):
        tmp[i, 0] = x0[i, 0]
        tmp[i, 1] = x0[i, 1]
    _jacobi_sweep(nbr, cnt, wgt, wsum, b, tmp, x, cap)  # x_1
    omega = 1.0
    for k in range(1, m):
        omega = 1.0 / (1.0 - 0.5 * rho * rho) if k == 1 else 1.0 / (1.0 - 0.25 * rho * rho * omega)
        if k % 2 == 1:  # x_(k+1) over tmp (x_(k-1)) from x (x_k)
            _chebyshev_step(nbr, cnt, wgt, wsum, b, x, tmp, omega, cap)
        else:
            _chebyshev_step(nbr, cnt, wgt, wsum, b, tmp, x, omega, cap)
    if m % 2 == 0:  # the last estimate is in tmp
        for i in range(n):
            x[i, 0] = tmp[i, 0]
            x[i, 1] = tmp[i, 1]


@njit(cache=True)
def _chebyshev_step(nbr, cnt, wgt, wsum, b, cur, prev, omega, cap):
    # row i of prev (x_(k-1)) is read by UAV i alone: overwritten in place by x_(k+1)
    for i in range(cur.shape[0]):
        if wsum[i] > 0.0:
            jx, jy = jacobi_row(i, nbr, cnt, wgt, wsum, b, cur, cap)
            prev[i, 0] = omega * (jx - prev[i, 0]) + prev[i, 0]
            prev[i, 1] = omega * (jy - prev[i, 1]) + prev[i, 1]
        else:
            prev[i, 0] = 0.0
            prev[i, 1] = 0.0


@njit(cache=True)
def rounds_residual(nbr, cnt, wgt, wsum, b, rooted, x, floor=0.0):
    """Relative residual ``||b - (D - A) x||_2 / max(||b||_2, floor ||d||_2)`` over the
    rooted UAVs (``d = wsum``), the larger over the two columns: what the UAVs learn from one
    more round of messages after the rounds (as :func:`encircle.engine.rhs.rounds_residual`;
    ``floor``: ``rounds_floor``, m/s^2)."""
    cap = nbr.shape[1]
    rrx, rry, bbx, bby, dd = 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(x.shape[0]):
        if rooted[i] == 0:
            continue
        rx = b[i, 0] - wsum[i] * x[i, 0]
        ry = b[i, 1] - wsum[i] * x[i, 1]
        for k in range(min(cnt[i], cap)):
            w = wgt[i, k]
            if w > 0.0:
                j = nbr[i, k]
                rx += w * x[j, 0]
                ry += w * x[j, 1]
        rrx += rx * rx
        rry += ry * ry
        bbx += b[i, 0] * b[i, 0]
        bby += b[i, 1] * b[i, 1]
        dd += wsum[i] * wsum[i]
    return relative_residual(rrx, rry, bbx, bby, floor * floor * dd)


@njit(cache=True)
def _apply_inputs(y, par, acc, vel, u, exact, rooted):
    """``u_i = M_i^-1 p''_i`` (``eqn:model``), limits and the speed bound, then the applied
    ``acc = M_i u_i`` (as the dense law)."""
    for i in range(y.shape[0]):
        u[i, 0], u[i, 1], acc[i, 0], acc[i, 1] = apply_input(
            y[i, V], np.cos(y[i, PHI]), np.sin(y[i, PHI]), acc[i, 0], acc[i, 1],
            exact and rooted[i] == 0, par, i)


@njit(cache=True)
def tail_control_law(y, par, tgt, nbr, cnt, u, acc, rooted, guess, work):
    """The law on the formation's exact tail (:mod:`.formation_tail`) over neighbour lists:
    ``c = 0``, so ``p''_i = p''_t`` for every UAV (also into ``guess``, the exact solve's
    warm start), then what :func:`sparse_control_law` applies: the limits, the speed bound
    and the safety filter. The lists need no rebuild there: the UAVs' relative positions are
    those of the slots."""
    vel = work[5]
    for i in range(y.shape[0]):
        vel[i, 0] = y[i, V] * np.cos(y[i, PHI])
        vel[i, 1] = y[i, V] * np.sin(y[i, PHI])
    tail_accelerations(tgt, acc, rooted)
    for i in range(y.shape[0]):
        guess[i, 0] = acc[i, 0]
        guess[i, 1] = acc[i, 1]
    _apply_inputs(y, par, acc, vel, u, True, rooted)
    if par[SF_KIND] > 0.0:
        list_filter(y, par, vel, nbr, cnt, u, acc)


@njit(cache=True)
def sparse_control_law(y, par, offsets, tgt, law, lp, nbr, cnt, R, sigma, floor, mode,
                       acc_mem, guess, tol, maxiter, m_rounds, u, acc, rooted, wgt, tw, wsum,
                       work, agg, Lc, bw, parallel=False, cs=1.0, sn=0.0, om=0.0):
    """Inputs of every UAV at state ``y`` over neighbour lists: what the dense
    :func:`~encircle.engine.rhs.control_law` writes, in O(n d).

    Parameters
    ----------
    y : (n, >=4) states ``[x, y, v, phi, ...]`` (``eqn:model``)
    par : (NPAR,) the run's packed parameters (:mod:`encircle.engine.layout`; speed bounds and limits used)
    offsets : (n, 2) formation offsets (``eqn:obj``)
    tgt : (6,) target ``[px, py, vx, vy, ax, ay]`` at this time
    law, lp : the law's compiled code (:data:`encircle.numerics.callbacks.LawCode`) and its
        parameters (module docstring)
    nbr, cnt : neighbour list with candidates within at least ``R`` (:mod:`.neighbours`)
    R, sigma : range and decay (``eqn:adj``); ``floor``: target weight beyond ``R``
        (0: the paper's; see :data:`.neighbours.TARGET_LINKS`)
    mode : int, ``MODE_EXACT``, ``MODE_PREVIOUS``, ``MODE_TARGET``, ``MODE_ROUNDS`` or
        ``MODE_CHEBYSHEV`` (its bound ``par[RHO_BOUND]``)
    acc_mem : (n, 2) previous applied accelerations (``MODE_PREVIOUS``, ``MODE_ROUNDS``)
    guess : (n, 2) in: warm start of the exact solve; out: its (unsaturated) solution
    tol, maxiter : CG relative residual tolerance and iteration limit (``MODE_EXACT``)
    m_rounds : int, message rounds (``MODE_ROUNDS``, ``MODE_CHEBYSHEV``)
    u : (n, 2) out, applied ``[v', phi']``
    acc : (n, 2) out, applied ``p''``
    rooted : (n+1,) int64 out, 1 where a UAV has a path to the target (target: 1)
    wgt, tw, wsum : (n, cap), (n,), (n,) out: edge and target weights, degrees ``d_i``
    work : (8, n, 2) work array (:func:`new_work`)
    agg, Lc, bw : the exact solve's preconditioner (:func:`cg_solve`)
    parallel : bool
        Consensus terms in parallel over UAVs (:func:`consensus_terms_parallel`); the
        solve is serial (its per-iteration work is too small to share).
    cs, sn, om : float
        Cosine and sine of the slots' angle and their rotation rate (:mod:`.moving_slots`;
        ``om = 0``, the default: fixed slots).

    Returns
    -------
    iterations : int
        CG matrix-vector products (0 outside ``MODE_EXACT``).
    relres : float
        CG's final relative true residual in ``MODE_EXACT``; the relative residual after the
        rounds (:func:`rounds_residual`) in ``MODE_ROUNDS`` and ``MODE_CHEBYSHEV``; else 0.
    """
    n = y.shape[0]
    b = work[0]
    vel = work[5]
    tmp = work[6]
    c = work[7]
    if parallel:
        consensus_terms_parallel(y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw,
                                 wsum, c, vel, cs, sn, om)
    else:
        consensus_terms(y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, wgt, tw, wsum, c,
                        vel, cs, sn, om)
    if om != 0.0:  # the slots' accelerations in the solve's right-hand side (.moving_slots)
        list_slot_terms(n, nbr, cnt, wgt, tw, offsets, cs, sn, om, c)
    rooted_bfs(nbr, cnt, wgt, tw, rooted)
    its, rel = 0, 0.0
    # desired accelerations p''_i: d_i p''_i - sum_j a_ij p''_j = a_it p''_t + c_i
    for i in range(n):
        b[i, 0] = tw[i] * tgt[4] + c[i, 0]
        b[i, 1] = tw[i] * tgt[5] + c[i, 1]
    if mode == MODE_EXACT:
        # [(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c  (reading decision 3)
        for i in range(n):
            if rooted[i] == 0:  # no path to the target: the group holds speed and heading
                b[i, 0] = 0.0
                b[i, 1] = 0.0
        its, rel = cg_solve(nbr, cnt, wgt, wsum, rooted, b, guess, tol, maxiter, work, agg, Lc,
                            bw)
        for i in range(n):
            acc[i, 0] = guess[i, 0]
            acc[i, 1] = guess[i, 1]
    elif mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV:
        if mode == MODE_ROUNDS:
            jacobi_rounds(nbr, cnt, wgt, wsum, b, acc_mem, m_rounds, acc, tmp)
        else:
            chebyshev_rounds(nbr, cnt, wgt, wsum, b, acc_mem, m_rounds if n > 1 else 1,
                             par[RHO_BOUND], acc, tmp)
        rel = rounds_residual(nbr, cnt, wgt, wsum, b, rooted, acc, par[ROUNDS_FLOOR])
    else:
        if mode == MODE_PREVIOUS:
            jacobi_rounds(nbr, cnt, wgt, wsum, b, acc_mem, 1, acc, tmp)
        else:  # MODE_TARGET: neighbours' accelerations count as zero
            for i in range(n):
                if wsum[i] > 0.0:
                    acc[i, 0] = b[i, 0] / wsum[i]
                    acc[i, 1] = b[i, 1] / wsum[i]
                else:
                    acc[i, 0] = 0.0
                    acc[i, 1] = 0.0
    _apply_inputs(y, par, acc, vel, u, mode == MODE_EXACT, rooted)
    if par[SF_KIND] > 0.0:  # the safety filter (encircle.model.safety), over the lists
        list_filter(y, par, vel, nbr, cnt, u, acc)
    return its, rel
