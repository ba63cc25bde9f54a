"""The closed-loop right-hand side, compiled: the consensus structure of the paper's
controllers (``eqn:controlIP``, ``eqn:controllerCJ``) around a law's pair term
(:mod:`encircle.model.laws.base`), the UAV model (``eqn:model``) and the speed observer (reading
decision 5) for one run.

Arguments are bundled: ``model = (par, lp, offsets, ttab, noise, env)`` — the run's engine
parameters ``(NPAR,)`` (:data:`.layout.SLOTS`), the law's kernel parameters, the desired
offsets ``(n, 2)``, the tabulated target ``(K, 6)`` and the observer's noise ``(Kn, n, 3)`` —
and ``work = (u, acc, acc_mem, u_hold, rooted, W, G, c, tgt, P, IJ)`` from
:func:`work_arrays`.
The closed loop over either the dense or the large-swarm path is :func:`.swarm.closed_loop`.
``law`` is the law's compiled code (its callbacks' addresses,
:mod:`encircle.numerics.callbacks`). States are ``y: (n, NSTATE)``.
"""

import numpy as np
from numba import njit

from encircle.model.dynamics import bank_angle, roll_limited, saturate_input, turn_limit
from encircle.model.graph import edge_weight, edge_weights
from encircle.model.observers import observer_correction
from encircle.numerics.kernels import (
    JACOBI_MAX,
    hermite_basis,
    jacobi_eigenvalues,
    least_eigenvalue,
    table_interval,
)
from encircle.engine.fleet import accel_of, bank_of, roll_of, turn_of
from encircle.engine.speed_bound import speed_bounds
from encircle.engine.moving_slots import (
    dense_slot_terms,
    relative_state,
    slot_at,
    slot_turn,
    slot_velocity_x,
    slot_velocity_y,
)
from encircle.engine.safety_filter import dense_filter
from encircle.engine.formation_tail import on_formation_tail, tail_accelerations
from encircle.numerics.pairs import BLOCKS, T0, apply_pair_terms, pad, queue_pair
from encircle.numerics.vecmath import lanes
from encircle.engine.layout import (
    L1,
    L2,
    FLEET,
    MAXROLL,
    MODE,
    MODE_CHEBYSHEV,
    MODE_EXACT,
    MODE_PREVIOUS,
    MODE_ROUNDS,
    NOISE_PERIOD,
    OBS,
    ORBIT,
    OTAU,
    PHI,
    RANGE,
    RHO_BOUND,
    ROUNDS,
    ROUNDS_FLOOR,
    ROUNDS_TOL,
    SF_KIND,
    SIGMA,
    TAB_H,
    TLINK,
    TS,
    V,
    VH,
    X,
    Y,
    ZH,
)

__all__ = ["DENSE_WORK", "work_arrays", "target_at", "kinematics", "control_law", "consensus_terms", "rooted_by_rows", "exact_accelerations",
           "sweep_accelerations", "rounds_residual", "relative_residual", "count_short",
           "apply_input", "target_floor", "lambda2", "laplacian_at", "laplacian_of", "laplacian_lambda2", "lambda2_space",
           "held_input", "roll_limit_hold",
           "derivatives", "observer_rhs"]


#: entries of the dense path's work tuple (the large-swarm path's has more)
DENSE_WORK = 11


@njit(cache=True, error_model="numpy")
def work_arrays(n):
    """Work arrays of one run: inputs ``u``, accelerations ``acc``, control memory
    (previous accelerations ``acc_mem``, held inputs ``u_hold``), connectivity flags
    ``rooted (n+1,)``, weights ``W (n+1, n+1)``, the solve's matrix ``G (n, n)``, consensus
    terms and kinematics cache ``c (n, 10)`` (``c[:, 6:8]``: the speed observer's origin,
    :mod:`.observer_frame`, 0 in the paper's frame; ``c[:, 8]``: 1 where the observer is on
    its exact finite-time tail, :mod:`.observer_tail`; ``c[:, 9]``: 1 while the swarm is on
    the formation's exact tail, :mod:`.formation_tail`), the target's state ``tgt (6,)``, the pair
    buffer ``P`` (:mod:`.pairs`) and its pairs' indices ``IJ (2, n (n+1) / 2 + 1)`` (the
    last column is no pair's: ``IJ[0, -1]`` counts the rounds modes' law evaluations short
    of rounds, :func:`count_short`)."""
    npairs = n * (n + 1) // 2
    return (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)),
            np.zeros(n + 1, dtype=np.int64), np.zeros((n + 1, n + 1)), np.zeros((n, n)),
            np.zeros((n, 10)), np.zeros(6), np.ones(BLOCKS * pad(2 * npairs)),
            np.zeros((2, npairs + 1), dtype=np.int64))


@njit(cache=True, error_model="numpy", inline="always")
def target_at(t, ttab, h, out):
    """Target ``[px, py, vx, vy, ax, ay]`` at time ``t`` into ``out (6,)``: cubic Hermite for
    position and velocity, linear for acceleration; exact at table nodes."""
    k, th = table_interval(t, h, ttab.shape[0])
    h00, h10, h01, h11 = hermite_basis(th)
    for d in range(2):
        out[d] = (h00 * ttab[k, d] + h10 * h * ttab[k, 2 + d]
                  + h01 * ttab[k + 1, d] + h11 * h * ttab[k + 1, 2 + d])
        out[2 + d] = (h00 * ttab[k, 2 + d] + h10 * h * ttab[k, 4 + d]
                      + h01 * ttab[k + 1, 2 + d] + h11 * h * ttab[k + 1, 4 + d])
        out[4 + d] = (1.0 - th) * ttab[k, 4 + d] + th * ttab[k + 1, 4 + d]


@njit(cache=True, error_model="numpy", inline="always")
def kinematics(y, c):
    """Cache per-UAV ``cos phi, sin phi, v cos phi, v sin phi`` in ``c[:, 2:6]``."""
    for i in range(y.shape[0]):
        ci, si = np.cos(y[i, PHI]), np.sin(y[i, PHI])
        c[i, 2] = ci
        c[i, 3] = si
        c[i, 4] = y[i, V] * ci
        c[i, 5] = y[i, V] * si


@njit(cache=True, error_model="numpy", inline="always")
def target_floor(par):
    """The least weight of a UAV's link to the target (``eqn:adj``): under
    ``graph.target_link = "broadcast"`` ``exp(-sigma)``, that of a link at ``r = R``, so the
    target is heard at any distance; else 0 (the paper's range-limited link)."""
    return np.exp(-par[SIGMA]) if par[TLINK] > 0.0 else 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def control_law(t, y, model, work, law):
    """Inputs of every UAV at state ``y``, after actuator limits and the speed bound.

    Writes ``u (n, 2)`` = applied ``[v', phi']``, ``acc (n, 2)`` = applied ``p''``,
    ``rooted (n+1,)`` = 1 where a UAV has a path to the target (the target itself is 1).
    ``acc_mem (n, 2)`` holds neighbours' accelerations for the ``"previous"`` mode.
    ``c[:, 2:6]`` must hold :func:`kinematics` of ``y``.
    """
    par, lp, offsets, ttab = model[0], model[1], model[2], model[3]
    u, acc, acc_mem, u_hold, rooted, W, G, c, tgt, P, IJ = work
    n = y.shape[0]
    R, sgm = par[RANGE], par[SIGMA]
    floor = target_floor(par)
    mode = int(par[MODE])
    target_at(t, ttab, par[TAB_H], tgt)
    tail = on_formation_tail(c)  # the swarm on its slots, exactly (.formation_tail)
    if not tail:
        om = par[ORBIT]  # the slots' rotation rate (encircle.model.orbit; 0: fixed slots)
        cs, sn = slot_turn(t, om)
        consensus_terms(y, offsets, tgt, R, sgm, floor, law, lp, W, c, P, IJ, cs, sn, om)
        if om != 0.0:  # the slots' accelerations in the solve's right-hand side
            dense_slot_terms(n, W, offsets, cs, sn, om, c)  # (.moving_slots)
        # which UAVs have a path to the target (Theorem 1's spanning-tree condition)
        rooted_by_rows(n, W, rooted)

    # desired accelerations p''_i: W_i p''_i - sum_j a_ij p''_j = a_it p''_t + c_i
    if tail:  # c = 0: p''_i = p''_t
        tail_accelerations(tgt, acc, rooted)
    elif mode == MODE_EXACT:
        exact_accelerations(n, W, rooted, c, tgt, G, acc)
    else:
        # "previous" (one Jacobi sweep from the last sample), "rounds" (several), "target"
        # (none: neighbours' accelerations count as zero)
        sweep_accelerations(n, W, c, tgt, acc_mem, G, acc, mode, int(par[ROUNDS]),
                            par[RHO_BOUND])
        if mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV:
            count_short(n, W, c, tgt, rooted, acc, par[ROUNDS_TOL], par[ROUNDS_FLOOR], IJ)

    # u_i = M_i^-1 p''_i (eqn:model), then limits and the speed bound
    for i in range(n):
        u[i, 0], u[i, 1], acc[i, 0], acc[i, 1] = apply_input(
            y[i, V], c[i, 2], c[i, 3], acc[i, 0], acc[i, 1],
            mode == MODE_EXACT and rooted[i] == 0, par, i)
    if par[SF_KIND] > 0.0:  # the safety filter (encircle.model.safety), over all pairs
        dense_filter(y, par, c, u, acc)


@njit(cache=True, error_model="numpy", inline="always")
def consensus_terms(y, offsets, tgt, R, sgm, floor, law, lp, W, c, P, IJ, cs=1.0, sn=0.0,
                    om=0.0):
    """Pairwise weights ``W`` (``eqn:adj``; the target's at least ``floor``) and consensus
    terms ``c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j)`` into ``c[:, :2]``, the law's
    pair term ``f`` evaluated for the linked pairs as one block (:mod:`.pairs`), each
    unordered pair once (``f`` is odd). ``c[:, 2:6]`` must hold :func:`kinematics` of
    ``y``. ``cs, sn, om``: cosine and sine of the slots' angle and their rotation rate
    (:mod:`.moving_slots`; ``om = 0``, the default: the fixed offsets)."""
    n = y.shape[0]
    S = P.shape[0] // BLOCKS
    # the weights of every pair (eqn:adj), the exponentials as one vector (scratch blocks)
    k = 0
    for i in range(n):
        for j in range(i + 1, n + 1):
            if j < n:
                dx, dy = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
            else:  # the target
                dx, dy = y[i, X] - tgt[0], y[i, Y] - tgt[1]
            P[T0 * S + k] = np.sqrt(dx * dx + dy * dy)
            k += 1
    for q in range(k, pad(k)):
        P[T0 * S + q] = 0.0
    edge_weights(P, T0 * S, (T0 + 1) * S, lanes(k), R, sgm)
    for i in range(n):
        c[i, 0] = 0.0
        c[i, 1] = 0.0
        W[i, i] = 0.0
    W[n, n] = 0.0
    m = 0
    k = 0
    for i in range(n):
        # ph_i = p_i - P_i(t), p'_i - P'_i(t) (.moving_slots; the fixed P_i when om = 0)
        phx, phy, vix, viy = relative_state(y[i, X], y[i, Y], c[i, 4], c[i, 5], offsets, i,
                                            cs, sn, om)
        for j in range(i + 1, n + 1):
            w = P[(T0 + 1) * S + k]
            k += 1
            if j == n and w < floor:
                w = floor
            W[i, j] = w
            W[j, i] = w
            if w > 0.0:
                if j < n:
                    qx, qy = y[j, X] - offsets[j, 0], y[j, Y] - offsets[j, 1]
                    vjx, vjy = c[j, 4], c[j, 5]
                    if om != 0.0:
                        ox, oy = slot_at(offsets, j, cs, sn)
                        qx, qy = y[j, X] - ox, y[j, Y] - oy
                        vjx -= slot_velocity_x(om, ox, oy)
                        vjy -= slot_velocity_y(om, ox, oy)
                else:  # the target: its offset is zero (ph_t = p_t)
                    qx, qy = tgt[0], tgt[1]
                    vjx, vjy = tgt[2], tgt[3]
                m = queue_pair(P, S, IJ[0], IJ[1], m, i, j, w, phx - qx, phy - qy,
                               vix - vjx, viy - vjy)
    apply_pair_terms(law, lp, P, S, m, IJ[0], IJ[1], c, n)


@njit(cache=True, error_model="numpy", inline="always")
def _dense_jacobi_row(i, n, W, c, tgt, x):
    """UAV ``i``'s Jacobi update ``(a_it p''_t + c_i + sum_j a_ij x_j) / d_i`` from the
    messages ``x (n, >=2)`` (0 with no neighbour at all)."""
    wsum = W[i, n]
    ax = W[i, n] * tgt[4] + c[i, 0]
    ay = W[i, n] * tgt[5] + c[i, 1]
    for j in range(n):
        if j != i:
            wsum += W[i, j]
            ax += W[i, j] * x[j, 0]
            ay += W[i, j] * x[j, 1]
    if wsum > 0.0:
        return ax / wsum, ay / wsum
    return 0.0, 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _dense_chebyshev_step(n, W, c, tgt, cur, prev, omega):
    """One Chebyshev round ``x_(k+1) = omega (J x_k + f - x_(k-1)) + x_(k-1)`` (Saad,
    Alg. 12.1) written over ``prev`` (``x_(k-1)``; row ``i`` of it is read by UAV ``i``
    alone), from the messages ``cur`` (``x_k``)."""
    for i in range(n):
        jx, jy = _dense_jacobi_row(i, n, W, c, tgt, cur)
        if jx == 0.0 and jy == 0.0 and _dense_degree(i, n, W) == 0.0:
            prev[i, 0] = 0.0  # no neighbour at all: holds (as the Jacobi rounds)
            prev[i, 1] = 0.0
        else:
            prev[i, 0] = omega * (jx - prev[i, 0]) + prev[i, 0]
            prev[i, 1] = omega * (jy - prev[i, 1]) + prev[i, 1]


@njit(cache=True, error_model="numpy", inline="always")
def _dense_degree(i, n, W):
    """``d_i = a_it + sum_j a_ij``."""
    d = W[i, n]
    for j in range(n):
        if j != i:
            d += W[i, j]
    return d


@njit(cache=True, error_model="numpy", inline="always")
def _dense_chebyshev(n, W, c, tgt, acc_mem, G, acc, rounds, rho):
    """``rounds`` rounds of Chebyshev semi-iteration (:mod:`encircle.model.laws.base`) from
    ``x_0 = acc_mem`` into ``acc``; ``G[:, :2]`` holds the other of the two estimates a UAV
    keeps (``n >= 2``)."""
    for i in range(n):
        G[i, 0] = acc_mem[i, 0]
        G[i, 1] = acc_mem[i, 1]
    for i in range(n):  # x_1 = J x_0 + f: one Jacobi round
        acc[i, 0], acc[i, 1] = _dense_jacobi_row(i, n, W, c, tgt, G)
    omega = 1.0
    for k in range(1, rounds):
        omega = 1.0 / (1.0 - 0.5 * rho * rho) if k == 1 else 1.0 / (1.0 - 0.25 * rho * rho * omega)
        if k % 2 == 1:  # x_(k+1) into G (x_(k-1)), from acc (x_k)
            _dense_chebyshev_step(n, W, c, tgt, acc, G, omega)
        else:
            _dense_chebyshev_step(n, W, c, tgt, G, acc, omega)
    if rounds % 2 == 0:  # the last estimate is in G
        for i in range(n):
            acc[i, 0] = G[i, 0]
            acc[i, 1] = G[i, 1]


@njit(cache=True, error_model="numpy", inline="always")
def rounds_residual(n, W, c, tgt, rooted, x, floor=0.0):
    """Relative residual ``||b - (D - A) x||_2 / max(||b||_2, floor ||d||_2)`` of the
    neighbour-acceleration system (``b_i = a_it p''_t + c_i``, ``d_i`` the row sums of
    ``D``), the larger over the two columns, over the UAVs with a path to the target (the
    others' system has no solution): what the UAVs learn from one more round of messages.
    ``floor`` (m/s^2, ``rounds_floor``) is the least acceleration demand the residual is
    measured against: in formation ``b`` tends to 0 and so does the residual left by
    warm-started rounds, but not their ratio. With both 0 it is ``||r||`` itself."""
    rrx, rry, bbx, bby, dd = 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        if rooted[i] == 0:
            continue
        wsum = W[i, n]
        bx = W[i, n] * tgt[4] + c[i, 0]
        by = W[i, n] * tgt[5] + c[i, 1]
        rx, ry = bx, by
        for j in range(n):
            if j != i:
                wsum += W[i, j]
                rx += W[i, j] * x[j, 0]
                ry += W[i, j] * x[j, 1]
        rx -= wsum * x[i, 0]
        ry -= wsum * x[i, 1]
        rrx += rx * rx
        rry += ry * ry
        bbx += bx * bx
        bby += by * by
        dd += wsum * wsum
    return relative_residual(rrx, rry, bbx, bby, floor * floor * dd)


@njit(cache=True, error_model="numpy", inline="always")
def relative_residual(rrx, rry, bbx, bby, ff):
    """``max`` over the columns of ``sqrt(rr / max(bb, ff))`` (``sqrt(rr)`` where both are
    0): :func:`rounds_residual` from its sums of squares."""
    bbx, bby = max(bbx, ff), max(bby, ff)
    ex = np.sqrt(rrx / bbx) if bbx > 0.0 else np.sqrt(rrx)
    ey = np.sqrt(rry / bby) if bby > 0.0 else np.sqrt(rry)
    return max(ex, ey)


@njit(cache=True, error_model="numpy", inline="always")
def count_short(n, W, c, tgt, rooted, acc, tol, floor, IJ):
    """Count in ``IJ[0, -1]`` a rounds-mode evaluation whose :func:`rounds_residual` after
    the rounds (of the desired ``acc``, before the limits; ``floor``: ``rounds_floor``)
    exceeds ``tol``."""
    if rounds_residual(n, W, c, tgt, rooted, acc, floor) > tol:
        IJ[0, IJ.shape[1] - 1] += 1


@njit(cache=True, error_model="numpy", inline="always")
def sweep_accelerations(n, W, c, tgt, acc_mem, G, acc, mode, rounds, rho):
    """Neighbour accelerations without the global solve, into ``acc (n, 2)``: one Jacobi
    sweep from the last sample's accelerations ``acc_mem`` (``"previous"``), ``rounds``
    sweeps (``"rounds"``; each sweep's messages kept in ``G[:, :2]``), ``rounds`` rounds of
    Chebyshev semi-iteration with the bound ``rho`` (``"chebyshev"``), or none
    (``"target"``: neighbours' accelerations count as zero); weights as in
    :func:`exact_accelerations`."""
    if mode == MODE_CHEBYSHEV and n > 1 and rounds > 1:
        _dense_chebyshev(n, W, c, tgt, acc_mem, G, acc, rounds, rho)
        return
    sweeps = 1 if mode != MODE_ROUNDS else rounds
    if n == 1:
        sweeps = 1  # no UAV neighbour: one sweep is exact
    for sweep in range(sweeps):
        for i in range(n):
            wsum = W[i, n]
            ax = W[i, n] * tgt[4] + c[i, 0]
            ay = W[i, n] * tgt[5] + c[i, 1]
            for j in range(n):
                if j != i:
                    wsum += W[i, j]
                    if mode == MODE_PREVIOUS or mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV:
                        if sweep == 0:
                            ax += W[i, j] * acc_mem[j, 0]
                            ay += W[i, j] * acc_mem[j, 1]
                        else:  # the previous sweep's messages, kept in G[:, :2]
                            ax += W[i, j] * G[j, 0]
                            ay += W[i, j] * G[j, 1]
            if wsum > 0.0:
                acc[i, 0] = ax / wsum
                acc[i, 1] = ay / wsum
            else:  # no neighbour at all: hold speed and heading
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
        if sweep < sweeps - 1:
            for i in range(n):
                G[i, 0] = acc[i, 0]
                G[i, 1] = acc[i, 1]


@njit(cache=True, error_model="numpy", inline="always")
def rooted_by_rows(n, W, rooted):
    """``rooted (n+1,)``: 1 for the target and every UAV with a path to it in the graph of
    the weights each UAV uses (``W[i, j] > 0``: UAV ``i`` hears ``j``; ``j = n`` the
    target), Theorem 1's spanning-tree condition."""
    left = 0
    for i in range(n):  # the target's own neighbours first: often every UAV
        rooted[i] = 1 if W[i, n] > 0.0 else 0
        left += 1 - rooted[i]
    rooted[n] = 1
    changed = left > 0
    while changed:
        changed = False
        for i in range(n):
            if rooted[i] == 0:
                for j in range(n + 1):
                    if rooted[j] == 1 and W[i, j] > 0.0:
                        rooted[i] = 1
                        changed = True
                        break


@njit(cache=True, error_model="numpy", inline="always")
def exact_accelerations(n, W, rooted, c, tgt, G, acc):
    """The exact neighbour accelerations: ``[(L_n + B_n) kron I2] p''_f = (b_n kron I2)
    p''_t + c`` (reading decision 3) into ``acc (n, 2)``, row ``i`` from the weights UAV ``i``
    uses, ``W[i, :n]`` and ``W[i, n]`` (the target's); ``G (n, n)`` is work space. A UAV
    with no path to the target (``rooted[i] == 0``) gets 0: it holds speed and heading."""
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
        inv = 1.0 / G[k, k]
        G[k, k] = inv  # the pivot's reciprocal, for the back substitution below
        for i in range(k + 1, n):
            f = G[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, n):  # (column k below the pivot is never read again)
                    G[i, j] -= f * G[k, j]
                acc[i, 0] -= f * acc[k, 0]
                acc[i, 1] -= f * acc[k, 1]
    for k in range(n - 1, -1, -1):
        sx, sy = acc[k, 0], acc[k, 1]
        for j in range(k + 1, n):
            sx -= G[k, j] * acc[j, 0]
            sy -= G[k, j] * acc[j, 1]
        acc[k, 0] = sx * G[k, k]
        acc[k, 1] = sy * G[k, k]


@njit(cache=True, error_model="numpy", inline="always")
def apply_input(v, ci, si, ax, ay, hold, par, i):
    """UAV ``i``'s input ``u_i = M_i^-1 p''_i`` (``eqn:model``) for the desired acceleration
    ``(ax, ay)`` at speed ``v`` and heading cosine/sine ``ci, si``, then the actuator limits
    and the speed bound; ``hold`` (or a zero acceleration) holds speed and heading. Returns
    ``(v', phi', applied ax, applied ay)`` with the applied ``p'' = M_i u_i``."""
    if hold or (ax == 0.0 and ay == 0.0):
        dv, dphi = 0.0, 0.0
    else:
        dv = ci * ax + si * ay
        dphi = (-si * ax + ci * ay) / v
    lo, hi = speed_bounds(par, i)
    dv, dphi = saturate_input(v, dv, dphi, lo, hi, accel_of(par, i),
                              turn_limit(v, turn_of(par, i), bank_of(par, i)))
    return dv, dphi, ci * dv - v * si * dphi, si * dv + v * ci * dphi


@njit(cache=True, error_model="numpy", _nrt=True)
def lambda2(y, tgt, R, sigma, floor, L):
    """Algebraic connectivity of the (n+1)-agent graph (``eqn:adj``, ``eqn:lapc``) at state
    ``y`` with the target at ``tgt[:2]``: second-smallest eigenvalue of ``L = D - A``
    (``L (n+1, n+1)`` or :func:`lambda2_space`'s is work space; ``floor``: the target's
    weight beyond ``R``), by :func:`laplacian_lambda2`."""
    laplacian_at(y, tgt, R, sigma, floor, L)
    return laplacian_lambda2(L, y.shape[0])


@njit(cache=True, error_model="numpy", inline="always")
def laplacian_at(y, tgt, R, sigma, floor, L):
    """``L[:n+1, :n+1]``, the Laplacian (``eqn:lapc``) of the graph at state ``y`` with the
    target at ``tgt[:2]`` (``eqn:adj``; the target's weight at least ``floor``)."""
    n = y.shape[0]
    m = n + 1
    for i in range(m):
        for j in range(m):
            L[i, j] = 0.0
    for i in range(n):
        for j in range(i + 1, n + 1):
            if j < n:
                dx, dy = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
            else:
                dx, dy = y[i, X] - tgt[0], y[i, Y] - tgt[1]
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
            if j == n and w < floor:
                w = floor
            L[i, j] = -w
            L[j, i] = -w
            L[i, i] += w
            L[j, j] += w


@njit(cache=True, error_model="numpy", inline="always")
def laplacian_of(W, L):
    """``L[:m, :m] = D - W``, the Laplacian of the weights ``W (m, m)`` of the graph
    (``eqn:lapc``; symmetric, zero diagonal): for :func:`laplacian_lambda2` from the weights
    the dense law has just computed, instead of the positions."""
    m = W.shape[0]
    for i in range(m):
        d = 0.0
        for j in range(m):
            L[i, j] = -W[i, j]
            d += W[i, j]
        L[i, i] = d


@njit(cache=True, error_model="numpy", _nrt=True)
def laplacian_lambda2(L, n):
    """``lambda_2`` of the Laplacian in ``L[:n+1, :n+1]`` (destroyed). Up to
    :data:`.kernels.JACOBI_MAX` agents: the known null vector ``1`` is deflated by a
    Householder reflection ``H`` (``H 1 = sqrt(n+1) e_n``, so ``H L H`` has a zero last row
    and column) and ``lambda_2`` is the least eigenvalue of the leading ``n x n`` block, by
    Jacobi rotations; beyond, LAPACK's ``eigvalsh``. With :func:`lambda2_space`'s work
    space, from the eigenvector of the previous call (:func:`.kernels.least_eigenvalue`):
    along a run, where the graph changes little between samples, in about a third of the
    time."""
    m = n + 1
    if m > JACOBI_MAX:
        return np.linalg.eigvalsh(L[:m])[1]
    if m == 2:
        return L[0, 0] + L[1, 1]  # the one non-zero eigenvalue: 2 a_1t
    # v = 1 / sqrt(m) - e_last, H = I - beta v v^T; H L H = L - beta (v w^T + w v^T)
    # + beta^2 (v^T w) v v^T with w = L v
    x = 1.0 / np.sqrt(m)
    beta = 2.0 / (m * x * x + 1.0 - 2.0 * x)
    vw = 0.0
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += L[i, j] * (x - 1.0 if j == n else x)
        L[i, n] = s  # w_i in the last column (not needed any more: the block is n x n)
    for i in range(m):
        vw += (x - 1.0 if i == n else x) * L[i, n]
    for i in range(n):
        for j in range(i, n):  # v_i = v_j = x in the block
            a = L[i, j] - beta * x * (L[j, n] + L[i, n]) + beta * beta * vw * x * x
            L[i, j] = a
            L[j, i] = a
    if L.shape[0] >= m + n + 4:  # warm (lambda2_space): the carried vector below the block
        return least_eigenvalue(L, n, L[m:])
    jacobi_eigenvalues(L, n, L[:0])
    lam = L[0, 0]
    for i in range(1, n):
        lam = min(lam, L[i, i])
    return lam


@njit(cache=True, error_model="numpy")
def lambda2_space(n):
    """Work space for :func:`lambda2` along a run, ``(2 n + 5, n + 1)``: the Laplacian, then
    :func:`.kernels.least_eigenvalue`'s, with the eigenvector it carries from call to
    call."""
    return np.zeros((2 * n + 5, n + 1))


@njit(cache=True, error_model="numpy", inline="always")
def held_input(y, par, u_hold, u):
    """Zero-order-held inputs ``u_hold`` with the speed bound applied at state ``y``, and the
    bank limit at the current speed (:func:`~encircle.model.dynamics.turn_limit`; the held
    turn rate met it at the sample's speed, which the held ``v'`` moves; without a bank
    limit the clip is ``inf`` and changes nothing)."""
    for i in range(y.shape[0]):
        lo, hi = speed_bounds(par, i)
        dv, dphi = saturate_input(y[i, V], u_hold[i, 0], u_hold[i, 1], lo, hi,
                                  np.inf, turn_limit(y[i, V], np.inf, bank_of(par, i)))
        u[i, 0] = dv
        u[i, 1] = dphi


@njit(cache=True, error_model="numpy", inline="always")
def roll_limit_hold(y, par, u, acc, u_hold):
    """At a control sample, before ``u`` is held: the roll-rate limit. Each UAV's new bank
    command ``atan(v phi' / g)`` moves by at most ``max_roll_rate * Ts`` from the bank it
    flies just before the sample: that of the input held until now (``u_hold``, as
    :func:`held_input` applies it at the current speed; 0 at the start: wings level). Its
    turn rate ``phi' = g tan(bank) / v`` stays within
    :func:`~encircle.model.dynamics.turn_limit`, and the applied ``p'' = M_i u_i``
    (``eqn:model``) follows into ``acc``. Nothing without a roll-rate limit
    (``par[MAXROLL] = inf``)."""
    if par[FLEET] == 0.0 and not par[MAXROLL] < np.inf:  # (a mixed fleet: UAV by UAV)
        return
    for i in range(y.shape[0]):
        step = roll_of(par, i) * par[TS]  # UAV i's own limit (.fleet)
        if not step < np.inf:
            continue
        v = y[i, V]
        lim = turn_limit(v, turn_of(par, i), bank_of(par, i))
        last = bank_angle(v, min(max(u_hold[i, 1], -lim), lim))
        dphi = roll_limited(v, u[i, 1], last, step)
        if dphi != u[i, 1]:
            dphi = min(max(dphi, -lim), lim)
            ci, si, dv = np.cos(y[i, PHI]), np.sin(y[i, PHI]), u[i, 0]
            u[i, 1] = dphi
            acc[i, 0] = ci * dv - v * si * dphi
            acc[i, 1] = si * dv + v * ci * dphi


@njit(cache=True, error_model="numpy", inline="always")
def observer_rhs(t, i, x, y, phi, dv, dphi, zh, vh, par, noise, ox=0.0, oy=0.0, tail=False):
    """Speed observer of UAV ``i`` (reading decision 5; ``eqn:nonlnrObs`` corrected):
    measured ``x, y, phi`` (plus seeded noise), known ``phi'`` and applied ``v'``.
    ``z = x cos phi + y sin phi``, ``w = (y cos phi - x sin phi) phi'`` so ``z' = v + w``;
    ``zh' = vh + w + l1 sig(z - zh)^(1 + tau_o)``, ``vh' = v' + l2 sig(z - zh)^(1 + 2 tau_o)``.
    ``x, y`` are taken relative to the origin ``(ox, oy)``: 0, the map's, in the paper's
    frame; the UAV's re-centred origin in the local one (:mod:`.observer_frame`). ``tail``:
    the observer's error has reached 0, its finite-time tail (:mod:`.observer_tail`): the
    injection terms are 0 there, and ``zh' = vh + w``, ``vh' = v'`` keep it at 0.
    """
    kn = 0
    if noise.shape[0] > 1:
        kn = int(t / par[NOISE_PERIOD])
        if kn > noise.shape[0] - 1:
            kn = noise.shape[0] - 1
    xm = x + noise[kn, i, 0] - ox
    ym = y + noise[kn, i, 1] - oy
    phm = phi + noise[kn, i, 2]
    cm, sm = np.cos(phm), np.sin(phm)
    z = xm * cm + ym * sm  # eqn:stateTrnsfmEstm (corrected): z' = v + w
    w = (ym * cm - xm * sm) * dphi
    if tail:
        return vh + w, dv
    c1, c2 = observer_correction(z - zh, par[OTAU], par[L1], par[L2])
    return vh + w + c1, dv + c2


@njit(cache=True, error_model="numpy", inline="always")
def derivatives(t, y, u, par, noise, c, dy):
    """``dy = f(y, u)``: unicycle with speed state (``eqn:model``) and, if one runs, the
    speed observer (:func:`observer_rhs`)."""
    n = y.shape[0]
    has_obs = par[OBS] > 0.0
    for i in range(n):
        dy[i, X] = c[i, 4]
        dy[i, Y] = c[i, 5]
        dy[i, V] = u[i, 0]
        dy[i, PHI] = u[i, 1]
        if has_obs:
            dy[i, ZH], dy[i, VH] = observer_rhs(t, i, y[i, X], y[i, Y], y[i, PHI], u[i, 0],
                                                u[i, 1], y[i, ZH], y[i, VH], par, noise,
                                                c[i, 6], c[i, 7], c[i, 8] > 0.0)
        else:
            dy[i, ZH] = 0.0
            dy[i, VH] = 0.0
