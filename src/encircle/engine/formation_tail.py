"""The formation's finite-time tail, solved exactly (the adaptive method, the ideal law).

With fixed slots, ``e_i = p_i - P_i - p_t`` and the law's pair terms read ``ph_i - ph_j =
e_i - e_j`` and ``p'_i - p'_j = e'_i - e'_j`` (the target's ``e_t = 0``,
:mod:`encircle.model.laws.base`). With the exact neighbour accelerations the solve
``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c`` gives ``p''_i = p''_t +
[(L_n + B_n)^-1 c]_i``, so the errors obey

    e''_f = [(L_n + B_n) kron I2]^-1 c(e, e'),

an autonomous system whatever the target does. For a law that declares a finite-time degree
``d < 0`` (:meth:`~encircle.model.laws.base.ControlLaw.finite_time_degree`; the paper's
``eqn:controllerCJ`` with ``tau < 0``, ``d = tau``) it is homogeneous of degree ``d`` with
weights ``(1, 1 + d)`` near ``e = 0`` (the weights ``a_ij`` depend on the positions, smoothly,
so on ``e`` only at higher order) and finite-time stable: ``e`` reaches 0 and stays there,
``e = e' = 0`` being an equilibrium (``c(0, 0) = 0``: ``f`` is odd). Past that instant each
UAV flies its slot exactly, ``p_i = p_t + P_i``, ``p'_i = p'_t``, ``p''_i = p''_t``, as long
as the applied input is the law's (the speed ``|p'_t|`` strictly within the UAV's speed bounds,
``u_i = M_i^-1 p''_t`` within its actuator limits, :func:`~encircle.model.dynamics.saturate_input`).

An explicit method cannot follow that tail: near ``e = 0`` the pair terms' ``sig(x)^a``,
``a < 1``, have derivatives that grow without bound, and the state chatters at the steps' own
error, with steps to match (the two ``tau = -0.2`` paper runs: about 10,000 steps over 150 s,
against about 1,000 for ``tau > 0``).

So the adaptive method solves it exactly (:func:`formation_tail`, after each accepted step):

- **Entry.** Every UAV has a path to the target and is inside the ball ``|e_i| <= eps``,
  ``|e'_i| <= eps^(1 + d)`` per coordinate, ``eps = BALL (atol + rtol |p_i|)`` (``|p_i|``:
  the larger coordinate; ``BALL`` times the step's own tolerance on the position, the size
  the integrated errors chatter at), and the tail's input is the law's (above). The swarm is
  then put on the slots (``p_i = p_t + P_i``, speed ``|p'_t|``, heading that of ``p'_t``), and the law
  reads ``c = 0`` (:func:`tail_accelerations`: ``p''_i = p''_t``; the limits, the speed
  bound and the safety filter act as always). By homogeneity the true solution from that
  ball reaches 0 within ``T_1 eps^(-d)`` (``T_1``: the settling time from the unit sphere)
  and stays within a constant multiple of ``eps`` meanwhile, so the positions move by
  ``O(eps)``, within the tolerance's order.
- **On the tail.** After each step the swarm is put back on the slots (the step's own
  truncation error is all that moved it), as long as it stayed within the ball and the
  tail's input is still the law's. Otherwise (a bound or a limit clipped
  the input within the step, the target outran a speed bound, the filter acted) it leaves
  the tail, unmoved, and the law runs in full from there.

Not applied where the error system above does not hold, or is not the one the law sees:
another ``neighbour_accel`` mode, a zero-order hold, real conditions, wind, rotating slots,
the observer's or the GPS speed in the loop; nor with ``integrator.exact_tail =
"integrated"``. The fixed-step method integrates the law as it is. Both engine paths: the
large-swarm path's law on the tail (:func:`.sparse_law.tail_control_law`) skips the
consensus terms, the list rebuilds and the conjugate-gradient solve.

The flag rides in the kinematics cache ``c[:, FTAIL]`` (every row alike).
"""

import numpy as np
from numba import njit

from encircle.engine.fleet import accel_of, bank_of, turn_of, v_max_of, v_min_of
from encircle.engine.layout import (
    COND,
    GPS,
    MODE,
    MODE_EXACT,
    ORBIT,
    PHI,
    SPEED_SRC,
    TAIL_DEG,
    TS,
    V,
    WIND,
    X,
    Y,
)
from encircle.engine.observer_frame import frame_output
from encircle.model.dynamics import saturate_input, turn_limit

__all__ = ["FTAIL", "BALL", "formation_tail_applies", "on_formation_tail", "tail_accelerations",
           "formation_tail", "shift_riding_observer"]

#: the kinematics cache's column of the formation's tail flag (1.0 in every row: on it)
FTAIL = 9
#: the ball's radius in multiples of the step's tolerance ``eps``: after convergence the
#: integrated errors chatter at a few ``eps`` (a step's error estimate holds its RMS within the
#: tolerance; one coordinate may exceed it by the root of the state's size)
BALL = 10.0


@njit(cache=True, error_model="numpy", inline="always")
def formation_tail_applies(par):
    """Whether the formation's error system is the autonomous one of the module docstring
    and the law reads it: a law with a finite-time degree, the exact neighbour
    accelerations, continuous control, no real condition, no wind, fixed slots and the true
    speeds."""
    return (par[TAIL_DEG] < 0.0 and int(par[MODE]) == MODE_EXACT and par[TS] == 0.0
            and not par[COND] > 0.0 and not par[WIND] > 0.0 and par[ORBIT] == 0.0
            and not par[SPEED_SRC] > 0.0 and not par[GPS] > 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def on_formation_tail(c):
    """Whether the swarm flies the formation's exact tail (``c``: the kinematics cache)."""
    return c.shape[0] > 0 and c[0, FTAIL] > 0.0


@njit(cache=True, error_model="numpy", inline="always")
def tail_accelerations(tgt, acc, rooted):
    """The law on the tail: ``c = 0``, so ``p''_i = p''_t`` for every UAV (the exact solve's
    ``(L_n + B_n)^-1 b_n = 1``), ``tgt``: the target's state (:func:`.rhs.target_at`);
    ``rooted`` all 1 (the graph of a swarm on its slots is that of the entry, every UAV
    rooted)."""
    n = acc.shape[0]
    for i in range(n):
        acc[i, 0] = tgt[4]
        acc[i, 1] = tgt[5]
        rooted[i] = 1
    rooted[n] = 1


@njit(cache=True, error_model="numpy", inline="always")
def _law_input(par, i, v, ci, si, ax, ay):
    """Whether UAV ``i`` flying at speed ``v`` with heading cosine and sine ``ci, si`` gets
    the input ``M_i^-1 (ax, ay)`` unclipped: ``v`` strictly within its true speed bounds
    (not :func:`.speed_bound.speed_bounds`' lifted ones, which :func:`.rhs.apply_input`
    applies), the input within its actuator limits (``eqn:model``)."""
    lo, hi = v_min_of(par, i), v_max_of(par, i)
    if not (lo < v < hi):
        return False
    dv = ci * ax + si * ay
    dphi = (-si * ax + ci * ay) / v
    sv, sphi = saturate_input(v, dv, dphi, lo, hi, accel_of(par, i),
                              turn_limit(v, turn_of(par, i), bank_of(par, i)))
    return sv == dv and sphi == dphi


@njit(cache=True, error_model="numpy", _nrt=False)
def formation_tail(y, par, offsets, tgt, c, rooted, atol, rtol):
    """After an accepted step: enter, keep or leave the formation's exact tail (module
    docstring); ``tgt``: the target's state at the step's end (:func:`.rhs.target_at`),
    ``atol (4,)`` and ``rtol`` the step's tolerances. Returns True if the state moved or
    the tail was left (the next step evaluates afresh)."""
    n = y.shape[0]
    deg = par[TAIL_DEG]
    on = on_formation_tail(c)
    vt = np.sqrt(tgt[2] * tgt[2] + tgt[3] * tgt[3])
    heading = np.arctan2(tgt[3], tgt[2])
    ct, st = np.cos(heading), np.sin(heading)
    inside = vt > 0.0
    for i in range(n):
        if not inside:
            break
        if rooted[i] != 1 or not _law_input(par, i, vt, ct, st, tgt[4], tgt[5]):
            inside = False
            break
        eps = BALL * (atol[X] + rtol * max(abs(y[i, X]), abs(y[i, Y])))
        veps = eps ** (1.0 + deg)
        ex = y[i, X] - offsets[i, 0] - tgt[0]
        ey = y[i, Y] - offsets[i, 1] - tgt[1]
        dx = y[i, V] * np.cos(y[i, PHI]) - tgt[2]
        dy = y[i, V] * np.sin(y[i, PHI]) - tgt[3]
        if abs(ex) > eps or abs(ey) > eps or abs(dx) > veps or abs(dy) > veps:
            inside = False
    if not inside:
        if on:  # left: the law runs in full from this state
            for i in range(n):
                c[i, FTAIL] = 0.0
        return on
    for i in range(n):  # onto the slots (the exact tail)
        y[i, X] = tgt[0] + offsets[i, 0]
        y[i, Y] = tgt[1] + offsets[i, 1]
        y[i, V] = vt
        # the heading keeps its turns (the state's phi is not wrapped)
        y[i, PHI] += np.remainder(heading - y[i, PHI] + np.pi, 2.0 * np.pi) - np.pi
        c[i, FTAIL] = 1.0
    return True


@njit(cache=True, error_model="numpy", _nrt=False)
def shift_riding_observer(before, after, obs, org):
    """A speed observer riding along (not in the loop, :mod:`.observer_ride`) moves with a
    state the tail put on the slots: ``zh`` by the change of ``z = (x - o_x) cos phi + (y -
    o_y) sin phi`` (``org (n, 2)``: its origin), ``vh`` by the speed's, so that its error
    ``z - zh`` is what it was. The move corrects the integrator's error, which the observer
    never measured (as :func:`.stepping.project` moves ``vh`` with a projected speed)."""
    for i in range(obs.shape[0]):
        ox, oy = org[i, 0], org[i, 1]
        obs[i, 0] += (frame_output(after[i, X], after[i, Y], after[i, PHI], ox, oy)
                      - frame_output(before[i, X], before[i, Y], before[i, PHI], ox, oy))
        obs[i, 1] += after[i, V] - before[i, V]
