"""Real conditions on the large-swarm path: messages, faults and output feedback on neighbour
lists, with the dense path's semantics (:mod:`.conditions`), in O(n k) memory and O(n k)
work per evaluation for k list neighbours: no n x n array anywhere.

What changes against the dense :func:`.conditions.conditioned_law` is only where the pairs
come from: UAV ``i`` visits the UAVs of its neighbour list (:mod:`.neighbours`: every UAV
within ``R + skin`` at the last rebuild) instead of all ``n``, as ordered pairs
(``c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j)``, ``eqn:controllerCJ``, ``j`` as ``i``
knows it), each list slot carrying the link's own data:

* ``wgt[i, k]``: the weight ``i`` gives its ``k``-th neighbour (``eqn:adj`` from ``i``'s
  position to where ``i`` knows ``j`` to be, times the fault masks ``send_j hear_i``):
  directed, as the dense ``W``;
* ``view[i, k]``: the newest message ``i`` holds from that neighbour (its inbox: the
  ``[comm]`` model of :mod:`encircle.model.comm`), read from the senders' rings
  (:func:`sparse_read`, the dense read restricted to the list);
* ``rev[i, k]``: the slot of ``i`` in its neighbour's own list, so that the graph search
  for a path to the target (Theorem 1's condition on the graph of what each UAV hears,
  :func:`heard_rooted`) walks the links backwards in O(n k).

The neighbour accelerations (reading decision 3) are the dense path's: with messages, those
the messages carry; without, in the ``exact`` mode the system ``[(L_n + B_n) kron I2] p''_f
= (b_n kron I2) p''_t + c`` with the links each UAV hears. The faults make it directed only
through silent UAVs (nobody hears them; a dropped UAV's row and column are empty): on the
UAVs that send and hear it is the symmetric M-matrix of the ideal path, solved by the same
preconditioned conjugate gradients (:func:`.sparse_law.cg_solve`) to ``solve_tol``, and a
silent UAV's row is then one substitution (:func:`sparse_cond_control`). The ``previous``,
``rounds`` and ``target`` modes are the dense sweeps on the lists' directed weights.

A list rebuild (:func:`rebuild`) carries every kept link's inbox over; a UAV that enters
``i``'s list brings the message the dense path would hold, the newest delivered of its
broadcasts so far (delivery is a pure function of ``(seed, k, i, j, m)``,
:func:`encircle.model.comm.delivered`), read from its ring, which on this path keeps
:data:`INBOX_HISTORY` broadcasts more than the messages in flight need. Only a link whose
newest delivered message is older than the ring, from a UAV that was beyond the list when it
came, differs from the dense path (the dense path remembers every link however old): it
counts as an inbox miss (``Result.integrator["inbox_misses"]``) and starts without a message.

A broadcast needs the law at its instant with the inboxes held until then: the step that
ends there has just evaluated it (its last stage), so the law records the point of each
evaluation (:func:`remember`) and a broadcast at the same point, bit for bit, takes the
results as they are (:func:`same_point`); a read or a fault strike voids the record.
"""

import numpy as np
from numba import njit

from encircle.engine.conditions import (
    E_CINT,
    E_FT,
    E_ISCR,
    E_LK,
    E_MOVES,
    E_PV,
    E_REV,
    E_RING,
    E_VIEW,
    E_WIND,
    apply_moves,
    conditioned_inputs,
    measure_target,
    perceive,
    perceives,
    struck_due,
)
from encircle.engine.layout import (
    NPAR,
    NSTATE,
    C_HOLD,
    C_JITTER,
    C_LATENCY,
    C_LOSS,
    C_PERIOD,
    C_SEED,
    MODE,
    MODE_CHEBYSHEV,
    MODE_EXACT,
    MODE_ROUNDS,
    MODE_TARGET,
    RANGE,
    RHO_BOUND,
    ROUNDS,
    ROUNDS_FLOOR,
    ROUNDS_TOL,
    SF_KIND,
    SIGMA,
    SOLVE_TOL,
    TAB_H,
    TS,
    X,
    Y,
)
from encircle.engine.fleet import NFLEET
from encircle.engine.neighbours import build_lists, max_displacement
from encircle.engine.rhs import kinematics, target_at, target_floor
from encircle.engine.safety_filter import list_filter
from encircle.engine.sparse_law import (
    MAX_CG_ITERATIONS,
    PAIR_CHUNK,
    SKIN_FRACTION,
    cg_solve,
    chebyshev_rounds,
    jacobi_rounds,
    jacobi_row,
    rounds_residual,
    warm_guess,
    warm_store,
)
from encircle.model.comm import delivered
from encircle.model.graph import edge_weight
from encircle.numerics.pairs import BLOCKS, apply_pair_terms, pad, queue_pair
from encircle.numerics.preconditioner import band_view, build_two_level

__all__ = ["INBOX_HISTORY", "memo_space", "remember", "same_point", "reverse_slots",
           "newest_delivered", "rebuild", "heard_terms", "heard_rooted", "sparse_cond_control",
           "sparse_read", "sparse_step_start"]

#: broadcasts a sender's ring keeps on the large-swarm path beyond those in flight: a UAV
#: entering a list brings its newest delivered message from them (module docstring)
INBOX_HISTORY = 16


@njit(cache=True)
def reverse_slots(nbr, cnt, rev):
    """``rev[i, k]``: the slot of ``i`` in the list of its ``k``-th neighbour ``j =
    nbr[i, k]`` (-1 if absent: only when a list overflowed). The lists are symmetric (``j``
    within the cutoff of ``i`` exactly when ``i`` is of ``j``)."""
    n, cap = nbr.shape
    for i in range(n):
        for k in range(min(cnt[i], cap)):
            j = nbr[i, k]
            r = -1
            for q in range(min(cnt[j], cap)):
                if nbr[j, q] == i:
                    r = q
                    break
            rev[i, k] = r


@njit(cache=True)
def newest_delivered(ring, cint, i, j, seed, loss, jitter, period, out):
    """The message the dense path's ``view[i, j]`` holds after the last read: ``j``'s
    newest broadcast ``k`` delivered to ``i`` by read ``m = cint[1] - 1``, into ``out (10,)``
    from ``j``'s ring (none: ``out[6] = -inf``). Delivery is monotone in ``m`` and every
    message not lost arrives within the dense ring's window, so this is the dense read's
    result whatever reads ``i`` made of ``j``. A delivered message older than the ring is
    counted in ``cint[3]`` (an inbox miss) and left out."""
    out[6] = -np.inf
    out[7] = -1.0
    m = cint[1] - 1
    if m < 0:
        return
    Ms = ring.shape[0]
    lo = max(cint[0] - Ms, 0)
    for k in range(m, lo - 1, -1):  # newest first
        s = k % Ms
        if int(ring[s, j, 7]) != k:
            continue
        if delivered(seed, k, i, j, m, loss, jitter, period):
            for q in range(10):
                out[q] = ring[s, j, q]
            return
    if loss < 1.0:
        for k in range(lo - 1, -1, -1):
            if delivered(seed, k, i, j, m, loss, jitter, period):
                cint[3] += 1
                return


@njit(cache=True)
def _relist(y, cutoff, nbr, cnt, ref, sstat, rev):
    mx = build_lists(y, cutoff, nbr, cnt)
    sstat[1] += 1
    if mx > nbr.shape[1] and mx > sstat[2]:
        sstat[2] = mx
    for i in range(y.shape[0]):
        ref[i, 0] = y[i, X]
        ref[i, 1] = y[i, Y]
    reverse_slots(nbr, cnt, rev)


@njit(cache=True)
def rebuild(y, cutoff, nbr, cnt, ref, sstat, par, env):
    """Rebuild the neighbour lists at ``y`` (:func:`.neighbours.build_lists`, candidates
    within ``cutoff``), their reverse slots, and under ``[comm]`` every UAV's inbox on its
    new list (kept links carried over, new ones from :func:`newest_delivered`)."""
    rev = env[E_REV]
    if par[C_PERIOD] == 0.0:
        _relist(y, cutoff, nbr, cnt, ref, sstat, rev)
        return
    view, ring, cint = env[E_VIEW], env[E_RING], env[E_CINT]
    n, cap = nbr.shape
    old = nbr.copy()
    old_cnt = cnt.copy()
    _relist(y, cutoff, nbr, cnt, ref, sstat, rev)
    seed, loss, jit, P = int(par[C_SEED]), par[C_LOSS], par[C_JITTER], par[C_PERIOD]
    where = np.full(n, -1, dtype=np.int64)
    row = np.empty((cap, 10))
    for i in range(n):
        mo = min(old_cnt[i], cap)
        for k in range(mo):
            where[old[i, k]] = k
            for q in range(10):
                row[k, q] = view[i, k, q]
        for k in range(min(cnt[i], cap)):
            j = nbr[i, k]
            w = where[j]
            if w >= 0:
                for q in range(10):
                    view[i, k, q] = row[w, q]
            else:
                newest_delivered(ring, cint, i, j, seed, loss, jit, P, view[i, k])
        for k in range(mo):
            where[old[i, k]] = -1


@njit(cache=True, inline="always")
def _finish_rows(i0, i1, tgt, nbr, cnt, view, wgt, tw, cons, b, msum, messages):
    """Rows ``i0 <= i < i1`` whose consensus terms are complete: ``b_i = a_it p''_t + c_i``
    into ``b``, and with ``messages`` ``b_i + sum_j a_ij p''_j`` (the neighbours' desired
    accelerations of their messages, in list order) into ``msum``, while the rows' inboxes
    are still in cache (a second pass over the whole ``view`` would read it from memory
    again)."""
    cap = nbr.shape[1]
    for i in range(i0, i1):
        b[i, 0] = tw[i] * tgt[4] + cons[i, 0]
        b[i, 1] = tw[i] * tgt[5] + cons[i, 1]
        if messages:
            ax, ay = b[i, 0], b[i, 1]
            for k in range(min(cnt[i], cap)):
                w = wgt[i, k]
                if w > 0.0:
                    ax += w * view[i, k, 4]
                    ay += w * view[i, k, 5]
            msum[i, 0] = ax
            msum[i, 1] = ay


@njit(cache=True)
def heard_terms(t, y, offsets, tgt, nbr, cnt, R, sigma, floor, law, lp, pv, view, lk, comm,
                extrapolate, wgt, tw, wsum, cons, b, msum, messages):
    """Weights and consensus terms over ordered pairs (module docstring): ``wgt (n, cap)``,
    ``tw (n,)`` (the target's, at least ``floor``, times ``hear_i``), ``wsum (n,)`` their row
    sums and ``cons (n, 2)`` the terms ``c_i``. Neighbour ``j`` as ``i`` knows it: its
    message (held, or extrapolated to ``t`` at the sent velocity and applied ``p''_j``) under
    ``[comm]``, else its perceived state ``pv[j]``. The pair terms a block at a time
    (:mod:`encircle.numerics.pairs`), each applied to ``i`` only (the block's ``j = n``); the
    weights one by one (as vectors, a row at a time, they took 2.5 times as long). Also
    ``b (n, 2)``, the right-hand side ``a_it p''_t + c_i``, and with ``messages`` (under
    ``[comm]``, not in the ``target`` mode) ``msum (n, 2)``, ``b_i`` plus the neighbours'
    accelerations of their messages weighted by ``a_ij`` (:func:`_finish_rows`)."""
    n, cap = nbr.shape
    send, hear = lk[0], lk[1]
    for i in range(n):
        cons[i, 0] = 0.0
        cons[i, 1] = 0.0
    chunk = max(PAIR_CHUNK, 2 * (cap + 1))
    S = pad(2 * chunk)
    P = np.ones(BLOCKS * S)
    qi = np.empty(chunk, dtype=np.int64)
    qj = np.empty(chunk, dtype=np.int64)
    m = 0
    i0 = 0  # the first row of the block being queued
    for i in range(n):
        if m + cap + 1 > chunk:
            apply_pair_terms(law, lp, P, S, m, qi, qj, cons, n)
            _finish_rows(i0, i, tgt, nbr, cnt, view, wgt, tw, cons, b, msum, messages)
            i0 = i
            m = 0
        phx, phy = pv[i, 0] - offsets[i, 0], pv[i, 1] - offsets[i, 1]
        vix, viy = pv[i, 2], pv[i, 3]
        hi = hear[i]
        ws = 0.0
        kend = min(cnt[i], cap)
        for k in range(kend):
            j = nbr[i, k]
            if comm:
                ts = view[i, k, 6]
                if ts == -np.inf:  # nothing heard from j yet
                    wgt[i, k] = 0.0
                    continue
                px, py, vjx, vjy = view[i, k, 0], view[i, k, 1], view[i, k, 2], view[i, k, 3]
                if extrapolate:
                    a = t - ts
                    ax, ay = view[i, k, 8], view[i, k, 9]
                    px += (vjx + 0.5 * ax * a) * a
                    py += (vjy + 0.5 * ay * a) * a
                    vjx += ax * a
                    vjy += ay * a
            else:
                px, py, vjx, vjy = pv[j, 0], pv[j, 1], pv[j, 2], pv[j, 3]
            dx, dy = pv[i, 0] - px, pv[i, 1] - py  # perceived distance (true: p_i)
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)  # eqn:adj
            w *= send[j] * hi
            wgt[i, k] = w
            if w > 0.0:
                ws += w
                m = queue_pair(P, S, qi, qj, m, i, n, w, phx - (px - offsets[j, 0]),
                               phy - (py - offsets[j, 1]), vix - vjx, viy - vjy)
        for k in range(kend, cap):
            wgt[i, k] = 0.0
        dx, dy = pv[i, 0] - tgt[0], pv[i, 1] - tgt[1]  # the target, as i measures it
        w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
        if w < floor:
            w = floor
        w *= hi
        tw[i] = w
        if w > 0.0:
            ws += w
            m = queue_pair(P, S, qi, qj, m, i, n, w, phx - tgt[0], phy - tgt[1], vix - tgt[2],
                           viy - tgt[3])
        wsum[i] = ws
    apply_pair_terms(law, lp, P, S, m, qi, qj, cons, n)
    _finish_rows(i0, n, tgt, nbr, cnt, view, wgt, tw, cons, b, msum, messages)


@njit(cache=True)
def heard_rooted(nbr, cnt, wgt, tw, rev, rooted, queue):
    """``rooted (n+1,)``: 1 for the target and every UAV with a path to it in the directed
    graph of what each UAV hears (``wgt[i, k] > 0``: ``i`` hears its ``k``-th neighbour;
    ``tw[i] > 0``: it hears the target), Theorem 1's condition, by a breadth-first search
    backwards from the target over the reverse slots ``rev``; ``queue (>= n,)`` is work.
    Returns the number of rooted UAVs."""
    n, cap = nbr.shape
    head, tail = 0, 0
    for i in range(n):
        if tw[i] > 0.0:
            rooted[i] = 1
            queue[tail] = i
            tail += 1
        else:
            rooted[i] = 0
    rooted[n] = 1
    while head < tail < n:  # all rooted: nothing left to find
        j = queue[head]
        head += 1
        for k in range(min(cnt[j], cap)):
            i = nbr[j, k]
            if rooted[i] == 0:
                r = rev[j, k]  # j's slot in i's list: does i hear j?
                if r >= 0 and wgt[i, r] > 0.0:
                    rooted[i] = 1
                    queue[tail] = i
                    tail += 1
    return tail


@njit(cache=True, error_model="numpy", _nrt=True)
def sparse_cond_control(t, y, model, work, law):
    """The large-swarm path's law under real conditions (module docstring): writes ``u``,
    ``acc`` and ``rooted`` of ``work`` as :func:`.conditions.conditioned_law` does, and the
    perceived states and desired accelerations into ``pv``. ``c[:, 2:6]`` of ``work`` must
    hold :func:`.rhs.kinematics` of ``y``."""
    par, lp, offsets, ttab, noise, env = model
    (u, acc, acc_mem, u_hold, rooted, nbr, cnt, c, tgt, wgt, tw, wsum, ref, swork, guess, agg,
     coarse, sstat, hist, th, memo) = work
    ft, lk, view, pv, rev, iscr = (env[E_FT], env[E_LK], env[E_VIEW], env[E_PV], env[E_REV],
                                   env[E_ISCR])
    n = y.shape[0]
    cap = nbr.shape[1]
    R, sigma = par[RANGE], par[SIGMA]
    skin = SKIN_FRACTION * R
    mode = int(par[MODE])
    comm = par[C_PERIOD] > 0.0
    exact = mode == MODE_EXACT and not comm
    rebuilt = False
    if max_displacement(y, ref) > 0.5 * skin:
        rebuild(y, R + skin, nbr, cnt, ref, sstat, par, env)
        rebuilt = True
    target_at(t, ttab, par[TAB_H], tgt)
    measure_target(t, n, par, ttab, noise, tgt)  # noise.feedback = "measured"
    perceive(t, y, par, noise, c, pv, env[E_WIND])
    # d_i p''_i - sum_j a_ij p''_j = a_it p''_t + c_i (the links i hears): b; under [comm]
    # msum = b + the neighbours' accelerations from their messages (none in the "target"
    # mode), summed by heard_terms (swork[1], a CG vector, is free: no solve with messages)
    cons, b, msum = swork[7], swork[0], swork[1]
    messages = comm and mode != MODE_TARGET
    heard_terms(t, y, offsets, tgt, nbr, cnt, R, sigma, target_floor(par), law, lp, pv, view,
                lk, comm, par[C_HOLD] > 0.0, wgt, tw, wsum, cons, b, msum, messages)
    heard_rooted(nbr, cnt, wgt, tw, rev, rooted, iscr[0])
    if comm:
        src = msum if messages else b
        for i in range(n):
            if rooted[i] == 0:
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
                continue
            acc[i, 0] = src[i, 0] / wsum[i]
            acc[i, 1] = src[i, 1] / wsum[i]
    elif exact:
        # [(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c (reading decision 3) with
        # the links each UAV hears: symmetric on the rooted UAVs that send and hear (nobody
        # hears a silent UAV, a dropped one neither hears nor is heard), solved by CG; a
        # silent UAV's row then follows from the others' solution
        full, bc = iscr[1], swork[5]
        for i in range(n):
            on = rooted[i] == 1 and lk[0, i] > 0.0 and lk[1, i] > 0.0
            full[i] = 1 if on else 0
            bc[i, 0] = b[i, 0] if on else 0.0
            bc[i, 1] = b[i, 1] if on else 0.0
        full[n] = 1
        warm_guess(t, hist, th, guess)
        its, rel = cg_solve(nbr, cnt, wgt, wsum, full, bc, guess, par[SOLVE_TOL],
                            MAX_CG_ITERATIONS, swork, agg, band_view(coarse, sstat[4], sstat[3]),
                            sstat[3])
        sstat[0] += its
        warm_store(t, guess, hist, th)
        for i in range(n):
            if full[i] == 1:
                acc[i, 0] = guess[i, 0]
                acc[i, 1] = guess[i, 1]
            elif rooted[i] == 1:  # silent: hears the solved others, heard by none
                acc[i, 0], acc[i, 1] = jacobi_row(i, nbr, cnt, wgt, wsum, b, guess, cap)
            else:  # no path to the target: it holds speed and heading
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
        if rebuilt:  # the two-level preconditioner of the new lists, as the ideal path's
            m, bw = build_two_level(y, full, nbr, cnt, wgt, wsum, R, agg, coarse)
            if m < 0:
                m, bw = 0, 0
                sstat[5] += 1
            sstat[4] = m
            sstat[3] = bw
    elif mode == MODE_TARGET:  # neighbours' accelerations count as zero
        for i in range(n):
            if wsum[i] > 0.0:
                acc[i, 0] = b[i, 0] / wsum[i]
                acc[i, 1] = b[i, 1] / wsum[i]
            else:
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
    else:  # "previous" (one sweep from the last sample), "rounds" or "chebyshev", on the
        # directed weights
        rounds = int(par[ROUNDS]) if (mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV) and n > 1 else 1
        if mode == MODE_CHEBYSHEV:
            chebyshev_rounds(nbr, cnt, wgt, wsum, b, acc_mem, rounds, par[RHO_BOUND], acc,
                             swork[6])
        else:
            jacobi_rounds(nbr, cnt, wgt, wsum, b, acc_mem, rounds, acc, swork[6])
        if (mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV) and rounds_residual(
                nbr, cnt, wgt, wsum, b, rooted, acc, par[ROUNDS_FLOOR]) > par[ROUNDS_TOL]:
            sstat[6] += 1  # short of rounds (engine.layout.ST_SHORT)
    conditioned_inputs(y, par, pv, c, ft, acc, u, rooted, mode == MODE_EXACT or comm)
    if par[SF_KIND] > 0.0:  # the safety filter (encircle.model.safety) on the sensed states
        if perceives(par):
            list_filter(y, par, c, nbr, cnt, u, acc, lk[2], 4, pv)  # perceived frame
        else:
            list_filter(y, par, c, nbr, cnt, u, acc, lk[2], 4)
    remember(t, y, par, memo)


@njit(cache=True, error_model="numpy")
def memo_space(n):
    """The record of :func:`remember` for ``n`` UAVs: ``[valid, t, len(par)]``, the state
    ``(n, NSTATE)`` and the parameters (at most ``NPAR + (NFLEET + 2) n``: a mixed fleet's
    limits, :mod:`.fleet`, and the speed bounds frozen per UAV, :mod:`.speed_bound`)."""
    return np.zeros(3 + n * NSTATE + NPAR + (NFLEET + 2) * n)


@njit(cache=True, inline="always")
def _same_bits(a, b):
    """``a`` and ``b`` the same number: equal with the same sign of zero, or both NaN."""
    if a == b:
        return a != 0.0 or np.copysign(1.0, a) == np.copysign(1.0, b)
    return a != a and b != b


@njit(cache=True)
def remember(t, y, par, memo):
    """After an evaluation of :func:`sparse_cond_control`: its time, state (as the law saw
    it, the free speeds clipped) and parameters (with the frozen speed bounds) into ``memo``
    (:func:`memo_space`). The law's results are a function of these and of the inboxes,
    faults and lists (those change only at a read, a strike or inside the law), so a
    broadcast at the same point takes them as they are (:func:`same_point`); a record that
    does not fit is left invalid."""
    k = 3 + y.shape[0] * y.shape[1]
    if k + par.shape[0] > memo.shape[0]:
        memo[0] = 0.0
        return
    memo[0] = 1.0
    memo[1] = t
    memo[2] = par.shape[0]
    for i in range(y.shape[0]):
        for q in range(y.shape[1]):
            memo[3 + i * y.shape[1] + q] = y[i, q]
    for q in range(par.shape[0]):
        memo[k + q] = par[q]


@njit(cache=True)
def same_point(t, y, par, memo):
    """True if the last evaluation (:func:`remember`) was at ``(t, y)`` with the parameters
    ``par``, bit for bit, and nothing it read has changed since."""
    if memo[0] == 0.0 or not _same_bits(memo[1], t) or int(memo[2]) != par.shape[0]:
        return False
    k = 3 + y.shape[0] * y.shape[1]
    if k + par.shape[0] > memo.shape[0]:
        return False
    for i in range(y.shape[0]):
        for q in range(y.shape[1]):
            if not _same_bits(memo[3 + i * y.shape[1] + q], y[i, q]):
                return False
    for q in range(par.shape[0]):
        if not _same_bits(memo[k + q], par[q]):
            return False
    return True


@njit(cache=True)
def _strike(t, y, model, work, law):
    """Strike the faults due at ``t`` (:func:`.conditions.apply_moves`, from the law's
    inputs at ``t``); the lists and the preconditioner are rebuilt at the next evaluation,
    for the links the faults changed."""
    par, offsets, env = model[0], model[2], model[5]
    ft, moves, lk = env[E_FT], env[E_MOVES], env[E_LK]
    from_law = True
    for k in range(ft.shape[0]):
        if struck_due(ft, k, t):
            if from_law:
                kinematics(y, work[7])
                sparse_cond_control(t, y, model, work, law)
                from_law = False
            apply_moves(ft, k, moves, work[3] if par[TS] > 0.0 else work[0], lk, offsets)
    if not from_law:
        work[12][0, 0] = np.inf  # ref: the next evaluation rebuilds
        work[20][0] = 0.0  # memo: the links and offsets changed
    return not from_law


@njit(cache=True)
def _broadcast(t, y, model, work, law, k):
    """Every UAV's broadcast ``k`` (at ``t = k * period``) into its ring, as the dense
    path's: perceived position and velocity at ``t``, desired ``p''`` (with the inbox held
    until ``t``) and applied ``p''``. The law is evaluated for it only if its last
    evaluation was elsewhere (:func:`same_point`): a broadcast at a step's end finds the
    step's last stage there, which saves one evaluation in seven or so per broadcast."""
    env = model[5]
    ring, pv = env[E_RING], env[E_PV]
    # the step just ended has evaluated the law at (t, y) with these inboxes (its last
    # stage, first same as last): its results are still in the work arrays
    if not same_point(t, y, model[0], work[20]):
        kinematics(y, work[7])
        sparse_cond_control(t, y, model, work, law)
    acc = work[1]
    s = k % ring.shape[0]
    for j in range(y.shape[0]):
        for q in range(4):
            ring[s, j, q] = pv[j, q]
        ring[s, j, 4] = pv[j, 6]
        ring[s, j, 5] = pv[j, 7]
        ring[s, j, 6] = t
        ring[s, j, 7] = k
        ring[s, j, 8] = acc[j, 0]
        ring[s, j, 9] = acc[j, 1]


@njit(cache=True)
def sparse_read(model, work, m):
    """Inbox read ``m`` of every UAV over its list: per link, the newest message delivered by
    now, searched in the window of the dense read (``cint[2]`` broadcasts)."""
    par, env = model[0], model[5]
    ring, view, cint = env[E_RING], env[E_VIEW], env[E_CINT]
    nbr, cnt = work[5], work[6]
    n, cap = nbr.shape
    Ms, M = ring.shape[0], cint[2]
    seed, loss, jit, P = int(par[C_SEED]), par[C_LOSS], par[C_JITTER], par[C_PERIOD]
    work[20][0] = 0.0  # memo: the inboxes change
    for i in range(n):
        for kk in range(min(cnt[i], cap)):
            j = nbr[i, kk]
            k0 = int(view[i, kk, 7])
            for k in range(m, max(k0, m - M, -1), -1):  # newest first
                s = k % Ms
                if int(ring[s, j, 7]) != k:
                    continue
                if delivered(seed, k, i, j, m, loss, jit, P):
                    for q in range(10):
                        view[i, kk, q] = ring[s, j, q]
                    break


@njit(cache=True)
def sparse_step_start(t, y, model, work, law):
    """At a step start of the large-swarm path: strike the faults due, broadcast and read
    the messages due (as :func:`.conditions.dense_step_start`). Returns True if the
    right-hand side changed."""
    par, env = model[0], model[5]
    changed = _strike(t, y, model, work, law)
    P = par[C_PERIOD]
    if P > 0.0:
        cint = env[E_CINT]
        tol = 1e-9 * P
        while t >= cint[0] * P - tol:
            _broadcast(t, y, model, work, law, cint[0])
            cint[0] += 1
            changed = True
        while t >= cint[1] * P + par[C_LATENCY] - tol and cint[1] < cint[0]:
            sparse_read(model, work, cint[1])
            cint[1] += 1
            changed = True
    return changed
