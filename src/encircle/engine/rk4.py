"""Fixed-step classical RK4 for one run (``method="rk4"``)."""

import numpy as np
from numba import njit

from encircle.numerics.kernels import copy_into, hermite_basis, rk4_combine
from encircle.engine.output import emit
from encircle.engine.swarm import (closed_loop, finish, lambda_space, make_work, overflowed,
                                   step_start)
from encircle.engine.stepping import project, refresh_memory, track_events
from encircle.engine.layout import COND, OBS, OFRAME, ST_RHS, ST_STEPS
from encircle.engine.conditions import forget_dropped
from encircle.engine.observer_frame import recentre

__all__ = ["run_rk4", "step_instants"]


def step_instants(times, dt, t_end):
    """The instants at which :func:`run_rk4` applies events due at ``times`` (faults,
    :func:`.conditions.struck_due`): the first step start ``min(s dt, t_end)`` at or after
    each time, within the strike test's ``1e-12 max(1, t)``. Plain Python, the same
    floating-point arithmetic as the loop's ``s * dt``."""
    out = []
    for t in times:
        tol = 1e-12 * max(1.0, t)
        s = max(0, int(np.floor((t - tol) / dt)) - 1)
        while s * dt < t - tol and s * dt < t_end:
            s += 1
        out.append(min(s * dt, t_end))
    return out


@njit(cache=True, error_model="numpy", _nrt=False)
def _axpy(y, a, k, out):
    for i in range(y.shape[0]):
        for q in range(y.shape[1]):
            out[i, q] = y[i, q] + a * k[i, q]


@njit(cache=True, error_model="numpy")
def run_rk4(y0, model, law, kind, dt, t_end, t_sample, out):
    """Integrate one run with steps ``dt`` (the last one cut at ``t_end``). Samples come
    from the cubic Hermite interpolant between step ends (4th order, exact at step points).
    Returns the number of connectivity events."""
    n, S = y0.shape
    events, stats = out[3], out[4]
    y = y0.copy()
    k1 = np.empty_like(y)
    k2 = np.empty_like(y)
    k3 = np.empty_like(y)
    k4 = np.empty_like(y)
    yt = np.empty_like(y)
    yp = np.empty_like(y)
    fp = np.empty_like(y)
    ys = np.empty_like(y)
    L = lambda_space(n, kind)
    work = make_work(n, kind)
    rooted = work[4]
    prev_rooted = np.ones(n, dtype=np.int64)
    T = t_sample.shape[0]
    n_steps = int(np.ceil(t_end / dt - 1e-9))
    next_sample = 0.0
    n_events = np.int64(0)  # int64, not a literal 0: see .dopri
    isamp = np.int64(0)
    t_prev = 0.0
    for s in range(n_steps + 1):
        t = min(s * dt, t_end)
        if model[0][COND] > 0.0:  # faults, broadcasts and reads (engine.conditions)
            step_start(t, y, model, work, law)
        next_sample, _ = refresh_memory(t, y, model, work, law, next_sample)
        closed_loop(t, y, model, work, law, k1)
        stats[ST_RHS] += 1
        if s == 0:
            for i in range(n):
                prev_rooted[i] = rooted[i]
        if model[0][COND] > 0.0:  # a dropped UAV left the graph: no event of it
            forget_dropped(model, rooted, prev_rooted)
        n_events = track_events(t, rooted, prev_rooted, events, n_events)
        # samples in (t_prev, t] from the Hermite cubic on [t_prev, t]
        while isamp < T and t_sample[isamp] <= t + 1e-9 * dt:
            ts = t_sample[isamp]
            if s == 0 or abs(ts - t) <= 1e-9 * dt:
                copy_into(ys, y)
            else:
                h = t - t_prev
                h00, h10, h01, h11 = hermite_basis((ts - t_prev) / h)
                for i in range(n):
                    for q in range(S):
                        ys[i, q] = (h00 * yp[i, q] + h10 * h * fp[i, q]
                                    + h01 * y[i, q] + h11 * h * k1[i, q])
            emit(isamp, ts, ys, model, work, law, yt, L, out)
            isamp += 1
        if s == n_steps:
            break
        if model[0][OBS] > 0.0 and model[0][OFRAME] > 0.0:  # the observer's local frame:
            recentre(t, y, k1, model[0], model[4], work[7])  # each UAV's origin moves to it
        h = min(dt, t_end - t)
        _axpy(y, 0.5 * h, k1, yt)
        closed_loop(t + 0.5 * h, yt, model, work, law, k2)
        _axpy(y, 0.5 * h, k2, yt)
        closed_loop(t + 0.5 * h, yt, model, work, law, k3)
        _axpy(y, h, k3, yt)
        closed_loop(t + h, yt, model, work, law, k4)
        stats[ST_RHS] += 3
        copy_into(yp, y)
        copy_into(fp, k1)
        rk4_combine(yp, h, k1, k2, k3, k4, S, y)
        project(y, model[0])
        t_prev = t
        stats[ST_STEPS] += 1
        if overflowed(work):
            break  # truncated neighbour lists: rerun with room (.swarm.overflowed)
    finish(work, stats)
    return n_events
