"""What happens between steps, the same for every integrator: control memory (zero-order
hold, previous neighbour accelerations) refreshed at step starts, connectivity events, and the
speed bound projected after every accepted step."""

from numba import njit

from encircle.numerics.kernels import copy_into
from encircle.engine.layout import (
    MODE,
    MODE_CHEBYSHEV,
    MODE_PREVIOUS,
    MODE_ROUNDS,
    OBS,
    SPEED_SRC,
    TS,
    V,
    VH,
)
from encircle.engine.fleet import v_max_of, v_min_of
from encircle.engine.rhs import kinematics, roll_limit_hold
from encircle.engine.swarm import control

__all__ = ["refresh_memory", "track_events", "project"]


@njit(cache=True, error_model="numpy", _nrt=False)
def refresh_memory(t, y, model, work, law, next_sample):
    """At a step start: sample the law into the hold and/or the previous-acceleration
    memory when due. Returns the next control sample instant and whether memory changed."""
    par = model[0]
    u, acc, acc_mem, u_hold, c = work[0], work[1], work[2], work[3], work[7]
    Ts = par[TS]
    previous = (int(par[MODE]) == MODE_PREVIOUS or int(par[MODE]) == MODE_ROUNDS
                or int(par[MODE]) == MODE_CHEBYSHEV)
    if Ts > 0.0:
        if t >= next_sample - 1e-9 * Ts:
            kinematics(y, c)
            control(t, y, model, work, law)
            roll_limit_hold(y, par, u, acc, u_hold)  # uav.max_roll_rate (inf: nothing)
            copy_into(u_hold, u)
            if previous:
                copy_into(acc_mem, acc)
            return next_sample + Ts, True
        return next_sample, False
    if previous:
        kinematics(y, c)
        control(t, y, model, work, law)
        copy_into(acc_mem, acc)
        return next_sample, True
    return next_sample, False


@njit(cache=True, error_model="numpy", _nrt=False)
def track_events(t, rooted, prev_rooted, events, n_events):
    """Record each UAV whose path to the target appeared or vanished since the last call:
    rows ``[t, uav, rooted]`` of ``events``; returns the new count (it may exceed the rows)."""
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


@njit(cache=True, error_model="numpy", _nrt=False)
def project(y, par):
    """Keep speeds on ``[v_min, v_max]``; returns True if anything moved. With an observer
    in the state (in the loop, ``speed_source = "observer"``, or riding along in the
    fixed-step method's state) its estimate moves by the same amount: it knows the ``v'``
    the envelope let through, so the step's overshoot was never applied. (The adaptive
    method's ride-along observer is integrated apart, on the bounded plant's dense output:
    there ``par[OBS]`` is 0 and its estimates are not touched here.)"""
    moved = False
    coupled = par[SPEED_SRC] > 0.0 or par[OBS] > 0.0
    for i in range(y.shape[0]):
        lo, hi = v_min_of(par, i), v_max_of(par, i)  # UAV i's own (.fleet)
        if y[i, V] > hi:
            if coupled:
                y[i, VH] += hi - y[i, V]
            y[i, V] = hi
            moved = True
        elif y[i, V] < lo:
            if coupled:
                y[i, VH] += lo - y[i, V]
            y[i, V] = lo
            moved = True
    return moved
