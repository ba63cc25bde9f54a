"""The safety filter's compiled kernels (:mod:`encircle.model.safety`; issue 31).

Called where a law's desired accelerations have become the applied ``[v', phi']``: by the
dense :func:`.rhs.control_law` over all pairs (:func:`dense_filter`) and by the large-swarm
:func:`.sparse_law.sparse_control_law` over its neighbour lists (:func:`list_filter`), the
same kernel for one UAV in both (:func:`filter_uav`), so both paths give the same inputs.

Each UAV's quadratic programme (S3 of :mod:`encircle.model.safety`) has two unknowns, the
scaled input ``w = [v', v phi']``, and its constraints are half-planes ``g . w >= b`` (the
pair rows (S2) with unit normals, the input box). Its optimum is exact, without a general
solver: by the KKT conditions it is the nominal ``w_0`` if feasible; else it lies on the
line of one active constraint with a positive multiplier, which ``w_0`` then violates (the
projection of ``w_0`` onto that half-plane), or at a vertex of two active constraints, of
which ``w_0`` violates at least one (if ``w_0`` satisfied every active constraint, the
optimum of the problem restricted to them, the same point, would be ``w_0``). The kernel
tries these candidates, ``O(m_v m^2)`` for ``m`` constraints of which ``m_v`` are violated
at ``w_0``, and keeps the nearest feasible one. An empty polygon is relaxed: the pair rows'
right-hand sides are lowered by the least slack ``s`` that makes them feasible within the
hard input box (bisection on feasibility, to ``1e-9`` relative), and the slack returned.
"""

import numpy as np
from numba import njit

from encircle.engine.layout import (
    PHI,
    SF_DIST,
    SF_G1,
    SF_G2,
    SF_KIND,
    SF_KP,
    SF_RANGE,
    SF_RHO,
    SF_TURN,
    V,
    X,
    Y,
)
from encircle.engine.fleet import accel_of, bank_of, turn_of, v_max_of, v_min_of
from encircle.engine.neighbours import build_lists
from encircle.engine.speed_bound import speed_bounds
from encircle.model.dynamics import saturate_input, turn_limit
from encircle.model.limits import DENSE_MAX_N

__all__ = ["FILTER_NONE", "FILTER_CBF", "FILTER_POTENTIAL", "pair_row", "input_box", "solve_qp",
           "filter_uav", "dense_filter", "list_filter", "state_slack", "filter_acts",
           "slack_events", "slack_series",
           "FEAS_TOL"]

#: ``safety.filter`` as the engine packs it (:data:`encircle.model.safety.FILTERS`)
FILTER_NONE, FILTER_CBF, FILTER_POTENTIAL = 0, 1, 2
#: a half-plane ``g . w >= b`` holds at ``w`` if ``g . w >= b - FEAS_TOL (1 + |b|)``
FEAS_TOL = 1e-10
#: bisection steps of the least slack (2^-60 of the first bracket)
_SLACK_STEPS = 60
#: the slack used beyond the least, relative (see :func:`_least_slack`)
_SLACK_MARGIN = 1e-6


@njit(cache=True, error_model="numpy", inline="always")
def _neighbour(i, k, nbr, dense):
    """The ``k``-th neighbour of UAV ``i``: every other UAV (dense), or its list's."""
    if dense:
        return k + 1 if k >= i else k
    return int(nbr[i, k])


@njit(cache=True, error_model="numpy", inline="always")
def pair_row(px, py, vx, vy, ci, si, d2, g1, g2):
    """UAV ``i``'s half of the pair condition (S2) for the relative position ``p_ij =
    (px, py)`` and velocity ``v_ij = (vx, vy)``, as the half-plane ``g . w >= b`` in its
    scaled input ``w = [v', v phi']`` with ``|g| = 1``: ``p''_i = R(phi_i) w`` so ``p_ij .
    p''_i = (R^T p_ij) . w``; returns ``(gx, gy, b)``."""
    r = np.sqrt(px * px + py * py)
    h = px * px + py * py - d2                       # (S1)
    hd = 2.0 * (px * vx + py * vy)                   # h'
    # (S2) halved between i and j (Wang et al. 2017, eq. 13), divided by 2 |p_ij|
    b = (-2.0 * (vx * vx + vy * vy) - (g1 + g2) * hd - g1 * g2 * h) / (4.0 * r)
    return (px * ci + py * si) / r, (-px * si + py * ci) / r, b


# _row and _feasible are left to LLVM's inliner: numba's (inline="always") copied them into
# solve_qp at each of their eleven call sites, and the filter took 23 s to compile, 4 s now
@njit(cache=True, error_model="numpy")
def _row(k, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi, wt, shift, acts,
         aj):
    """Constraint ``k`` of UAV ``i``'s programme: ``(gx, gy, b, used)``; ``k < m`` a
    neighbour's pair row (unused beyond the range), then the input box ``w_1 <= hi``,
    ``w_1 >= lo``, ``w_2 <= wt``, ``w_2 >= -wt`` (unused when infinite). ``acts``: None
    (every UAV filters) or ``(n,)``, 0 where a UAV's filter does not act (a stuck or dropped
    UAV, :mod:`encircle.model.faults`): ``i`` then takes the whole of (S2) for that pair,
    with the neighbour's applied acceleration ``aj[j]`` (S4)."""
    if k < m:
        j = _neighbour(i, k, nbr, dense)
        px, py = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
        r2 = px * px + py * py
        if r2 > rng2 or r2 == 0.0:
            return 0.0, 0.0, 0.0, False
        gx, gy, b = pair_row(px, py, c[i, vc] - c[j, vc], c[i, vc + 1] - c[j, vc + 1],
                             ci, si, d2, g1, g2)
        if acts is not None:
            if acts[j] == 0.0:  # (S4): 2 p_ij . a_i >= rhs(S2) + 2 p_ij . a_j
                b = 2.0 * b + (px * aj[j, 0] + py * aj[j, 1]) / np.sqrt(r2)
        return gx, gy, b - shift, True
    q = k - m
    if q == 0:
        return -1.0, 0.0, -hi, hi < np.inf
    if q == 1:
        return 1.0, 0.0, lo, lo > -np.inf
    if q == 2:
        return 0.0, -1.0, -wt, wt < np.inf
    return 0.0, 1.0, -wt, wt < np.inf


@njit(cache=True, error_model="numpy")
def _feasible(wx, wy, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi, wt,
              shift, acts, aj):
    """Whether ``w`` meets every constraint of :func:`_row`. A pair row whose right-hand
    side is below ``-2 W``, ``W = |w_1| + |w_2| >= |g . w|`` (``|g| = 1``), holds whatever its
    normal: it is passed on the numerator of :func:`pair_row`'s ``b`` (the same operations,
    so the same value), ``num < 0`` and ``num^2 > 64 W^2 |p_ij|^2``, without the square
    root, the divisions and the rotation, so the answer is that of the full test, bit for
    bit (the factor 2 is far beyond the rounding; at ``W = 0`` any ``b < 0`` holds). In a
    formation most pairs in range are such rows. A row of (S4) takes the full test."""
    lim = 64.0 * (abs(wx) + abs(wy)) ** 2
    for k in range(m):
        j = _neighbour(i, k, nbr, dense)
        px, py = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
        r2 = px * px + py * py
        if r2 > rng2 or r2 == 0.0:
            continue  # (an unused row, _row)
        if acts is None or acts[j] != 0.0:
            vx, vy = c[i, vc] - c[j, vc], c[i, vc + 1] - c[j, vc + 1]
            num = (-2.0 * (vx * vx + vy * vy) - (g1 + g2) * (2.0 * (px * vx + py * vy))
                   - g1 * g2 * (r2 - d2))  # 4 |p_ij| b, as pair_row
            if num < 0.0 and num * num > lim * r2:
                continue
        gx, gy, b, _ = _row(k, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi,
                            wt, shift, acts, aj)  # (a used row)
        if gx * wx + gy * wy < b - FEAS_TOL * (1.0 + abs(b)):
            return False
    for k in range(m, m + 4):
        gx, gy, b, used = _row(k, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo,
                               hi, wt, shift, acts, aj)
        if used and gx * wx + gy * wy < b - FEAS_TOL * (1.0 + abs(b)):
            return False
    return True


@njit(cache=True, error_model="numpy", inline="always")
def input_box(v, lo_v, hi_v, max_accel, max_turn, k, turn0, budget):
    """The box of ``w = [v', v phi']`` in which the filter chooses (``(lo, hi, wt)``:
    ``lo <= w_1 <= hi``, ``|w_2| <= wt``): the actuator limits, and the speed bounds as a
    first-order barrier ``-k (v - v_min) <= v' <= k (v_max - v)`` (``k = gamma_1``), which is
    ``v' <= 0`` at ``v_max`` as :func:`~encircle.model.dynamics.saturate_input`'s rule but
    continuous in the state, so that the filtered input does not chatter on a bound; the
    turn rate within ``max_turn_rate`` and within the larger of the nominal's ``|turn0|``
    and the filter's ``budget`` (``safety.turn_budget``): a pair row nearly along the
    heading (head-on) would otherwise be met by an arbitrarily fast turn."""
    lo = max(-max_accel, -k * (v - lo_v))
    hi = min(max_accel, k * (hi_v - v))
    if hi < lo:  # (a speed a rounding beyond its bound)
        hi = lo
    return lo, hi, v * min(max_turn, max(abs(turn0), budget))


@njit(cache=True, error_model="numpy", _nrt=False)
def solve_qp(w0x, w0y, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi, wt,
             shift, acts=None, aj=None, first=False):
    """UAV ``i``'s programme (S3) from the nominal ``w_0``, its pair rows lowered by
    ``shift``: ``(wx, wy, found)``, exact (module docstring); ``found`` False when the
    polygon is empty. ``acts, aj``: the neighbours whose filter does not act and their
    accelerations (:func:`filter_uav`). ``first``: only whether the polygon is empty is
    wanted (the slack's bisection, :func:`state_slack`): the first feasible candidate is
    returned, not the nearest; ``found`` is the same, since the candidates are tried in the
    same order and any feasible one makes it True."""
    if _feasible(w0x, w0y, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi, wt,
                 shift, acts, aj):
        return w0x, w0y, True
    best, bx, by = np.inf, w0x, w0y
    K = m + 4
    for k in range(K):
        gx, gy, b, used = _row(k, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo,
                               hi, wt, shift, acts, aj)
        gap = b - (gx * w0x + gy * w0y)
        if not used or gap <= FEAS_TOL * (1.0 + abs(b)):
            continue  # only a violated constraint is active alone, or at a vertex with any
        # projection onto the line g . w = b (|g| = 1)
        wx, wy = w0x + gap * gx, w0y + gap * gy
        dist = gap * gap
        if dist < best and _feasible(wx, wy, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2,
                                     rng2, lo, hi, wt, shift, acts, aj):
            best, bx, by = dist, wx, wy
            if first:
                return bx, by, True
        for q in range(K):
            if q == k:
                continue
            hx, hy, e, used2 = _row(q, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2,
                                    lo, hi, wt, shift, acts, aj)
            if not used2:
                continue
            det = gx * hy - gy * hx
            if abs(det) < 1e-12:
                continue  # parallel lines meet nowhere (or everywhere: the projection above)
            wx = (b * hy - gy * e) / det
            wy = (gx * e - b * hx) / det
            dist = (wx - w0x) ** 2 + (wy - w0y) ** 2
            if dist < best and _feasible(wx, wy, m, i, y, c, vc, nbr, dense, ci, si, d2, g1,
                                         g2, rng2, lo, hi, wt, shift, acts, aj):
                best, bx, by = dist, wx, wy
                if first:
                    return bx, by, True
    return bx, by, best < np.inf


@njit(cache=True, error_model="numpy", _nrt=False)
def _least_slack(w0x, w0y, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo, hi, wt,
                 acts, aj):
    """The least lowering ``s >= 0`` of the pair rows that makes UAV ``i``'s polygon
    non-empty within the input box (``w_0`` inside the box: ``s`` = its worst violation
    brackets it, from ``w_0`` clipped into the box); bisection on feasibility."""
    top = 0.0
    bx, by = min(max(w0x, lo), hi), min(max(w0y, -wt), wt)  # a point of the box
    for k in range(m):
        gx, gy, b, used = _row(k, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2, lo,
                               hi, wt, 0.0, acts, aj)
        if used and b - (gx * bx + gy * by) > top:
            top = b - (gx * bx + gy * by)
    top = top * (1.0 + 1e-12) + 1e-300
    bot = 0.0
    for _ in range(_SLACK_STEPS):
        mid = 0.5 * (bot + top)
        _, _, ok = solve_qp(w0x, w0y, m, i, y, c, vc, nbr, dense, ci, si, d2, g1, g2, rng2,
                            lo, hi, wt, mid, acts, aj, True)  # (only whether it is empty)
        if ok:
            top = mid
        else:
            bot = mid
        if top - bot <= 1e-9 * top:
            break
    # a margin beyond the least slack: at the least slack itself the polygon is a point or
    # a thin wedge, whose nearest point to w_0 may lie arbitrarily far along it (a
    # near-degenerate pair row: a head-on pair seen along the heading)
    return top + _SLACK_MARGIN * (1.0 + top)


@njit(cache=True, error_model="numpy", _nrt=False)
def filter_uav(i, y, c, vc, nbr, m, dense, par, u, acc, acts=None, own=None, tc=-1):
    """Filter UAV ``i``'s applied input ``u[i]`` (and ``acc[i] = M_i u_i``) in place, over
    its ``m`` neighbours (``dense``: every other UAV; else ``nbr[i, :m]``); ``c[:, vc],
    c[:, vc + 1]``: every UAV's velocity. ``acts``: None (every UAV's filter acts), or
    ``(n,)`` with 0 where a UAV's does not (stuck or dropped): ``i`` then keeps the whole
    pair condition against it (S4 of :mod:`encircle.model.safety`), with its applied
    acceleration ``acc[j]``. ``own``: None (a UAV knows its own speed and heading), or what
    each UAV perceives of itself (``(n, >= 6)``: ``[x, y, vx, vy, cos phi, sin phi]``,
    :func:`.conditions.perceive`): the programme is then posed in its perceived frame and
    speed (the neighbours' relative states are sensed), and the input it returns acts
    through the true kinematics. ``tc``: the column of ``c`` that holds each UAV's
    ``cos phi`` (``sin phi`` the next, :func:`.rhs.kinematics`: the same values as here),
    or -1 (computed here). Returns the slack used (0: every constraint holds)."""
    kind = int(par[SF_KIND])
    v = y[i, V]
    if tc >= 0:
        ci, si = c[i, tc], c[i, tc + 1]
    else:
        ci, si = np.cos(y[i, PHI]), np.sin(y[i, PHI])
    vp, cp, sp = v, ci, si  # the speed and heading the filter works with
    if own is not None:
        cp, sp = own[i, 4], own[i, 5]
        vp = cp * own[i, 2] + sp * own[i, 3]
    d = par[SF_DIST]
    lo_v, hi_v = speed_bounds(par, i)
    rng2 = par[SF_RANGE] * par[SF_RANGE]
    slack = 0.0
    if kind == FILTER_POTENTIAL:
        # Khatib (1986, eq. 23) on the clearance eta = |p_ij| - d
        kp, eta0 = par[SF_KP], par[SF_RHO]
        ax, ay = acc[i, 0], acc[i, 1]
        if own is not None:  # the nominal p''_i as the UAV perceives it (M-hat u)
            ax = cp * u[i, 0] - vp * sp * u[i, 1]
            ay = sp * u[i, 0] + vp * cp * u[i, 1]
        for k in range(m):
            j = _neighbour(i, k, nbr, dense)
            px, py = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
            r2 = px * px + py * py
            if r2 > rng2 or r2 == 0.0:
                continue
            r = np.sqrt(r2)
            eta = max(r - d, 1e-3 * d)
            if eta < eta0:
                f = kp * (1.0 / eta - 1.0 / eta0) / (eta * eta * r)
                ax += f * px
                ay += f * py
        dv = cp * ax + sp * ay
        dphi = (-sp * ax + cp * ay) / vp
    else:
        d2, g1, g2 = d * d, par[SF_G1], par[SF_G2]
        # the speed barrier on the true bounds (speed_bounds lifts a free UAV's within an
        # adaptive step, .speed_bound; the barrier is continuous and needs no such care)
        lo, hi, wt = input_box(vp, v_min_of(par, i), v_max_of(par, i), accel_of(par, i),
                               turn_limit(vp, turn_of(par, i), bank_of(par, i)), g1,
                               u[i, 1], par[SF_TURN])
        w0x, w0y = u[i, 0], vp * u[i, 1]
        wx, wy, ok = solve_qp(w0x, w0y, m, i, y, c, vc, nbr, dense, cp, sp, d2, g1, g2, rng2,
                              lo, hi, wt, 0.0, acts, acc)
        if not ok:
            slack = _least_slack(w0x, w0y, m, i, y, c, vc, nbr, dense, cp, sp, d2, g1, g2,
                                 rng2, lo, hi, wt, acts, acc)
            wx, wy, ok = solve_qp(w0x, w0y, m, i, y, c, vc, nbr, dense, cp, sp, d2, g1, g2,
                                  rng2, lo, hi, wt, slack, acts, acc)
        dv, dphi = wx, wy / vp
    dv, dphi = saturate_input(v, dv, dphi, lo_v, hi_v, accel_of(par, i),
                              turn_limit(v, turn_of(par, i), bank_of(par, i)))
    u[i, 0] = dv
    u[i, 1] = dphi
    acc[i, 0] = ci * dv - v * si * dphi
    acc[i, 1] = si * dv + v * ci * dphi
    return slack


@njit(cache=True, error_model="numpy", _nrt=False)
def dense_filter(y, par, c, u, acc, acts=None, own=None):
    """Every UAV's input filtered over all pairs (the dense path; ``c[:, 2:6]``: the
    headings' cosines and sines and the velocities, :func:`.rhs.kinematics` of ``y``, as
    :func:`.rhs.control_law` holds them); ``acts``: None, or ``(n,)`` with 0 where a UAV's
    filter does not act, ``own`` what the UAVs perceive of themselves (:func:`filter_uav`).
    Returns the largest slack."""
    n = y.shape[0]
    worst = 0.0
    for i in range(n):
        if acts is not None:
            if acts[i] == 0.0:
                continue
        s = filter_uav(i, y, c, 4, c, n - 1, True, par, u, acc, acts, own, 2)
        if s > worst:
            worst = s
    return worst


@njit(cache=True, error_model="numpy", _nrt=False)
def list_filter(y, par, vel, nbr, cnt, u, acc, acts=None, vc=0, own=None):
    """Every UAV's input filtered over its neighbour list ``nbr[i, :cnt[i]]`` (the
    large-swarm path; ``vel[:, vc:vc + 2]``: the velocities); ``acts`` and ``own`` as
    :func:`dense_filter`'s. Returns the largest slack."""
    worst = 0.0
    cap = nbr.shape[1]
    for i in range(y.shape[0]):
        if acts is not None:
            if acts[i] == 0.0:
                continue
        s = filter_uav(i, y, vel, vc, nbr, min(cnt[i], cap), False, par, u, acc, acts, own)
        if s > worst:
            worst = s
    return worst


@njit(cache=True, error_model="numpy")
def _in_range(y, rng, nbr0, cnt0):
    """Each UAV's neighbours that may be within ``rng`` of it at positions ``y (n, >=2)``:
    ``(nbr (n, cap) int64, cnt (n,), found)``, row ``i`` ascending in
    ``nbr[i, :cnt[i]]``; every ``j`` with ``|p_ij|^2 <= rng^2`` is listed (a cell list of
    side just above ``rng``, :func:`.neighbours.build_lists`), and the others listed are
    unused rows of :func:`_row`, so a programme over the list is the dense one's, bit for
    bit (the same used rows in the same order; O(n d) work for ``d`` UAVs in range, not
    O(n^2)). ``found`` False, with the placeholders ``nbr0, cnt0``, up to ``DENSE_MAX_N``
    UAVs (every pair: no cell list to build, the same rows) or if a position is not finite
    (no grid): the dense loop then."""
    n = y.shape[0]
    if n <= DENSE_MAX_N:
        return nbr0, cnt0, False
    for i in range(n):
        if not (np.isfinite(y[i, X]) and np.isfinite(y[i, Y])):
            return nbr0, cnt0, False
    cnt = np.zeros(n, dtype=np.int64)
    cap = 32
    while True:
        nbr = np.empty((n, cap), dtype=np.int64)
        top = build_lists(y, rng * (1.0 + 1e-9), nbr, cnt)
        if top <= cap:
            break
        cap = top
    for i in range(n):
        nbr[i, :cnt[i]].sort()
    return nbr, cnt, True


@njit(cache=True, error_model="numpy", _nrt=False)
def _slack_rows(y, par, out, turn, acts, aj, c, nbr, cnt, dense):
    """:func:`state_slack`'s programmes, each UAV's, over every other UAV (``dense``) or
    its list ``nbr[i, :cnt[i]]``; ``c (n, 4)``: each UAV's velocity, cosine and sine of its
    heading. Without reference counts (``_nrt=False``: the arrays' atomic increments and
    decrements at each call of the solver were half of this kernel's time)."""
    n = y.shape[0]
    d = par[SF_DIST]
    for i in range(n):
        if acts is not None:
            if acts[i] == 0.0:
                out[i] = 0.0
                continue
        m = n - 1 if dense else cnt[i]
        v = y[i, V]
        ci, si = c[i, 2], c[i, 3]
        lo, hi, wt = input_box(v, v_min_of(par, i), v_max_of(par, i), accel_of(par, i),
                               turn_limit(v, turn_of(par, i), bank_of(par, i)), par[SF_G1],
                               0.0 if turn is None else turn[i], par[SF_TURN])
        w0x = min(max(0.0, lo), hi)
        # only whether the polygon is empty is wanted: the first feasible candidate will do
        _, _, ok = solve_qp(w0x, 0.0, m, i, y, c, 0, nbr, dense, ci, si, d * d, par[SF_G1],
                            par[SF_G2], par[SF_RANGE] ** 2, lo, hi, wt, 0.0, acts, aj, True)
        out[i] = 0.0 if ok else _least_slack(w0x, 0.0, m, i, y, c, 0, nbr, dense, ci, si,
                                             d * d, par[SF_G1], par[SF_G2],
                                             par[SF_RANGE] ** 2, lo, hi, wt, acts, aj)


@njit(cache=True, error_model="numpy")
def _slack_at(y, par, out, turn, acts, aj, c, nbr0, cnt0):
    """:func:`state_slack` with its scratch: ``c (n, 4)`` (each UAV's velocity, cosine and
    sine of its heading, computed once) and the placeholders of :func:`_in_range`."""
    for i in range(y.shape[0]):
        ci, si = np.cos(y[i, PHI]), np.sin(y[i, PHI])
        c[i, 0] = y[i, V] * ci
        c[i, 1] = y[i, V] * si
        c[i, 2] = ci
        c[i, 3] = si
    nbr, cnt, found = _in_range(y, par[SF_RANGE], nbr0, cnt0)
    _slack_rows(y, par, out, turn, acts, aj, c, nbr, cnt, not found)


@njit(cache=True, error_model="numpy")
def state_slack(y, par, out, turn=None, acts=None, aj=None):
    """The least slack ``out (n,)`` each UAV's constraints need at state ``y (n, >=4)``
    (the pairs within the range, found on a cell list beyond ``DENSE_MAX_N`` UAVs,
    :func:`_in_range`, every pair up to it; 0 where the
    constraints and the input limits can all hold), the turn rate within the budget or
    ``|turn[i]|`` if given (the filter's own box takes the nominal's
    turn rate, which the output does not hold: the applied one, never above it where it
    exceeds the budget, makes this an upper bound). It depends on the state only (and
    ``turn``), so the result finds the slack's times at the output samples. ``acts, aj``:
    None, or where the UAVs' filters act and their applied accelerations ``(n, 2)``
    (:func:`filter_uav`; 0 slack where a filter does not act)."""
    _slack_at(y, par, out, turn, acts, aj, np.empty((y.shape[0], 4)),
              np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=np.int64))


@njit(cache=True, error_model="numpy")
def slack_series(y, par, slack, turn=None, acts=None, aj=None):
    """:func:`state_slack` at each sample ``k`` of the states ``y (T, n, >=4)`` and turn
    rates ``turn (T, n)`` (or None), into ``slack (T, n)``: one compiled call for a run's
    samples (a call per sample cost about 3 us of dispatch each, 3 ms for a 100 s run
    sampled at 10 Hz, as much as the run of four UAVs itself), its scratch allocated once.
    ``acts (T, n), aj (T, n, 2)``: None, or where the filters act at each sample and the
    applied accelerations (:func:`filter_acts`)."""
    c = np.empty((y.shape[1], 4))
    nbr0, cnt0 = np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=np.int64)
    for k in range(y.shape[0]):
        if acts is None:
            if turn is None:
                _slack_at(y[k], par, slack[k], None, None, None, c, nbr0, cnt0)
            else:
                _slack_at(y[k], par, slack[k], turn[k], None, None, c, nbr0, cnt0)
        elif turn is None:
            _slack_at(y[k], par, slack[k], None, acts[k], aj[k], c, nbr0, cnt0)
        else:
            _slack_at(y[k], par, slack[k], turn[k], acts[k], aj[k], c, nbr0, cnt0)


def filter_acts(scenario, t) -> np.ndarray | None:
    """Where each UAV's own filter acts at the times ``t (T,)``: ``(T, n)``, 0 from the time
    a ``"stuck"`` or ``"drop"`` fault strikes that UAV (its inputs are no longer its
    law's), else 1; None for a scenario without such faults (every filter acts)."""
    off = [f for f in scenario.faults.faults if f.kind in ("stuck", "drop")]
    if not off:
        return None
    acts = np.ones((np.size(t), scenario.n))
    for f in off:
        acts[np.asarray(t) >= f.t, f.uav - 1] = 0.0
    return acts


def slack_events(scenario, t, states, inputs=None) -> list:
    """The ``"safety_slack"`` events of a run (:mod:`encircle.model.safety`): one per UAV
    and episode of output samples ``t (T,)`` at which its constraints need a slack, with
    ``"time"``, ``"until"``, ``"uav"`` (1-based) and the largest ``"slack"`` (m/s^2),
    from the sampled ``states (T, n, >=4)`` and applied ``inputs (T, n, 2)``
    (:func:`state_slack`; a stuck or dropped UAV's own filter no longer acts and the others
    keep the whole pair condition against it, :func:`filter_acts`); none without a CBF
    filter."""
    if scenario.safety.filter != "cbf":
        return []
    from encircle.engine.layout import SLOTS
    from encircle.model.registry import pack_engine_params

    par = pack_engine_params(scenario, SLOTS, 1.0)
    T, n = states.shape[0], states.shape[1]
    slack = np.zeros((T, n))
    # the arrays as they are, not copies of their columns (the kernel reads x, y, v, phi and
    # the turn rates in place; the copies were a quarter of this function's time)
    y = np.ascontiguousarray(states, dtype=float)
    turn = None if inputs is None else np.asarray(inputs, dtype=float)[:, :, 1]
    acts, aj = filter_acts(scenario, t), None
    if acts is not None:
        # the applied accelerations p''_j = M_j u_j (eqn:model) of the UAVs that do not filter
        aj = np.zeros((T, n, 2))
        if inputs is not None:
            v, ph = y[:, :, V], y[:, :, PHI]
            du, dp = inputs[:, :, 0], inputs[:, :, 1]
            aj[..., 0] = np.cos(ph) * du - v * np.sin(ph) * dp
            aj[..., 1] = np.sin(ph) * du + v * np.cos(ph) * dp
    slack_series(y, par, slack, turn, acts, aj)  # the samples in one compiled call
    out = []
    for i in range(n):
        on = slack[:, i] > 0.0
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            out.append({"time": float(t[a]), "until": float(t[b - 1]), "uav": i + 1,
                        "event": "safety_slack", "slack": float(slack[a:b, i].max())})
    return out
