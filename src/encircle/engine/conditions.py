"""Real conditions in the compiled loop: output feedback, faults, messages and wind.

The ideal law (:func:`.rhs.control_law`) visits each unordered pair once, relying on the
pair term being odd. Under real conditions what UAV ``i`` knows of ``j`` is not what ``j``
knows of ``i`` (a message, a mask, an estimate), so :func:`conditioned_law` visits ordered
pairs: ``c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j)`` (``eqn:controllerCJ``) with
``i``'s own perceived state and ``j`` as ``i`` knows it. It runs only when the run's
``par[COND]`` is set (faults, ``[comm] period > 0`` or ``speed_source = "observer"``), on
the dense path; the large-swarm path's law, on neighbour lists, is
:mod:`.swarm_conditions`'s, with the same semantics. A batch with no real
condition at all passes ``env = ()`` and its compiled loop contains none of this module's
code (the entry points :func:`cond_control`, :func:`cond_wind`, :func:`next_boundary` and
:func:`.swarm.step_start` are then no-ops, chosen by type).

``model[5] = env = (wind (Kw, 2), ft (F, FT_COLUMNS), moves (Mv, 3), lk (3, n+1),
ring (M, n, 10), view (n, n, 10), cint (4,), pv (n, 8), rev (n, cap), iscr (2, n+1))`` for
one run, indexed by the ``E_*`` constants:

* ``wind``: the wind table (:mod:`encircle.model.wind`), read when ``par[WIND]`` is set;
* ``ft``: the fault table (:mod:`encircle.model.faults`, columns ``FT_*``), written as faults
  strike; ``moves`` the slot moves of the drops under ``reslot``
  (:func:`encircle.model.faults.slot_moves`); ``lk = [send, hear, acts]`` the link masks the
  faults imply (0: that UAV stopped sending / hearing; the target, index ``n``, always
  sends) and where a UAV's own safety filter still acts (0: stuck or dropped, its inputs
  no longer its law's; :mod:`.safety_filter`);
* ``ring[k % M, j] = [x, y, vx, vy, ax, ay, t_k, k, ax', ay']``: UAV ``j``'s broadcast
  ``k`` (desired ``p''`` in ``ax, ay``, applied in ``ax', ay'``);
  ``view[i, j]`` the message ``i`` holds from ``j`` (``t_k = -inf``: none yet; on the
  large-swarm path ``view[i, k]`` is the message from ``i``'s ``k``-th list neighbour);
  ``cint = [next broadcast k, next read m, M, inbox misses]`` (:mod:`encircle.model.comm`);
* ``pv[i] = [x, y, vx, vy, cos phi, sin phi, p''_x, p''_y]``: what UAV ``i`` perceives of
  itself, and its desired acceleration (before the actuator limits);
* ``rev``, ``iscr``: the large-swarm path's reverse list slots and integer scratch
  (:mod:`.swarm_conditions`; empty on the dense path).

A dropped UAV leaves the graph (:func:`dropped`): the sampled ``lambda_2`` is that of the
UAVs still flying and the target (:func:`lambda2_flying`, 0 with none left) and its path to
the target is no longer tracked (:func:`forget_dropped`: no connectivity event of it).

Output feedback (``speed_source = "observer"``): UAV ``i`` perceives its speed as its
observer's estimate ``vh_i`` clipped to ``[v_min, v_max]`` (it knows its bounds; this keeps
``M_i`` of ``eqn:model`` invertible while a poor estimate converges) and its heading as
measured (true heading plus the seeded measurement noise); positions are true. The input is
``u_i = M_i^-1 p''_i`` with the perceived ``M_i``; the speed bound (reading decision 8) is the
airframe's and acts on the true speed, and the applied ``p''_i = M_i u_i`` uses the true
kinematics. Neighbours' velocities are their perceived ones (they broadcast estimates).

Measured feedback (``noise.feedback = "measured"``, ``par[FEEDBACK]``): UAV ``i`` perceives
its position and heading as measured, ``p_i + n_k`` and ``phi_i + n_k`` with ``n_k`` the seeded
noise table's sample ``k = floor(t / noise.period)`` (the observer's sample, one draw per
sample); its speed as its source gives it. Its weights (``eqn:adj``) are from its perceived
position, and it broadcasts its perceived state. The target's state as the UAVs use it is
measured (:func:`measure_target`): sampled every ``noise.target_period`` and held (or
continuous), ``noise.target_latency`` old, with its own noise. A GPS speed
(``speed_source = "gps"``, ``par[GPS]``): the ground speed ``|v (cos phi, sin phi) + w|`` (the
wind ``w`` included; without wind, the airspeed) plus the table's speed noise at the
sample, clipped to ``[v_min, v_max]`` as the observer's estimate is (the bounds widened to the
true speed where an integrator stage has it beyond them, so that an exact GPS reads the true
speed). With every noise zero the perceived states are the true ones, the same numbers.
"""

import numpy as np
from numba import njit
from numba.extending import overload

from encircle.model.comm import delivered
from encircle.model.dynamics import saturate_input, turn_limit
from encircle.model.graph import edge_weight
from encircle.numerics.callbacks import call_one
from encircle.numerics.kernels import JACOBI_MAX, table_interval
from encircle.engine.safety_filter import dense_filter
from encircle.engine.fleet import accel_of, bank_of, turn_of, v_max_of, v_min_of
from encircle.engine.speed_bound import speed_bounds
from encircle.engine.moving_slots import (
    dense_slot_terms,
    relative_state,
    slot_at,
    slot_turn,
    slot_velocity_x,
    slot_velocity_y,
)
from encircle.engine.layout import (
    COND,
    FEEDBACK,
    GPS,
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
    NOISE_PERIOD,
    ORBIT,
    PHI,
    RANGE,
    RHO_BOUND,
    ROUNDS,
    ROUNDS_FLOOR,
    ROUNDS_TOL,
    SF_KIND,
    SIGMA,
    SPEED_SRC,
    TAB_H,
    TGT_LATENCY,
    TGT_PERIOD,
    TS,
    V,
    VH,
    WIND,
    WIND_PERIOD,
    X,
    Y,
)
from encircle.engine.rhs import (
    control_law,
    count_short,
    exact_accelerations,
    kinematics,
    lambda2,
    laplacian_lambda2,
    rooted_by_rows,
    sweep_accelerations,
    target_at,
    target_floor,
)

__all__ = ["env_of", "cond_control", "cond_wind", "conditioned_law", "perceives", "perceive",
           "measure_target", "noise_sample", "add_wind",
           "wind_at", "conditioned_inputs", "dense_step_start", "next_boundary", "apply_moves",
           "struck_due", "dropped", "lambda2_flying", "cond_lambda2", "forget_dropped",
           "FT_T", "FT_UAV", "FT_KIND", "FT_STRUCK", "FT_U0", "FT_U1", "FT_RESLOT", "FT_MV0",
           "FT_MV1", "KIND_DROP", "KIND_SILENT", "KIND_STUCK", "E_WIND", "E_FT", "E_MOVES",
           "E_LK", "E_RING", "E_VIEW", "E_CINT", "E_PV", "E_REV", "E_ISCR", "ENV_SIZE"]

# fault-table columns (encircle.model.faults builds the table)
FT_T, FT_UAV, FT_KIND, FT_STRUCK, FT_U0, FT_U1, FT_RESLOT, FT_MV0, FT_MV1 = range(9)
KIND_DROP, KIND_SILENT, KIND_STUCK = 0, 1, 2
# one run's env entries (module docstring)
E_WIND, E_FT, E_MOVES, E_LK, E_RING, E_VIEW, E_CINT, E_PV, E_REV, E_ISCR = range(10)
ENV_SIZE = 10


def _empty(env_type) -> bool:
    return len(env_type.types) == 0


def env_of(env, r):
    """Run ``r``'s ``env`` from the batch's ``(wind (Kw, K, 2), widx (R,), ft (R, F, C),
    moves (R, Mv, 3), lk (R, 3, n+1), ring (R, M, n, 10), view (R, n', n'', 10), cint (R, 4),
    pv (R, n, 8), rev (R, n', cap), iscr (R, 2, n+1))``, or ``()`` (a batch without any real
    condition: its compiled loop has none of this module's code)."""
    raise NotImplementedError  # pragma: no cover - compiled: see overload


@overload(env_of, jit_options={"cache": True})
def _env_of(env, r):
    if _empty(env):
        return lambda env, r: ()

    def impl(env, r):
        wind, widx, ft, moves, lk, ring, view, cint, pv, rev, iscr = env
        return (wind[widx[r]], ft[r], moves[r], lk[r], ring[r], view[r], cint[r], pv[r],
                rev[r], iscr[r])
    return impl


def cond_control(t, y, model, work, law):
    """The dense path's law: :func:`conditioned_law` when ``par[COND]`` is set, else the
    ideal :func:`.rhs.control_law` (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(cond_control, jit_options={"cache": True})
def _cond_control(t, y, model, work, law):
    if _empty(model.types[5]):
        return lambda t, y, model, work, law: control_law(t, y, model, work, law)

    def impl(t, y, model, work, law):
        if model[0][COND] > 0.0:
            conditioned_law(t, y, model, work, law)
        else:  # the ideal law with the ideal model's type: its compiled code is reused
            control_law(t, y, (model[0], model[1], model[2], model[3], model[4], ()), work,
                        law)
    return impl


def cond_wind(t, par, model, dy):
    """The wind in ``dy`` when ``par[WIND]`` is set (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(cond_wind, jit_options={"cache": True}, inline="always")
def _cond_wind(t, par, model, dy):
    if _empty(model.types[5]):
        return lambda t, par, model, dy: None

    def impl(t, par, model, dy):
        if par[WIND] > 0.0:
            add_wind(t, par, model[5][E_WIND], dy)
    return impl


@njit(cache=True, inline="always")
def wind_at(t, wtab, period):
    """The wind ``(w_x, w_y)`` at ``t`` from a :meth:`encircle.model.wind.Wind.table` (linear
    between samples; a one-row table is constant)."""
    if wtab.shape[0] == 1:
        return wtab[0, 0], wtab[0, 1]
    k, th = table_interval(t, period, wtab.shape[0])
    return ((1.0 - th) * wtab[k, 0] + th * wtab[k + 1, 0],
            (1.0 - th) * wtab[k, 1] + th * wtab[k + 1, 1])


@njit(cache=True, error_model="numpy", _nrt=False)
def add_wind(t, par, wtab, dy):
    """The wind in the kinematics (``eqn:model`` plus wind): ``x' += w_x``, ``y' += w_y``."""
    wx, wy = wind_at(t, wtab, par[WIND_PERIOD])
    for i in range(dy.shape[0]):
        dy[i, X] += wx
        dy[i, Y] += wy


@njit(cache=True, error_model="numpy", inline="always")
def noise_sample(t, period, noise):
    """The noise table's row at time ``t``: ``floor(t / period)``, the last row beyond it
    (0 for a one-row, all-zero table)."""
    kn = 0
    if noise.shape[0] > 1:
        kn = int(t / period)
        if kn > noise.shape[0] - 1:
            kn = noise.shape[0] - 1
    return kn


@njit(cache=True, inline="always")
def perceives(par):
    """True when a UAV knows its own state only as perceived: its speed from the observer
    in the loop or a GPS, or its position and heading measured (``noise.feedback``)."""
    return par[SPEED_SRC] > 0.0 or par[FEEDBACK] > 0.0 or par[GPS] > 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def perceive(t, y, par, noise, c, pv, wtab):
    """``pv`` = each UAV's perceived ``[x, y, vx, vy, cos phi, sin phi]`` (module
    docstring); ``c[:, 2:6]`` holds the true kinematics, ``wtab`` the wind table (read
    when ``par[WIND]`` is set: a GPS measures the ground speed)."""
    n = y.shape[0]
    obs, meas, gps = par[SPEED_SRC] > 0.0, par[FEEDBACK] > 0.0, par[GPS] > 0.0
    if perceives(par):
        kn = noise_sample(t, par[NOISE_PERIOD], noise)
        wx, wy = 0.0, 0.0
        windy = gps and par[WIND] > 0.0
        if windy:
            wx, wy = wind_at(t, wtab, par[WIND_PERIOD])
        for i in range(n):
            if obs:
                v = y[i, VH]
            elif windy:  # GPS ground speed |v (cos phi, sin phi) + w| plus its noise
                gx, gy = y[i, V] * c[i, 2] + wx, y[i, V] * c[i, 3] + wy
                v = np.sqrt(gx * gx + gy * gy) + noise[kn, i, 3]
            elif gps:  # GPS ground speed (no wind: the airspeed) plus its noise
                v = y[i, V] + noise[kn, i, 3]
            else:
                v = y[i, V]
            if obs:
                lo, hi = v_min_of(par, i), v_max_of(par, i)
                if v < lo:
                    v = lo
                elif v > hi:
                    v = hi
            elif gps:  # the noise takes it no further than the bounds (or the true speed)
                lo, hi = min(v_min_of(par, i), y[i, V]), max(v_max_of(par, i), y[i, V])
                if v < lo:
                    v = lo
                elif v > hi:
                    v = hi
            ph = y[i, PHI]
            if obs or meas:
                ph = y[i, PHI] + noise[kn, i, 2]
            ci, si = np.cos(ph), np.sin(ph)
            if meas:  # measured position: the same sample's noise
                pv[i, 0] = y[i, X] + noise[kn, i, 0]
                pv[i, 1] = y[i, Y] + noise[kn, i, 1]
            else:
                pv[i, 0] = y[i, X]
                pv[i, 1] = y[i, Y]
            pv[i, 2] = v * ci
            pv[i, 3] = v * si
            pv[i, 4] = ci
            pv[i, 5] = si
    else:
        for i in range(n):
            pv[i, 0] = y[i, X]
            pv[i, 1] = y[i, Y]
            pv[i, 2] = c[i, 4]
            pv[i, 3] = c[i, 5]
            pv[i, 4] = c[i, 2]
            pv[i, 5] = c[i, 3]


@njit(cache=True, error_model="numpy", _nrt=False)
def measure_target(t, n, par, ttab, noise, tgt):
    """The target's state as the UAVs use it, into ``tgt (6,)`` which holds the true one at
    ``t`` (:func:`.rhs.target_at`), under ``noise.feedback = "measured"`` (module docstring):
    the measurement of time ``tm = max(t - latency, 0)``; with a ``target_period`` ``P`` its
    sample ``k = floor(tm / P)`` taken at ``k P`` and held (position, velocity and
    acceleration as they were then), else ``tm`` itself (``k = floor(tm / noise.period)``
    for the noise); position and velocity plus the noise table's target row ``n`` at ``k``.
    Untouched otherwise."""
    if par[FEEDBACK] == 0.0:
        return
    P, tm = par[TGT_PERIOD], t - par[TGT_LATENCY]
    if tm < 0.0:
        tm = 0.0
    if P > 0.0:
        k = int(tm / P)
        target_at(k * P, ttab, par[TAB_H], tgt)
    else:
        k = int(tm / par[NOISE_PERIOD])
        if tm != t:
            target_at(tm, ttab, par[TAB_H], tgt)
    if noise.shape[0] > 1:
        if k > noise.shape[0] - 1:
            k = noise.shape[0] - 1
        for q in range(4):
            tgt[q] += noise[k, n, q]


@njit(cache=True, error_model="numpy", _nrt=False)
def conditioned_law(t, y, model, work, law):
    """The control law under real conditions (module docstring): writes ``u``, ``acc`` and
    ``rooted`` of ``work`` as :func:`.rhs.control_law` does. ``c[:, 2:6]`` must hold
    :func:`.rhs.kinematics` of ``y``."""
    par, lp, offsets, ttab, noise, env = model
    ft, lk, view, pv = env[E_FT], env[E_LK], env[E_VIEW], env[E_PV]
    u, acc, acc_mem, u_hold, rooted, W, G, c, tgt = work[:9]
    n = y.shape[0]
    R, sgm = par[RANGE], par[SIGMA]
    floor = target_floor(par)
    mode = int(par[MODE])
    comm = par[C_PERIOD] > 0.0
    extrapolate = par[C_HOLD] > 0.0
    send, hear = lk[0], lk[1]
    target_at(t, ttab, par[TAB_H], tgt)
    measure_target(t, n, par, ttab, noise, tgt)
    perceive(t, y, par, noise, c, pv, env[E_WIND])
    om = par[ORBIT]  # the slots' rotation rate (encircle.model.orbit; 0: fixed slots)
    cs, sn = slot_turn(t, om)

    # weights (eqn:adj) of the links i hears and consensus terms over ordered pairs:
    # c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j), j as i knows it (eqn:controllerCJ)
    for i in range(n):
        # ph_i = p_i - P_i(t), p'_i - P'_i(t) (.moving_slots; the fixed P_i when om = 0)
        phx, phy, vix, viy = relative_state(pv[i, 0], pv[i, 1], pv[i, 2], pv[i, 3], offsets,
                                            i, cs, sn, om)
        cx, cy = 0.0, 0.0
        W[i, i] = 0.0
        for j in range(n + 1):
            if j == i:
                continue
            ts = t  # the time j's state is from (a held message's, below)
            if j == n:  # the target, observed directly
                px, py, vjx, vjy = tgt[0], tgt[1], tgt[2], tgt[3]
                qx, qy = px, py
                ok = hear[i]
            else:
                if comm:
                    ts = view[i, j, 6]
                    if ts == -np.inf:
                        W[i, j] = 0.0
                        continue
                    px, py, vjx, vjy = view[i, j, 0], view[i, j, 1], view[i, j, 2], view[i, j, 3]
                    if extrapolate:
                        a = t - ts
                        ax, ay = view[i, j, 8], view[i, j, 9]  # applied p''_j
                        px += (vjx + 0.5 * ax * a) * a
                        py += (vjy + 0.5 * ay * a) * a
                        vjx += ax * a
                        vjy += ay * a
                else:
                    px, py, vjx, vjy = pv[j, 0], pv[j, 1], pv[j, 2], pv[j, 3]
                qx, qy = px - offsets[j, 0], py - offsets[j, 1]
                if om != 0.0:  # j's slot when its state was (held: its message's time)
                    cj, sj = (cs, sn) if (not comm or extrapolate) else slot_turn(ts, om)
                    ox, oy = slot_at(offsets, j, cj, sj)
                    qx, qy = px - ox, py - oy
                    vjx -= slot_velocity_x(om, ox, oy)
                    vjy -= slot_velocity_y(om, ox, oy)
                ok = send[j] * hear[i]
            dx, dy = pv[i, 0] - px, pv[i, 1] - py  # i's perceived distance (true: p_i)
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sgm)
            if j == n and w < floor:
                w = floor
            w *= ok
            W[i, j] = w
            if w > 0.0:
                gx, gy = call_one(law, phx - qx, phy - qy, vix - vjx, viy - vjy, lp)
                cx -= w * gx
                cy -= w * gy
        c[i, 0] = cx
        c[i, 1] = cy
    W[n, n] = 0.0
    if om != 0.0:  # the slots' accelerations in the right-hand side (.moving_slots)
        dense_slot_terms(n, W, offsets, cs, sn, om, c)

    # which UAVs have a path to the target in the graph of what they hear (Theorem 1)
    rooted_by_rows(n, W, rooted)

    hold_unrooted = mode == MODE_EXACT or comm
    if comm:
        # neighbours' accelerations from their messages (zero in the "target" mode)
        for i in range(n):
            if rooted[i] == 0:
                acc[i, 0] = 0.0
                acc[i, 1] = 0.0
                continue
            wsum = W[i, n]
            ax = W[i, n] * tgt[4] + c[i, 0]
            ay = W[i, n] * tgt[5] + c[i, 1]
            for j in range(n):
                if j != i and W[i, j] > 0.0:
                    wsum += W[i, j]
                    if mode != MODE_TARGET:
                        ax += W[i, j] * view[i, j, 4]
                        ay += W[i, j] * view[i, j, 5]
            acc[i, 0] = ax / wsum
            acc[i, 1] = ay / wsum
    elif mode == MODE_EXACT:
        # [(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c (reading decision 3), with
        # the links each UAV hears (rows: row-diagonally dominant, elimination is stable)
        exact_accelerations(n, W, rooted, c, tgt, G, acc)
    else:  # "previous", "rounds", "chebyshev", "target" as in the ideal law
        sweep_accelerations(n, W, c, tgt, acc_mem, G, acc, mode, int(par[ROUNDS]),
                            par[RHO_BOUND])
        if mode == MODE_ROUNDS or mode == MODE_CHEBYSHEV:
            count_short(n, W, c, tgt, rooted, acc, par[ROUNDS_TOL], par[ROUNDS_FLOOR],
                        work[10])

    conditioned_inputs(y, par, pv, c, ft, acc, u, rooted, hold_unrooted)
    if par[SF_KIND] > 0.0:  # the safety filter (encircle.model.safety) on the sensed states
        if perceives(par):
            dense_filter(y, par, c, u, acc, lk[2], pv)  # in each UAV's perceived frame
        else:
            dense_filter(y, par, c, u, acc, lk[2])


@njit(cache=True, error_model="numpy", _nrt=False)
def conditioned_inputs(y, par, pv, c, ft, acc, u, rooted, hold_unrooted):
    """The inputs from the desired accelerations ``acc (n, 2)`` under real conditions, into
    ``u`` (and the applied ``p''`` into ``acc``): ``u_i = M_i^-1 p''_i`` (``eqn:model``) with
    the perceived ``M_i`` (``pv``), the limits, the speed bound on the true speed, a stuck
    UAV's frozen inputs (``ft``), the applied ``p''`` from the true kinematics (``c[:,
    2:4]``). The desired ``p''_i`` is kept for the messages (``pv[:, 6:8]``); a UAV without a
    path to the target holds speed and heading when ``hold_unrooted``. Both paths' laws end
    here."""
    n = y.shape[0]
    for i in range(n):
        pv[i, 6] = acc[i, 0]
        pv[i, 7] = acc[i, 1]
        ci, si = pv[i, 4], pv[i, 5]
        vp = pv[i, 2] * ci + pv[i, 3] * si
        ax, ay = acc[i, 0], acc[i, 1]
        if (hold_unrooted and rooted[i] == 0) or (ax == 0.0 and ay == 0.0):
            dv, dphi = 0.0, 0.0
        else:
            dv = ci * ax + si * ay
            dphi = (-si * ax + ci * ay) / vp
        lo, hi = speed_bounds(par, i)
        dv, dphi = saturate_input(y[i, V], dv, dphi, lo, hi, accel_of(par, i),
                                  turn_limit(y[i, V], turn_of(par, i), bank_of(par, i)))
        u[i, 0] = dv
        u[i, 1] = dphi
    for k in range(ft.shape[0]):  # stuck UAVs: inputs frozen (the speed bound still acts)
        if ft[k, FT_STRUCK] > 0.0 and int(ft[k, FT_KIND]) == KIND_STUCK:
            i = int(ft[k, FT_UAV])
            lo, hi = speed_bounds(par, i)
            u[i, 0], u[i, 1] = saturate_input(y[i, V], ft[k, FT_U0], ft[k, FT_U1], lo, hi,
                                              np.inf, np.inf)
    for i in range(n):
        v, ci, si = y[i, V], c[i, 2], c[i, 3]
        acc[i, 0] = ci * u[i, 0] - v * si * u[i, 1]
        acc[i, 1] = si * u[i, 0] + v * ci * u[i, 1]


@njit(cache=True)
def _next_fault(ft):
    t = np.inf
    for k in range(ft.shape[0]):
        if ft[k, FT_STRUCK] == 0.0 and ft[k, FT_T] < t:
            t = ft[k, FT_T]
    return t


@njit(cache=True)
def _next_boundary(model):
    """The next instant a step must end at: a fault still to strike, a broadcast or an
    inbox read (inf: none)."""
    par, env = model[0], model[5]
    tb = _next_fault(env[E_FT])
    P = par[C_PERIOD]
    if P > 0.0:
        cint = env[E_CINT]
        tb = min(tb, cint[0] * P, cint[1] * P + par[C_LATENCY])
    return tb


@njit(cache=True, inline="always")
def struck_due(ft, k, t):
    """Whether fault ``k`` of ``ft`` is still to strike and due at ``t``."""
    return ft[k, FT_STRUCK] == 0.0 and t >= ft[k, FT_T] - 1e-12 * max(1.0, ft[k, FT_T])


@njit(cache=True)
def apply_moves(ft, k, moves, u, lk, offsets):
    """Strike fault ``k`` of ``ft``, its law's inputs ``u`` just computed: a stuck UAV keeps
    them (the held ones under a zero-order hold), a silent or dropped UAV's links go, and a
    drop under ``reslot`` moves the slots of its rows of ``moves``
    (:func:`encircle.model.faults.slot_moves`)."""
    i = int(ft[k, FT_UAV])
    ft[k, FT_STRUCK] = 1.0
    ft[k, FT_U0] = u[i, 0]
    ft[k, FT_U1] = u[i, 1]
    kind = int(ft[k, FT_KIND])
    if kind == KIND_DROP or kind == KIND_SILENT:
        lk[0, i] = 0.0
    if kind == KIND_DROP:
        lk[1, i] = 0.0
    if kind == KIND_DROP or kind == KIND_STUCK:  # its own safety filter no longer acts
        lk[2, i] = 0.0
    if ft[k, FT_RESLOT] > 0.0:
        for q in range(int(ft[k, FT_MV0]), int(ft[k, FT_MV1])):
            j = int(moves[q, 0])
            offsets[j, 0] = moves[q, 1]
            offsets[j, 1] = moves[q, 2]


@njit(cache=True)
def _strike(t, y, model, work, law):
    """Strike the faults due at ``t`` (:func:`apply_moves`, from the law's inputs at ``t``)."""
    par, offsets, env = model[0], model[2], model[5]
    ft, moves, lk = env[E_FT], env[E_MOVES], env[E_LK]
    from_law = True
    for k in range(ft.shape[0]):
        if struck_due(ft, k, t):
            if from_law:
                kinematics(y, work[7])
                conditioned_law(t, y, model, work, law)
                from_law = False
            apply_moves(ft, k, moves, work[3] if par[TS] > 0.0 else work[0], lk, offsets)
    return not from_law


@njit(cache=True)
def _broadcast(t, y, model, work, law, k):
    """Every UAV's broadcast ``k`` (at ``t = k * period``) into the ring: perceived
    position and velocity at ``t``, and its desired acceleration ``p''`` at ``t`` (its law's,
    before the actuator limits, as in the exact mode's system; computed with the inbox it
    held until ``t``)."""
    env = model[5]
    ring, cint, pv = env[E_RING], env[E_CINT], env[E_PV]
    kinematics(y, work[7])
    conditioned_law(t, y, model, work, law)  # pv at t; acc with the inbox held until t
    s = k % cint[2]
    for j in range(y.shape[0]):
        for q in range(4):
            ring[s, j, q] = pv[j, q]
        ring[s, j, 4] = pv[j, 6]
        ring[s, j, 5] = pv[j, 7]
        ring[s, j, 6] = t
        ring[s, j, 7] = k
        ring[s, j, 8] = work[1][j, 0]  # applied p''_j, for extrapolation
        ring[s, j, 9] = work[1][j, 1]


@njit(cache=True)
def _read(model, m):
    """Inbox read ``m`` of every UAV: per link, the newest message delivered by now."""
    par, env = model[0], model[5]
    ring, view, cint = env[E_RING], env[E_VIEW], env[E_CINT]
    n = view.shape[0]
    M = cint[2]
    seed, loss, jit, P = int(par[C_SEED]), par[C_LOSS], par[C_JITTER], par[C_PERIOD]
    for i in range(n):
        for j in range(n):
            if j == i:
                continue
            k0 = int(view[i, j, 7])
            for k in range(m, max(k0, m - M, -1), -1):  # newest first
                s = k % M
                if int(ring[s, j, 7]) != k:
                    continue
                if delivered(seed, k, i, j, m, loss, jit, P):
                    for q in range(10):
                        view[i, j, q] = ring[s, j, q]
                    break


@njit(cache=True)
def dense_step_start(t, y, model, work, law):
    """At a step start of the dense path: strike the faults due, broadcast and read the
    messages due. Returns True if the right-hand side changed (the entry point for both
    paths is :func:`.swarm.step_start`)."""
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
            _read(model, cint[1])
            cint[1] += 1
            changed = True
    return changed


def next_boundary(model):
    """The next instant a step must end at: a fault still to strike, a broadcast or an
    inbox read (inf: none; compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(next_boundary, jit_options={"cache": True}, inline="always")
def _next_boundary_ov(model):
    if _empty(model.types[5]):
        return lambda model: np.inf
    return lambda model: _next_boundary(model)


# ---------------------------------------------------------------- a dropped UAV leaves the graph
@njit(cache=True, error_model="numpy", inline="always")
def dropped(ft, i, t):
    """Whether UAV ``i`` has left the swarm by time ``t``: a drop of it at or before ``t``
    in the fault table ``ft`` (the rule of :func:`encircle.model.faults.formation_error`,
    ``t >= t_drop``, so the graph and the formation lose it at the same sample)."""
    for k in range(ft.shape[0]):  # padding rows have t = inf: never
        if int(ft[k, FT_KIND]) == KIND_DROP and int(ft[k, FT_UAV]) == i and t >= ft[k, FT_T]:
            return True
    return False


@njit(cache=True, error_model="numpy", _nrt=True)
def lambda2_flying(t, y, tgt, par, ft, L):
    """``lambda_2`` at time ``t`` of the graph (``eqn:adj``, ``eqn:lapc``) of the UAVs still
    flying (not :func:`dropped`) and the target at ``tgt[:2]``; 0 once every UAV dropped out
    (the target alone). With no drop yet it is :func:`.rhs.lambda2` (warm-started, ``L``
    its work space); after one, the survivors' Laplacian is built in ``L[:m, :m]`` and solved
    from scratch (the agents changed under the carried eigenvector)."""
    n = y.shape[0]
    R, sgm, floor = par[RANGE], par[SIGMA], target_floor(par)
    k = 0
    for i in range(n):
        if not dropped(ft, i, t):
            k += 1
    if k == n:
        return lambda2(y, tgt, R, sgm, floor, L)
    if k == 0:
        return 0.0
    alive = np.empty(n, dtype=np.bool_)
    for i in range(n):
        alive[i] = not dropped(ft, i, t)
    m = k + 1  # survivors in index order, then the target
    for a in range(m):
        for b in range(m):
            L[a, b] = 0.0
    a = 0
    for i in range(n):
        if not alive[i]:
            continue
        b = a + 1
        for j in range(i + 1, n + 1):
            if j < n:
                if not alive[j]:
                    continue
                dx, dy = y[i, X] - y[j, X], y[i, Y] - y[j, Y]
            else:
                dx, dy = y[i, X] - tgt[0], y[i, Y] - tgt[1]
            w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sgm)
            if j == n and w < floor:
                w = floor
            L[a, b] = -w
            L[b, a] = -w
            L[a, a] += w
            L[b, b] += w
            b += 1
        a += 1
    if m > JACOBI_MAX:
        return np.linalg.eigvalsh(np.ascontiguousarray(L[:m, :m]))[1]
    return laplacian_lambda2(L[:m], k)  # m rows: too few for the warm start, so cold


def cond_lambda2(t, y, tgt, par, model, L):
    """``lambda_2`` of the UAVs still flying and the target: :func:`lambda2_flying` with the
    run's fault table, or :func:`.rhs.lambda2` in a batch without real conditions
    (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(cond_lambda2, jit_options={"cache": True})
def _cond_lambda2(t, y, tgt, par, model, L):
    if _empty(model.types[5]):
        return lambda t, y, tgt, par, model, L: lambda2(y, tgt, par[RANGE], par[SIGMA],
                                                        target_floor(par), L)
    return lambda t, y, tgt, par, model, L: lambda2_flying(t, y, tgt, par, model[5][E_FT], L)


@njit(cache=True, error_model="numpy", _nrt=False)
def _forget_dropped(ft, rooted, prev_rooted):
    for k in range(ft.shape[0]):
        if ft[k, FT_STRUCK] > 0.0 and int(ft[k, FT_KIND]) == KIND_DROP:
            i = int(ft[k, FT_UAV])
            prev_rooted[i] = rooted[i]


def forget_dropped(model, rooted, prev_rooted):
    """Stop tracking the path to the target of every UAV a drop has struck (its ``prev_rooted``
    follows ``rooted``): it left the graph, so it neither loses nor regains a path and
    :func:`.stepping.track_events` records no event of it; only the survivors' count
    (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(forget_dropped, jit_options={"cache": True}, inline="always")
def _forget_dropped_ov(model, rooted, prev_rooted):
    if _empty(model.types[5]):
        return lambda model, rooted, prev_rooted: None
    return lambda model, rooted, prev_rooted: _forget_dropped(model[5][E_FT], rooted,
                                                              prev_rooted)
