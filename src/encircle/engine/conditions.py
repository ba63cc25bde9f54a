"""Real conditions in the compiled loop: output feedback, faults, messages and wind.

The ideal law (:func:`.rhs.control_law`) visits each unordered pair once, relying on the
pair term being odd. Under real conditions what UAV ``i`` knows of ``j`` is not what ``j``
knows of ``i`` (a message, a mask, an estimate), so :func:`conditioned_law` visits ordered
pairs: ``c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j)`` (``eqn:controllerCJ``) with
``i``'s own perceived state and ``j`` as ``i`` knows it. It runs only when the run's
``par[COND]`` is set (faults, ``[comm] period > 0`` or ``speed_source = "observer"``;
dense path only). A batch with no real condition at all passes ``env = ()`` and its compiled
loop contains none of this module's code (the entry points :func:`cond_control`,
:func:`cond_wind`, :func:`step_start`, :func:`next_boundary` are then no-ops, chosen by type).

``model[5] = env = (wind (Kw, 2), ft (F, 7 + 2n), lk (2, n+1), ring (M, n, 10),
view (n, n, 10), cint (4,), pv (n, 8))`` for one run:

* ``wind``: the wind table (:mod:`encircle.wind`), read when ``par[WIND]`` is set;
* ``ft``: the fault table (:mod:`encircle.faults`, columns ``FT_*``), written as faults
  strike; ``lk = [send, hear]`` the link masks they imply (0: that UAV stopped sending /
  hearing; the target, index ``n``, always sends);
* ``ring[k % M, j] = [x, y, vx, vy, ax, ay, t_k, k, ax', ay']``: UAV ``j``'s broadcast
  ``k`` (desired ``p''`` in ``ax, ay``, applied in ``ax', ay'``);
  ``view[i, j]`` the message ``i`` holds from ``j`` (``t_k = -inf``: none yet);
  ``cint = [next broadcast k, next read m, M, 0]`` (:mod:`encircle.comm`);
* ``pv[i] = [x, y, vx, vy, cos phi, sin phi, p''_x, p''_y]``: what UAV ``i`` perceives of
  itself, and its desired acceleration (before the actuator limits).

Output feedback (``speed_source = "observer"``): UAV ``i`` perceives its speed as its
observer's estimate ``vh_i`` clipped to ``[v_min, v_max]`` (it knows its bounds; this keeps
``M_i`` of ``eqn:model`` invertible while a poor estimate converges) and its heading as
measured (true heading plus the seeded measurement noise); positions are true. The input is
``u_i = M_i^-1 p''_i`` with the perceived ``M_i``; the speed bound (reading decision 8) is the
airframe's and acts on the true speed, and the applied ``p''_i = M_i u_i`` uses the true
kinematics. Neighbours' velocities are their perceived ones (they broadcast estimates).
"""

import numpy as np
from numba import njit
from numba.extending import overload

from ..comm import delivered
from ..dynamics import saturate_input
from ..graph import edge_weight
from .callbacks import call_one
from .kernels import table_interval
from .speed_bound import speed_bounds
from .layout import (COND, C_HOLD, C_JITTER, C_LATENCY, C_LOSS, C_PERIOD, C_SEED, MAXACC, MAXTURN,
                     MODE, MODE_EXACT, MODE_TARGET, NOISE_PERIOD,
                     PHI, RANGE, ROUNDS, SIGMA, SPEED_SRC, TAB_H, TS, V, VH, VMAX, VMIN,
                     WIND, WIND_PERIOD, X, Y)
from .rhs import (DENSE_WORK, control_law, exact_accelerations, kinematics, rooted_by_rows,
                  sweep_accelerations, target_at, target_floor)

__all__ = ["env_of", "cond_control", "cond_wind", "conditioned_law", "add_wind", "wind_at", "step_start", "next_boundary",
           "FT_T", "FT_UAV", "FT_KIND", "FT_STRUCK", "FT_U0", "FT_U1", "FT_RESLOT",
           "KIND_DROP", "KIND_SILENT", "KIND_STUCK"]

# fault-table columns (encircle.faults builds the table)
FT_T, FT_UAV, FT_KIND, FT_STRUCK, FT_U0, FT_U1, FT_RESLOT = range(7)
KIND_DROP, KIND_SILENT, KIND_STUCK = 0, 1, 2


def _empty(env_type) -> bool:
    return len(env_type.types) == 0


def env_of(env, r):
    """Run ``r``'s ``env`` from the batch's ``(wind (Kw, K, 2), widx (R,), ft (R, F, C),
    lk (R, 2, n+1), ring (R, M, n, 10), view (R, n', n', 10), cint (R, 4), pv (R, n, 8))``,
    or ``()`` (a batch without any real condition: its compiled loop has none of this
    module's code)."""
    raise NotImplementedError  # pragma: no cover - compiled: see overload


@overload(env_of, jit_options={"cache": True})
def _env_of(env, r):
    if _empty(env):
        return lambda env, r: ()

    def impl(env, r):
        wind, widx, ft, lk, ring, view, cint, pv = env
        return (wind[widx[r]], ft[r], lk[r], ring[r], view[r], cint[r], pv[r])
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
            add_wind(t, par, model[5][0], dy)
    return impl


@njit(cache=True, inline="always")
def wind_at(t, wtab, period):
    """The wind ``(w_x, w_y)`` at ``t`` from a :meth:`encircle.wind.Wind.table` (linear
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


@njit(cache=True, error_model="numpy", _nrt=False)
def _perceive(t, y, par, noise, c, pv):
    """``pv`` = each UAV's perceived ``[x, y, vx, vy, cos phi, sin phi]`` (module
    docstring); ``c[:, 2:6]`` holds the true kinematics."""
    n = y.shape[0]
    if par[SPEED_SRC] > 0.0:
        kn = 0
        if noise.shape[0] > 1:
            kn = int(t / par[NOISE_PERIOD])
            if kn > noise.shape[0] - 1:
                kn = noise.shape[0] - 1
        for i in range(n):
            v = y[i, VH]
            if v < par[VMIN]:
                v = par[VMIN]
            elif v > par[VMAX]:
                v = par[VMAX]
            ph = y[i, PHI] + noise[kn, i, 2]
            ci, si = np.cos(ph), np.sin(ph)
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
def conditioned_law(t, y, model, work, law):
    """The control law under real conditions (module docstring): writes ``u``, ``acc`` and
    ``rooted`` of ``work`` as :func:`.rhs.control_law` does. ``c[:, 2:6]`` must hold
    :func:`.rhs.kinematics` of ``y``."""
    par, lp, offsets, ttab, noise, env = model
    ft, lk, view, pv = env[1], env[2], env[4], env[6]
    u, acc, acc_mem, u_hold, rooted, W, G, c, tgt = work[:9]
    n = y.shape[0]
    R, sgm = par[RANGE], par[SIGMA]
    floor = target_floor(par)
    mode = int(par[MODE])
    comm = par[C_PERIOD] > 0.0
    extrapolate = par[C_HOLD] > 0.0
    send, hear = lk[0], lk[1]
    target_at(t, ttab, par[TAB_H], tgt)
    _perceive(t, y, par, noise, c, pv)

    # weights (eqn:adj) of the links i hears and consensus terms over ordered pairs:
    # c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j), j as i knows it (eqn:controllerCJ)
    for i in range(n):
        phx, phy = pv[i, 0] - offsets[i, 0], pv[i, 1] - offsets[i, 1]
        vix, viy = pv[i, 2], pv[i, 3]
        cx, cy = 0.0, 0.0
        W[i, i] = 0.0
        for j in range(n + 1):
            if j == i:
                continue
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
                ok = send[j] * hear[i]
            dx, dy = y[i, X] - px, y[i, Y] - py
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
    else:  # "previous", "rounds", "target" as in the ideal law
        sweep_accelerations(n, W, c, tgt, acc_mem, G, acc, mode, int(par[ROUNDS]))

    # u_i = M_i^-1 p''_i (eqn:model) with the perceived M_i; limits; the speed bound on the
    # true speed; the applied p'' from the true kinematics. The desired p''_i is kept for
    # the messages (pv[:, 6:8])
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
        dv, dphi = saturate_input(y[i, V], dv, dphi, lo, hi, par[MAXACC], par[MAXTURN])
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
    tb = _next_fault(env[1])
    P = par[C_PERIOD]
    if P > 0.0:
        cint = env[5]
        tb = min(tb, cint[0] * P, cint[1] * P + par[C_LATENCY])
    return tb


@njit(cache=True)
def _strike(t, y, model, work, law):
    """Strike the faults due at ``t``: a stuck UAV keeps the inputs it had at ``t`` (the
    held ones under a zero-order hold), a drop under ``reslot`` moves the slots."""
    par, offsets, env = model[0], model[2], model[5]
    ft, lk = env[1], env[2]
    from_law = True
    n = y.shape[0]
    for k in range(ft.shape[0]):
        if ft[k, FT_STRUCK] == 0.0 and t >= ft[k, FT_T] - 1e-12 * max(1.0, ft[k, FT_T]):
            if from_law:
                kinematics(y, work[7])
                conditioned_law(t, y, model, work, law)
                from_law = False
            i = int(ft[k, FT_UAV])
            u = work[3] if par[TS] > 0.0 else work[0]
            ft[k, FT_STRUCK] = 1.0
            ft[k, FT_U0] = u[i, 0]
            ft[k, FT_U1] = u[i, 1]
            kind = int(ft[k, FT_KIND])
            if kind == KIND_DROP or kind == KIND_SILENT:
                lk[0, i] = 0.0
            if kind == KIND_DROP:
                lk[1, i] = 0.0
            if ft[k, FT_RESLOT] > 0.0:
                for j in range(n):
                    offsets[j, 0] = ft[k, FT_RESLOT + 1 + 2 * j]
                    offsets[j, 1] = ft[k, FT_RESLOT + 2 + 2 * j]
    return not from_law


@njit(cache=True)
def _broadcast(t, y, model, work, law, k):
    """Every UAV's broadcast ``k`` (at ``t = k * period``) into the ring: perceived
    position and velocity at ``t``, and its desired acceleration ``p''`` at ``t`` (its law's,
    before the actuator limits, as in the exact mode's system; computed with the inbox it
    held until ``t``)."""
    env = model[5]
    ring, cint, pv = env[3], env[5], env[6]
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
    ring, view, cint = env[3], env[4], env[5]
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
def _step_start(t, y, model, work, law):
    """At a step start: strike the faults due, broadcast and read messages due. Returns
    True if the right-hand side changed."""
    par, env = model[0], model[5]
    changed = _strike(t, y, model, work, law)
    P = par[C_PERIOD]
    if P > 0.0:
        cint = env[5]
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


def step_start(t, y, model, work, law):
    """At a step start: strike the faults due, broadcast and read the messages due; True if
    the right-hand side changed (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(step_start, jit_options={"cache": True}, inline="always")
def _step_start_ov(t, y, model, work, law):
    if _empty(model.types[5]) or len(work) != DENSE_WORK:  # no condition, or the sparse path
        return lambda t, y, model, work, law: False
    return lambda t, y, model, work, law: _step_start(t, y, model, work, law)


def next_boundary(model):
    """The next instant a step must end at: a fault still to strike, a broadcast or an
    inbox read (inf: none; compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(next_boundary, jit_options={"cache": True}, inline="always")
def _next_boundary_ov(model):
    if _empty(model.types[5]):
        return lambda model: np.inf
    return lambda model: _next_boundary(model)
