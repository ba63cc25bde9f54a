"""The adaptive method for one run (``method="adaptive"``): an explicit Runge-Kutta 5(4)
pair with dense output, Tsitouras's or Dormand-Prince's (``integrator.pair``), its tableau
an argument (:data:`.kernels.PAIRS`), so one machine code serves both.

The right-hand side is not Lipschitz at zero error for ``tau < 0`` (the numerical traps of
the paper's reading notes), where error control alone can shrink the step without end. Work
is bounded: a step at ``h_min`` is accepted even if its error test fails (counted in
``stats[ST_FORCED]``), and after ``max_steps`` steps the rest of the horizon is covered in
``max_steps / 100`` equal steps without error control (``stats[ST_LIMITED]``).

Step-size control: the standard ``0.9 h err^(-1/5)`` within ``[h/5, 5 h]``, and no growth
right after a rejection (as Hairer and Wanner's DOPRI5: 2 % fewer evaluations on the
paper's runs, 7 % fewer on random starts; their PI controller did worse on both, and again
after the speed-bound events below: 8 % more evaluations on the paper's runs, 5 % more on
random starts).

A UAV's arrival on a speed bound, where ``v'`` jumps, is an event (:mod:`.speed_bound`):
free UAVs keep a smooth law through the step, the arrival is found on the dense output and
the step ends there. On 100 random starts of the Monte Carlo sweep this took the rejected
steps from 64 to 21 per run and the evaluations from 2827 to 2345; on the ten paper runs,
the evaluations from 296k to 284k, with the same accuracy (Dormand-Prince's pair).

Tsitouras's pair, the default since, took the Monte Carlo runs from 2340 to 1807
evaluations (200 runs; 266 steps and 34 rejections per run against 368 and 21) and the
paper's ten runs from 284k to 209k, their worst position error against a tight reference
from 5.7e-5 to 7.3e-5 m (the benchmarks' budget: 1e-4 m).

After a finite-time law's convergence the chatter of ``sig(x)^a``, ``a < 1``, sets the
step through the speed and heading error estimates, though the position error there is the
formation error the integrator leaves (the true one is 0). With ``integrator.sliding_band =
b > 0`` (default 0: off) a UAV within the band over a step (:func:`sliding_room`; the
observer in the loop alike, :func:`observer_room`) has those errors counted by the position
error they make within the step, against its room in the band; its tail error is then
about ``b`` (docs/performance.md, "After finite-time convergence").

The speed observer, if any, rides apart (:mod:`.observer_ride`), unless the controller uses
its estimates (``speed_source = "observer"``): then it is integrated with the plant, its
columns in the error norm (``zh`` with the position's ``atol``, ``vh`` with the speed's).
Steps end at faults, broadcasts and inbox reads (:mod:`.conditions`).
"""

import numpy as np
from numba import njit

from encircle.numerics.kernels import copy_into, dense_weights
from encircle.engine.layout import (
    COND,
    NPLANT,
    PHI,
    OBS,
    OFRAME,
    ORBIT,
    SPEED_SRC,
    ST_BOUND,
    ST_FORCED,
    ST_LIMITED,
    ST_REJECTED,
    ST_RHS,
    ST_STEPS,
    ST_TAIL,
    TAB_H,
    TS,
    V,
    VH,
    X,
    Y,
    ZH,
)
from encircle.engine.conditions import forget_dropped, next_boundary
from encircle.engine.rhs import target_at
from encircle.engine.moving_slots import slot_at, slot_turn, slot_velocity_x, slot_velocity_y
from encircle.engine.observer_frame import recentre
from encircle.engine.observer_ride import observer_advance, observer_work
from encircle.engine.output import emit
from encircle.engine.speed_bound import (
    bounded_copy,
    freeze_bounds,
    quarter_weights,
    restore_bounds,
)
from encircle.engine.swarm import (
    bound_arrival,
    closed_loop,
    closed_loop_inline,
    finish,
    lambda_space,
    make_work,
    overflowed,
    step_start,
)
from encircle.engine.observer_tail import enter_tail, observer_output, tail_applies
from encircle.engine.formation_tail import (
    formation_tail,
    formation_tail_applies,
    on_formation_tail,
    shift_riding_observer,
)
from encircle.engine.stepping import project, refresh_memory, track_events

__all__ = ["run_dopri", "sliding_room", "observer_room"]


@njit(cache=True, error_model="numpy", _nrt=False)
def _stages(t, h, y, K, yt, ynew, model, work, law, ncols, pair):
    """Stages 2-7 of a step of size ``h`` from ``(t, y)`` (``K[0] = f(t, y)`` given) of the
    ``pair`` ``(A, B, C, E, P)`` (:data:`.kernels.PAIRS`), on the first ``ncols`` columns
    (the plant's, or all with the observer in the loop); ``ynew`` gets the 5th-order
    solution and ``K[6] = f(t + h, ynew)`` (first same as last)."""
    A, B, C = pair[0], pair[1], pair[2]
    n = y.shape[0]
    for st in range(1, 7):
        for i in range(n):
            for q in range(ncols):
                acc_s = 0.0
                if st < 6:
                    for r in range(st):
                        acc_s += A[st, r] * K[r, i, q]
                else:
                    for r in range(6):
                        acc_s += B[r] * K[r, i, q]
                yt[i, q] = y[i, q] + h * acc_s
        if st == 6:
            copy_into(ynew, yt)
        # one call site, inlined (swarm.closed_loop_inline)
        closed_loop_inline(t + (C[st] * h if st < 6 else h), ynew if st == 6 else yt,
                           model, work, law, K[st])


@njit(cache=True, error_model="numpy", inline="always")
def _band_excess(y, i, off, tg, h, om, t):
    """``|e_i| + h |e_i'|`` of UAV ``i`` at state ``y`` with the target's state ``tg``
    (:func:`.rhs.target_at`): its formation error ``e_i = p_i - o_i - p_t`` and how far its
    velocity error could carry it within a step ``h``; the slots ``o_i = P_i(t)`` rotating
    at ``om`` (:mod:`.moving_slots`; 0: fixed)."""
    ox, oy, wx, wy = off[i, 0], off[i, 1], 0.0, 0.0
    if om != 0.0:
        cs, sn = slot_turn(t, om)
        ox, oy = slot_at(off, i, cs, sn)
        wx, wy = slot_velocity_x(om, ox, oy), slot_velocity_y(om, ox, oy)
    ex = y[i, X] - ox - tg[0]
    ey = y[i, Y] - oy - tg[1]
    dx = y[i, V] * np.cos(y[i, PHI]) - tg[2] - wx
    dy = y[i, V] * np.sin(y[i, PHI]) - tg[3] - wy
    return np.sqrt(ex * ex + ey * ey) + h * np.sqrt(dx * dx + dy * dy)


@njit(cache=True, error_model="numpy", _nrt=False)
def sliding_room(t, h, y, ynew, model, band, tg, room):
    """``room[i] = band - max(x_i(t), x_i(t + h))`` with ``x_i = |e_i| + h |e_i'|``
    (:func:`_band_excess`) for each UAV in the sliding band over the step ``[t, t + h]``,
    0 for the others (``x_i >= band`` at either end) and for all if ``band == 0`` (the
    option off): the position error the step may still make without taking it out of the
    band. Returns the least room relative to the band of the UAVs that have any (1.0 if
    none)."""
    n = y.shape[0]
    for i in range(n):
        room[i] = 0.0
    if band <= 0.0:
        return 1.0
    par, off, ttab = model[0], model[2], model[3]
    target_at(t, ttab, par[TAB_H], tg)
    for i in range(n):
        room[i] = band - _band_excess(y, i, off, tg, h, par[ORBIT], t)
    target_at(t + h, ttab, par[TAB_H], tg)
    least = 1.0
    for i in range(n):
        if room[i] > 0.0:
            room[i] = min(room[i], band - _band_excess(ynew, i, off, tg, h, par[ORBIT], t + h))
        if room[i] > 0.0:
            least = min(least, room[i] / band)
        else:
            room[i] = 0.0
    return least


@njit(cache=True, error_model="numpy", inline="always")
def _observer_excess(y, i, h, c):
    """``|z_i - zh_i| + h |v_i - vh_i|`` of UAV ``i``'s speed observer in the state ``y``
    (``z = x cos phi + y sin phi``, reading decision 5; the true, noise-free ``z``; ``x, y``
    relative to the observer's origin ``c[i, 6:8]``, :mod:`.observer_frame`)."""
    return abs(observer_output(y, i, c) - y[i, ZH]) + h * abs(y[i, V] - y[i, VH])


@njit(cache=True, error_model="numpy", _nrt=False)
def observer_room(h, y, ynew, band, room, c):
    """``room[i] = band - max(x_i(t), x_i(t + h))`` with ``x_i`` the observer's
    :func:`_observer_excess`, for the observer in the loop, 0 where ``x_i >= band`` at either
    end (as :func:`sliding_room` for the formation error); ``c``: the kinematics cache,
    whose ``c[:, 6:8]`` holds the observer's origin. Returns the least relative room (1.0
    if none)."""
    least = 1.0
    for i in range(y.shape[0]):
        r = band - max(_observer_excess(y, i, h, c), _observer_excess(ynew, i, h, c))
        room[i] = r if (r > 0.0 and band > 0.0) else 0.0
        if room[i] > 0.0:
            least = min(least, room[i] / band)
    return least


@njit(cache=True, error_model="numpy", _nrt=False)
def _error_norm(h, y, ynew, K, rtol, atol, ncols, E, room, oroom):
    """RMS of the embedded error estimate over the first ``ncols`` states, scaled by
    ``atol[q] + rtol max(|y|, |ynew|)`` (observer columns: the position and speed atol).
    A UAV with room in the sliding band (``room[i] > 0``, :func:`sliding_room`) has its
    speed and heading errors counted by the position error they make within the step:
    ``h |dv|`` and ``h v |dphi|`` against its room (the scale ``max(sc, room / h)``, resp.
    ``room / (h v)``); so has an observer in the loop with room in its band (``oroom[i] >
    0``, :func:`observer_room`) its ``zh`` error against the room, its ``vh`` error by
    ``h |dvh|``."""
    n = y.shape[0]
    acc = 0.0
    for i in range(n):
        for q in range(ncols):
            e = 0.0
            for r in range(7):
                e += E[r] * K[r, i, q]
            aq = atol[q] if q < NPLANT else (atol[0] if q == ZH else atol[2])
            sc = aq + rtol * max(abs(y[i, q]), abs(ynew[i, q]))
            if room[i] > 0.0:
                if q == V:
                    sc = max(sc, room[i] / h)
                elif q == PHI:
                    sc = max(sc, room[i] / (h * max(abs(y[i, V]), abs(ynew[i, V]))))
            if q >= NPLANT and oroom[i] > 0.0:  # the observer in the loop, in its band
                sc = max(sc, oroom[i] if q == ZH else oroom[i] / h)
            e = h * e / sc
            acc += e * e
    return np.sqrt(acc / (n * ncols))


@njit(cache=True, error_model="numpy", _nrt=False)
def _dense_state(P, th, h, y, K, w, dw, ncols, out):
    """The state at ``t + th h`` from the step's dense output: the first ``ncols`` columns
    (those the stages integrate); the rest, whose stage derivatives are zero, are ``y``'s."""
    dense_weights(P, th, w, dw)
    for i in range(y.shape[0]):
        for q in range(ncols):
            s = 0.0
            for r in range(7):
                s += K[r, i, q] * w[r]
            out[i, q] = y[i, q] + h * s
        for q in range(ncols, y.shape[1]):
            out[i, q] = y[i, q]


@njit(cache=True, error_model="numpy")
def run_dopri(y0, model, law, kind, opts, t_end, t_sample, out):
    """Integrate one run; ``opts = (rtol, atol (4,), h0, h_min, h_max, max_steps, dt_obs,
    pair, sliding_band, exact_tail)``, ``pair`` the tableau (:data:`.kernels.PAIRS`),
    ``exact_tail`` 1.0 or 0.0 (:mod:`.formation_tail`, :mod:`.observer_tail`). Returns the
    number of connectivity events."""
    rtol, atol, h0, h_min, h_max, max_steps, dt_obs, pair, band, exact = opts
    P = pair[4]
    n, S = y0.shape
    events, stats = out[3], out[4]
    par_full = model[0]
    coupled = par_full[OBS] > 0.0 and par_full[SPEED_SRC] > 0.0
    has_obs = par_full[OBS] > 0.0 and not coupled  # the observer rides apart
    ncols = S if coupled else NPLANT
    cond = par_full[COND] > 0.0
    exact_tail = exact > 0.0  # integrator.exact_tail
    tail = exact_tail and coupled and tail_applies(par_full, model[4])  # the observer's
    # exact tail; the formation's (the ideal law)
    ftail = exact_tail and formation_tail_applies(par_full)
    par = bounded_copy(par_full, n)  # per-UAV speed bounds: see .speed_bound
    if has_obs:
        par[OBS] = 0.0  # the plant's stages skip the observer
    pmodel = (par, model[1], model[2], model[3], model[4], model[5])
    y = y0.copy()
    obs = np.empty((n, 2))
    for i in range(n):
        obs[i, 0] = y0[i, ZH]
        obs[i, 1] = y0[i, VH]
    owork = observer_work(n)
    K = np.zeros((7, n, S))  # the observer columns stay 0 unless it is in the loop
    yt = y0.copy()  # observer columns stay defined: stages only touch the plant
    ynew = y0.copy()
    ys = np.empty_like(y)
    wts = np.empty(7)
    dwts = np.empty(7)
    wq = np.empty((3, 7))
    quarter_weights(P, wq, dwts)
    L = lambda_space(n, kind)
    work = make_work(n, kind)
    rooted = work[4]
    prev_rooted = np.ones(n, dtype=np.int64)
    rooted6 = np.zeros(n + 1, dtype=np.int64)
    room = np.zeros(n)
    oroom = np.zeros(n)
    tg = np.empty(6)
    T = t_sample.shape[0]
    Ts = par[TS]
    t = 0.0
    h = h0
    next_sample = 0.0
    # counters as int64 from the start: a literal 0 would compile emit() and
    # track_events() a second time for it (numba types a literal argument apart)
    n_events = np.int64(0)
    isamp = np.int64(0)
    first = True
    moved = False
    steps = 0
    h_lim = h0
    fac = 1.0
    while True:
        freeze_bounds(y, par)
        struck = cond and step_start(t, y, pmodel, work, law)
        next_sample, refreshed = refresh_memory(t, y, pmodel, work, law, next_sample)
        if first or refreshed or moved or struck:
            closed_loop(t, y, pmodel, work, law, K[0])
            stats[ST_RHS] += 1
        else:  # first same as last: K[6] of the accepted step is f(t, y)
            copy_into(K[0], K[6])
            for i in range(n + 1):
                rooted[i] = rooted6[i]
        if coupled and par[OFRAME] > 0.0:  # the observer's local frame (.observer_frame)
            recentre(t, y, K[0], par, model[4], work[7])
        if first:
            for i in range(n):
                prev_rooted[i] = rooted[i]
        if cond:  # a dropped UAV left the graph: no event of it
            forget_dropped(pmodel, rooted, prev_rooted)
        n_events = track_events(t, rooted, prev_rooted, events, n_events)
        if first:
            while isamp < T and t_sample[isamp] <= 1e-12:
                emit(isamp, t_sample[isamp], y, pmodel, work, law, yt, L, out)
                isamp += 1
            first = False
        if t >= t_end * (1.0 - 1e-14):
            break
        # one accepted step from t, cut at the horizon and the next control sample
        rejected = False
        while True:
            limited = steps >= max_steps
            if limited:
                if stats[ST_LIMITED] == 0:
                    stats[ST_LIMITED] = 1
                    h_lim = (t_end - t) / max(1.0, 0.01 * max_steps)
                h = max(h, h_lim)
            h = min(h, h_max)
            last = False
            if t + h >= t_end - 1e-12 * max(1.0, t_end):
                h = t_end - t
                last = True
            if Ts > 0.0 and t + h > next_sample - 1e-9 * Ts and next_sample < t_end:
                h = next_sample - t
                last = False
            if cond:  # faults, broadcasts and reads at step boundaries
                tb = next_boundary(pmodel)
                if t + h > tb and tb < t_end and tb > t:
                    h = tb - t
                    last = False
            _stages(t, h, y, K, yt, ynew, pmodel, work, law, ncols, pair)  # ncols: with
            for i in range(n + 1):                                   # the observer in the
                rooted6[i] = rooted[i]                               # loop, every column
            stats[ST_RHS] += 6
            least = sliding_room(t, h, y, ynew, pmodel, band, tg, room)
            if coupled:
                least = min(least, observer_room(h, y, ynew, band, oroom, work[7]))
            en = _error_norm(h, y, ynew, K, rtol, atol, ncols, pair[3], room, oroom)
            if en <= 1.0 or h <= h_min or limited:
                if en > 1.0 and not limited:
                    stats[ST_FORCED] += 1
                fac = 5.0 if en == 0.0 else min(5.0, max(0.2, 0.9 * en ** -0.2))
                if rejected or least < 0.5:  # no growth right after a rejection (as
                    fac = min(fac, 1.0)  # Hairer's DOPRI5), nor with half a band's room
                break
            rejected = True
            stats[ST_REJECTED] += 1
            h = max(h_min, h * max(0.2, 0.9 * en ** -0.2))
        # a free UAV reaching a speed bound ends the step there (.speed_bound)
        th_ev, who = bound_arrival(P, h, y, ynew, K, par, wts, dwts, wq, work)
        if who >= 0:
            stats[ST_BOUND] += 1
            if th_ev < 1.0:
                _dense_state(P, th_ev, h, y, K, wts, dwts, ncols, ynew)
                last = False
        restore_bounds(par)  # samples take the inputs the true bounds let through
        # dense output for the samples in (t, t_new]; the observer rides along
        t_new = t_end if last else t + min(th_ev, 1.0) * h
        t_obs = t
        while isamp < T and t_sample[isamp] <= t_new + 1e-12 * max(1.0, t_end):
            if has_obs:
                observer_advance(P, t_obs, min(t_sample[isamp], t_new), t, h, y, K, obs, par_full,
                                 model[4], dt_obs, owork)
                t_obs = min(t_sample[isamp], t_new)
            th = (t_sample[isamp] - t) / h
            if th >= 1.0:
                copy_into(ys, ynew)
            else:
                _dense_state(P, th, h, y, K, wts, dwts, ncols, ys)
            if has_obs:
                for i in range(n):
                    ys[i, ZH] = obs[i, 0]
                    ys[i, VH] = obs[i, 1]
            emit(isamp, t_sample[isamp], ys, pmodel, work, law, yt, L, out)
            isamp += 1
        if has_obs:
            observer_advance(P, t_obs, t_new, t, h, y, K, obs, par_full, model[4], dt_obs, owork)
            for i in range(n):
                ynew[i, ZH] = obs[i, 0]
                ynew[i, VH] = obs[i, 1]
        copy_into(y, ynew)
        moved = project(y, par)
        if tail and enter_tail(y, par, work[7], atol[0], rtol):  # (.observer_tail)
            moved = True
        if ftail:  # (.formation_tail)
            target_at(t_new, model[3], par[TAB_H], tg)
            if has_obs:
                copy_into(ys, y)
            if formation_tail(y, par, model[2], tg, work[7], work[4], atol, rtol):
                moved = True
                if has_obs:  # the observer riding along moves with the state
                    shift_riding_observer(ys, y, obs, owork[8])
            if on_formation_tail(work[7]):
                stats[ST_TAIL] += 1
        t = t_new
        steps += 1
        stats[ST_STEPS] += 1
        h = max(h_min, h * fac) if not last else h
        if overflowed(work):
            break  # truncated neighbour lists: rerun with room (.swarm.overflowed)
    finish(work, stats)
    return n_events
