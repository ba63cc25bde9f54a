"""Compiled integration loops: fixed-step classical RK4 and adaptive Dormand-Prince 5(4)
with its 4th-order dense output. One run per call; the batch wrappers run the runs of a
batch in parallel (``prange``) or serially, with identical arithmetic either way.

Control memory (zero-order hold, previous neighbour accelerations) is updated at step
starts, and steps are cut at control sample instants, so both integrators see the same
piecewise-defined system. After every accepted step the speed is projected onto its
bounds, so speeds never leave ``[v_min, v_max]`` even inside a step.
"""

import numpy as np
from numba import njit, prange

from .layout import (MAX_EVENTS, MODE, MODE_PREVIOUS, NSTAT, OBS, PHI, RANGE, SIGMA, ST_FORCED,
                     ST_LIMITED, ST_REJECTED, ST_RHS, ST_STEPS, TS, V, VH, VMAX, VMIN, X, Y,
                     ZH)
from .rhs import (control_law, derivatives, held_input, hermite_basis, kinematics, lambda2,
                  observer_rhs)

# Dormand-Prince 5(4) tableau (Dormand & Prince 1980; the same as scipy's RK45)
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
# dense output (Shampine 1986), y(t + th h) = y + h sum_k K_k sum_q P[k, q] th^(q+1)
_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])


@njit(cache=True)
def _work(n):
    """Work arrays of one run: inputs, accelerations, control memory (previous
    accelerations, held inputs), connectivity flags, weights, the solve's matrix, consensus
    terms and kinematics cache, the target's state."""
    return (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)),
            np.zeros(n + 1, dtype=np.int64), np.ones(n, dtype=np.int64), np.zeros((n + 1, n + 1)),
            np.zeros((n, n)), np.zeros((n, 6)), np.zeros(6))


@njit(cache=True)
def _f(t, y, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, dy):
    """Right-hand side at ``(t, y)``; leaves the applied inputs in ``u`` and, under
    continuous control, the connectivity flags in ``rooted``."""
    kinematics(y, c)
    if par[TS] > 0.0:
        held_input(y, par, u_hold, u)
    else:
        control_law(t, y, par, offsets, ttab, acc_mem, u, acc, rooted, W, G, c, tgt)
    derivatives(t, y, u, par, noise, c, dy)


@njit(cache=True)
def _refresh_memory(t, y, par, offsets, ttab, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt,
                    next_sample):
    """At a step start: sample the law into the hold and/or the previous-acceleration
    memory when due. Returns the next control sample instant and whether memory changed."""
    Ts = par[TS]
    previous = int(par[MODE]) == MODE_PREVIOUS
    if Ts > 0.0:
        if t >= next_sample - 1e-9 * Ts:
            kinematics(y, c)
            control_law(t, y, par, offsets, ttab, acc_mem, u, acc, rooted, W, G, c, tgt)
            u_hold[:, :] = u
            if previous:
                acc_mem[:, :] = acc
            return next_sample + Ts, True
        return next_sample, False
    if previous:
        kinematics(y, c)
        control_law(t, y, par, offsets, ttab, acc_mem, u, acc, rooted, W, G, c, tgt)
        acc_mem[:, :] = acc
        return next_sample, True
    return next_sample, False


@njit(cache=True)
def _track_events(t, rooted, prev_rooted, events, n_events):
    n = prev_rooted.shape[0]
    for i in range(n):
        if rooted[i] != prev_rooted[i]:
            if n_events < events.shape[0]:
                events[n_events, 0] = t
                events[n_events, 1] = i
                events[n_events, 2] = rooted[i]
            n_events += 1
            prev_rooted[i] = rooted[i]
    return n_events


@njit(cache=True)
def _project(y, par):
    """Keep speeds on ``[v_min, v_max]``; returns True if anything moved."""
    moved = False
    for i in range(y.shape[0]):
        if y[i, V] > par[VMAX]:
            y[i, V] = par[VMAX]
            moved = True
        elif y[i, V] < par[VMIN]:
            y[i, V] = par[VMIN]
            moved = True
    return moved


@njit(cache=True)
def _emit(k, ts, y, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt,
          dy, out_y, out_u, out_lam):
    """Record the sample ``k`` at time ``ts``: the (interpolated) state, speed projected onto
    its bounds as after every step, the inputs applied there and ``lambda_2``."""
    _project(y, par)
    out_y[k] = y
    _f(ts, y, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, dy)
    out_u[k] = u
    out_lam[k] = lambda2(y, tgt, par[RANGE], par[SIGMA])


@njit(cache=True)
def run_rk4(y0, par, offsets, ttab, noise, dt, t_end, t_sample, out_y, out_u, out_lam, events,
            stats):
    """Fixed-step classical RK4 for one run. Samples by cubic Hermite interpolation between
    step ends (4th order, exact at step points). Returns the number of events."""
    n, S = y0.shape
    y = y0.copy()
    k1 = np.empty_like(y)
    k2 = np.empty_like(y)
    k3 = np.empty_like(y)
    k4 = np.empty_like(y)
    yt = np.empty_like(y)
    yp = np.empty_like(y)
    fp = np.empty_like(y)
    ys = np.empty_like(y)
    u, acc, acc_mem, u_hold, rooted, prev_rooted, W, G, c, tgt = _work(n)
    T = t_sample.shape[0]
    n_steps = int(np.ceil(t_end / dt - 1e-9))
    next_sample = 0.0
    n_events = 0
    isamp = 0
    t_prev = 0.0
    for s in range(n_steps + 1):
        t = s * dt
        next_sample, _ = _refresh_memory(t, y, par, offsets, ttab, acc_mem, u_hold, u, acc,
                                         rooted, W, G, c, tgt, next_sample)
        _f(t, y, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, k1)
        stats[ST_RHS] += 1
        if s == 0:
            for i in range(n):
                prev_rooted[i] = rooted[i]
        n_events = _track_events(t, rooted, prev_rooted, events, n_events)
        # samples in (t_prev, t] from the Hermite cubic on [t_prev, t]
        while isamp < T and t_sample[isamp] <= t + 1e-9 * dt:
            ts = t_sample[isamp]
            if s == 0 or abs(ts - t) <= 1e-9 * dt:
                ys[:, :] = y
            else:
                h = t - t_prev
                h00, h10, h01, h11 = hermite_basis((ts - t_prev) / h)
                for i in range(n):
                    for q in range(S):
                        ys[i, q] = (h00 * yp[i, q] + h10 * h * fp[i, q]
                                    + h01 * y[i, q] + h11 * h * k1[i, q])
            _emit(isamp, ts, ys, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted,
                  W, G, c, tgt, yt, out_y, out_u, out_lam)
            isamp += 1
        if s == n_steps:
            break
        h = min(dt, t_end - t)
        for i in range(n):
            for q in range(S):
                yt[i, q] = y[i, q] + 0.5 * h * k1[i, q]
        _f(t + 0.5 * h, yt, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, k2)
        for i in range(n):
            for q in range(S):
                yt[i, q] = y[i, q] + 0.5 * h * k2[i, q]
        _f(t + 0.5 * h, yt, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, k3)
        for i in range(n):
            for q in range(S):
                yt[i, q] = y[i, q] + h * k3[i, q]
        _f(t + h, yt, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, k4)
        stats[ST_RHS] += 3
        yp[:, :] = y
        fp[:, :] = k1
        for i in range(n):
            for q in range(S):
                y[i, q] += h / 6.0 * (k1[i, q] + 2.0 * k2[i, q] + 2.0 * k3[i, q] + k4[i, q])
        _project(y, par)
        t_prev = t
        stats[ST_STEPS] += 1
    return n_events


@njit(cache=True)
def _dense_plant(th, h, y, K, out, dout):
    """Plant states ``x, y, v, phi`` and their time derivatives at ``t + th h`` from the
    Dormand-Prince dense output of the current step."""
    n = y.shape[0]
    for i in range(n):
        for q in range(4):
            s = 0.0
            d = 0.0
            for r in range(7):
                s += K[r, i, q] * th * (_P[r, 0] + th * (_P[r, 1] + th * (_P[r, 2] + th * _P[r, 3])))
                d += K[r, i, q] * (_P[r, 0] + th * (2.0 * _P[r, 1] + th * (3.0 * _P[r, 2] + th * 4.0 * _P[r, 3])))
            out[i, q] = y[i, q] + h * s
            dout[i, q] = d


@njit(cache=True)
def _obs_f(tau, t, h, y, K, obs, par, noise, pl, dpl, dobs):
    _dense_plant((tau - t) / h, h, y, K, pl, dpl)
    for i in range(y.shape[0]):
        dobs[i, 0], dobs[i, 1] = observer_rhs(tau, i, pl[i, X], pl[i, Y], pl[i, PHI], dpl[i, V],
                                              dpl[i, PHI], obs[i, 0], obs[i, 1], par, noise)


@njit(cache=True)
def _observer_advance(a, b, t, h, y, K, obs, par, noise, dt_obs, work):
    """Advance the speed observer ``obs (n, 2)`` from ``a`` to ``b`` inside the plant step
    ``[t, t + h]`` with classical RK4 sub-steps of at most ``dt_obs``. The observer does not
    act on the plant, so it rides on the plant's dense output: its non-Lipschitz powers
    (1/5) never shrink the plant's step."""
    if b <= a:
        return
    m = int(np.ceil((b - a) / dt_obs - 1e-9))
    if m < 1:
        m = 1
    hs = (b - a) / m
    n = obs.shape[0]
    pl, dpl = work[0], work[1]
    k1, k2, k3, k4, ot = work[2, :, :2], work[3, :, :2], work[4, :, :2], work[5, :, :2], work[6, :, :2]
    for s in range(m):
        tau = a + s * hs
        _obs_f(tau, t, h, y, K, obs, par, noise, pl, dpl, k1)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + 0.5 * hs * k1[i, q]
        _obs_f(tau + 0.5 * hs, t, h, y, K, ot, par, noise, pl, dpl, k2)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + 0.5 * hs * k2[i, q]
        _obs_f(tau + 0.5 * hs, t, h, y, K, ot, par, noise, pl, dpl, k3)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + hs * k3[i, q]
        _obs_f(tau + hs, t, h, y, K, ot, par, noise, pl, dpl, k4)
        for i in range(n):
            for q in range(2):
                obs[i, q] += hs / 6.0 * (k1[i, q] + 2.0 * k2[i, q] + 2.0 * k3[i, q] + k4[i, q])


@njit(cache=True)
def _err_norm(y, ynew, err, n_err_cols, rtol, atol):
    n = y.shape[0]
    acc = 0.0
    for i in range(n):
        for q in range(n_err_cols):
            sc = atol[q] + rtol * max(abs(y[i, q]), abs(ynew[i, q]))
            e = err[i, q] / sc
            acc += e * e
    return np.sqrt(acc / (n * n_err_cols))


@njit(cache=True)
def run_dopri(y0, par_full, offsets, ttab, noise, rtol, atol, h0, h_min, h_max, max_steps,
              dt_obs, t_end, t_sample, out_y, out_u, out_lam, events, stats):
    """Adaptive Dormand-Prince 5(4) for one run, with dense output for the samples.

    The right-hand side is not Lipschitz at zero error for ``tau < 0`` (NOTES.md, numerical
    traps), where error control alone can shrink the step without end. Work is bounded:
    a step at ``h_min`` is accepted even if its error test fails (counted in
    ``stats[ST_FORCED]``), and after ``max_steps`` steps the rest of the horizon is covered
    in ``max_steps / 100`` equal steps without error control (``stats[ST_LIMITED]``).

    The speed observer, if any, is integrated alongside by :func:`_observer_advance` with
    RK4 sub-steps of at most ``dt_obs``, outside the error control.
    """
    n, S = y0.shape
    has_obs = par_full[OBS] > 0.0
    par = par_full.copy()
    par[OBS] = 0.0  # the plant's stages skip the observer
    n_err = ZH
    y = y0.copy()
    obs = np.empty((n, 2))
    obs[:, 0] = y0[:, ZH]
    obs[:, 1] = y0[:, VH]
    owork = np.zeros((7, n, 4))
    K = np.empty((7, n, S))
    yt = y0.copy()  # observer columns stay defined: stages only touch the plant
    ynew = y0.copy()
    err = np.empty_like(y)
    ys = np.empty_like(y)
    u, acc, acc_mem, u_hold, rooted, prev_rooted, W, G, c, tgt = _work(n)
    T = t_sample.shape[0]
    Ts = par[TS]
    t = 0.0
    h = h0
    next_sample = 0.0
    n_events = 0
    isamp = 0
    first = True
    moved = False
    steps = 0
    h_lim = h0
    rooted6 = np.zeros(n + 1, dtype=np.int64)
    while True:
        next_sample, refreshed = _refresh_memory(t, y, par, offsets, ttab, acc_mem, u_hold, u,
                                                 acc, rooted, W, G, c, tgt, next_sample)
        if first or refreshed or moved:
            _f(t, y, par, offsets, ttab, noise, acc_mem, u_hold, u, acc, rooted, W, G, c, tgt, K[0])
            stats[ST_RHS] += 1
        else:  # first same as last: K[6] of the accepted step is f(t, y)
            K[0] = K[6]
            for i in range(n + 1):
                rooted[i] = rooted6[i]
        if first:
            for i in range(n):
                prev_rooted[i] = rooted[i]
        n_events = _track_events(t, rooted, prev_rooted, events, n_events)
        if first:
            while isamp < T and t_sample[isamp] <= 1e-12:
                _emit(isamp, t_sample[isamp], y, par, offsets, ttab, noise, acc_mem, u_hold, u,
                      acc, rooted, W, G, c, tgt, yt, out_y, out_u, out_lam)
                isamp += 1
            first = False
        if t >= t_end * (1.0 - 1e-14):
            break
        # one accepted step from t, cut at the horizon and the next control sample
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
            for st in range(1, 7):
                for i in range(n):
                    for q in range(ZH):  # the plant's states; the observer rides apart
                        acc_s = 0.0
                        if st < 6:
                            for r in range(st):
                                acc_s += _A[st, r] * K[r, i, q]
                        else:  # the 5th-order solution (FSAL stage)
                            for r in range(6):
                                acc_s += _B[r] * K[r, i, q]
                        yt[i, q] = y[i, q] + h * acc_s
                if st < 6:
                    _f(t + _C[st] * h, yt, par, offsets, ttab, noise, acc_mem, u_hold, u, acc,
                       rooted, W, G, c, tgt, K[st])
                else:
                    ynew[:, :] = yt
                    _f(t + h, ynew, par, offsets, ttab, noise, acc_mem, u_hold, u, acc,
                       rooted, W, G, c, tgt, K[6])
                    for i in range(n + 1):
                        rooted6[i] = rooted[i]
            stats[ST_RHS] += 6
            for i in range(n):
                for q in range(ZH):
                    e = 0.0
                    for r in range(7):
                        e += _E[r] * K[r, i, q]
                    err[i, q] = h * e
            en = _err_norm(y, ynew, err, n_err, rtol, atol)
            if en <= 1.0 or h <= h_min or limited:
                if en > 1.0 and not limited:
                    stats[ST_FORCED] += 1
                fac = 5.0 if en == 0.0 else min(5.0, max(0.2, 0.9 * en ** -0.2))
                break
            stats[ST_REJECTED] += 1
            h = max(h_min, h * max(0.2, 0.9 * en ** -0.2))
        # dense output for the samples in (t, t + h]; the observer rides along
        t_new = t_end if last else t + h
        t_obs = t
        while isamp < T and t_sample[isamp] <= t_new + 1e-12 * max(1.0, t_end):
            if has_obs:
                _observer_advance(t_obs, min(t_sample[isamp], t_new), t, h, y, K, obs, par_full,
                                  noise, dt_obs, owork)
                t_obs = min(t_sample[isamp], t_new)
            th = (t_sample[isamp] - t) / h
            if th >= 1.0:
                ys[:, :] = ynew
            else:
                for i in range(n):
                    for q in range(S):
                        s = 0.0
                        for r in range(7):
                            pk = th * (_P[r, 0] + th * (_P[r, 1] + th * (_P[r, 2] + th * _P[r, 3])))
                            s += K[r, i, q] * pk
                        ys[i, q] = y[i, q] + h * s
            if has_obs:
                for i in range(n):
                    ys[i, ZH] = obs[i, 0]
                    ys[i, VH] = obs[i, 1]
            _emit(isamp, t_sample[isamp], ys, par, offsets, ttab, noise, acc_mem, u_hold, u,
                  acc, rooted, W, G, c, tgt, yt, out_y, out_u, out_lam)
            isamp += 1
        if has_obs:
            _observer_advance(t_obs, t_new, t, h, y, K, obs, par_full, noise, dt_obs, owork)
            for i in range(n):
                ynew[i, ZH] = obs[i, 0]
                ynew[i, VH] = obs[i, 1]
        y[:, :] = ynew
        moved = _project(y, par)
        t = t_new
        steps += 1
        stats[ST_STEPS] += 1
        h = max(h_min, h * fac) if not last else h
    return n_events


@njit(cache=True, parallel=True)
def batch_rk4_parallel(y0, par, offsets, ttab, tidx, noise, nidx, dt, t_end, t_sample, out_y,
                       out_u, out_lam, events, n_events, stats):
    for r in prange(y0.shape[0]):
        n_events[r] = run_rk4(y0[r], par[r], offsets[r], ttab[tidx[r]], noise[nidx[r]], dt, t_end,
                              t_sample, out_y[r], out_u[r], out_lam[r], events[r], stats[r])


@njit(cache=True)
def batch_rk4_serial(y0, par, offsets, ttab, tidx, noise, nidx, dt, t_end, t_sample, out_y,
                     out_u, out_lam, events, n_events, stats):
    for r in range(y0.shape[0]):
        n_events[r] = run_rk4(y0[r], par[r], offsets[r], ttab[tidx[r]], noise[nidx[r]], dt, t_end,
                              t_sample, out_y[r], out_u[r], out_lam[r], events[r], stats[r])


@njit(cache=True, parallel=True)
def batch_dopri_parallel(y0, par, offsets, ttab, tidx, noise, nidx, rtol, atol, h0, h_min, h_max,
                         max_steps, dt_obs, t_end, t_sample, out_y, out_u, out_lam, events, n_events, stats):
    for r in prange(y0.shape[0]):
        n_events[r] = run_dopri(y0[r], par[r], offsets[r], ttab[tidx[r]], noise[nidx[r]], rtol, atol, h0,
                                h_min, h_max, max_steps, dt_obs, t_end, t_sample, out_y[r], out_u[r], out_lam[r],
                                events[r], stats[r])


@njit(cache=True)
def batch_dopri_serial(y0, par, offsets, ttab, tidx, noise, nidx, rtol, atol, h0, h_min, h_max,
                       max_steps, dt_obs, t_end, t_sample, out_y, out_u, out_lam, events, n_events, stats):
    for r in range(y0.shape[0]):
        n_events[r] = run_dopri(y0[r], par[r], offsets[r], ttab[tidx[r]], noise[nidx[r]], rtol, atol, h0,
                                h_min, h_max, max_steps, dt_obs, t_end, t_sample, out_y[r], out_u[r], out_lam[r],
                                events[r], stats[r])


__all__ = ["run_rk4", "run_dopri", "batch_rk4_parallel", "batch_rk4_serial",
           "batch_dopri_parallel", "batch_dopri_serial", "NSTAT", "MAX_EVENTS", "X"]
