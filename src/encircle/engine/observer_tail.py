"""The finite-time observer's tail, solved exactly (the observer in the loop, adaptive steps).

Each UAV's speed observer (reading decision 5, ``eqn:nonlnrObs`` corrected,
:func:`.rhs.observer_rhs`) is driven by the output error ``e1 = z - zh`` and the speed error
``e2 = v - vh``. Without measurement noise and without wind its known terms (``w`` and the
applied ``v'``) are exact, so the error obeys, whatever the plant does,

    e1' = e2 - l1 sig(e1)^(1 + tau_o),        e2' = -l2 sig(e1)^(1 + 2 tau_o),

an autonomous system, homogeneous of degree ``tau_o < 0`` with weights ``(1, 1 + tau_o)``:
finite-time stable (the paper's observer theorem), so ``e`` reaches 0 in finite time and
stays there (the origin is an equilibrium, and a finite-time stable one keeps its
solutions unique forward in time). Past that instant the observer's estimate is exact:
``zh = z``, ``vh = v``.

An explicit integrator cannot follow that tail: near ``e1 = 0`` the injection
``sig(e1)^(1 + 2 tau_o)`` (power 1/5 for the paper's ``tau_o = -2/5``) has a derivative that
grows without bound, and the estimate chatters at the step's own error. On the paper's set A
(``tau = -0.1``) a 150 s run took 202,000 steps and hit ``integrator.max_steps``, its
speed estimate chattering at 4e-8 to 3e-7 m/s after 12 s.

So the adaptive method solves the tail exactly. After each accepted step, a UAV whose
observer error is inside the ball ``||e||_hom = max(|e1|, |e2|^(1 / (1 + tau_o))) <= eps``
(``eps = atol + rtol |z|``: the step's own tolerance on ``z``, a position, so ``|e1| <=
eps`` and ``|e2| <= eps^(1 + tau_o)``) is put on the exact solution: ``zh = z``, ``vh = v`` from then on, its
injection terms 0 (in the error coordinates ``e1' = e2 = 0``, :func:`enter_tail`). What it
changes: by homogeneity the solution from that ball reaches 0 within ``T_1 eps^(-tau_o)``
(``T_1``: the settling time from the unit sphere), during which ``|vh - v|`` stays within a
constant multiple of ``eps^(1 + tau_o)``; the law reads ``vh``, so the positions move by
``O(T_1 eps)``, within the position tolerance's order.

Not applied (the observer is integrated as before) where the error system above does not
hold: measurement noise (``noise.shape[0] > 1``: the measured ``z`` jumps), wind (the
observer's ``z' = v + w`` misses the drift) and the linear observer (``tau_o = 0``: its
error only decays exponentially, there is no finite-time tail). The fixed-step method
integrates the observer as it is.

The flag rides in the kinematics cache ``c[:, TAIL]`` (:func:`.rhs.work_arrays`); the
observer's local frame (:mod:`.observer_frame`) keeps ``e1`` across a re-centring, so a UAV
on its tail stays on it there too.
"""

from numba import njit

from encircle.engine.layout import OTAU, PHI, V, VH, WIND, X, Y, ZH
from encircle.engine.observer_frame import frame_output

__all__ = ["TAIL", "tail_applies", "enter_tail", "observer_output"]

#: the kinematics cache's column of the tail flag (1.0: UAV on the exact tail)
TAIL = 8


@njit(cache=True, error_model="numpy", inline="always")
def observer_output(y, i, c):
    """UAV ``i``'s true, noise-free observer output ``z = x cos phi + y sin phi`` (reading
    decision 5, ``eqn:stateTrnsfmEstm`` corrected), ``x, y`` relative to the observer's
    origin ``c[i, 6:8]`` (:mod:`.observer_frame`; :func:`.rhs.observer_rhs` measures it
    with the noise)."""
    return frame_output(y[i, X], y[i, Y], y[i, PHI], c[i, 6], c[i, 7])


@njit(cache=True, error_model="numpy", inline="always")
def tail_applies(par, noise):
    """Whether the observers' error system is the autonomous one of the module docstring:
    a finite-time observer (``tau_o < 0``), no measurement noise, no wind."""
    return par[OTAU] < 0.0 and noise.shape[0] <= 1 and not par[WIND] > 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def enter_tail(y, par, c, atol, rtol):
    """After an accepted step: each UAV not yet on its tail (``c[i, TAIL] == 0``) whose
    observer error ``(e1, e2) = (z - zh, v - vh)`` is within ``eps = atol + rtol |z|`` in
    the homogeneous norm goes on it: ``zh = z``, ``vh = v``, ``c[i, TAIL] = 1``. ``z`` is taken relative to the
    observer's origin ``c[i, 6:8]``, as :func:`.rhs.observer_rhs` measures it. Returns True
    if any UAV went on its tail (the state moved: the next step evaluates afresh)."""
    moved = False
    for i in range(y.shape[0]):
        if c[i, TAIL] > 0.0:
            continue
        z = observer_output(y, i, c)
        eps = atol + rtol * abs(z)
        if abs(z - y[i, ZH]) <= eps and abs(y[i, V] - y[i, VH]) <= eps ** (1.0 + par[OTAU]):
            y[i, ZH] = z
            y[i, VH] = y[i, V]
            c[i, TAIL] = 1.0
            moved = True
    return moved
