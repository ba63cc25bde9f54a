"""The speed observer's local frame (``observer.frame = "local"``): each UAV's origin
re-centred on its own measured position at every step.

The observer's measured output is ``z = (p_m - o) . (cos phi_m, sin phi_m)`` (reading
decision 5 with the origin ``o`` moved; ``p_m, phi_m`` the measured position and heading). In
the paper's frame ``o = 0``: a heading error ``d`` moves ``z`` by about ``d (p_m - o) x
(cos phi, sin phi)``, the heading noise multiplied by the UAV's distance from the map's
origin. In the local frame ``o`` is the UAV's measured position at the start of the current
step, so the multiplier is at most the distance flown within a step.

Re-centring ``o -> o'`` changes ``z`` by ``-(o' - o) . (cos phi_m, sin phi_m)`` at that
instant; ``zh`` is shifted by the same amount, so the output error ``z - zh``, all the
injection sees, is unchanged. Between re-centrings ``o`` is fixed and ``z' = v + w`` with
``w = ((y_m - o_y) cos phi_m - (x_m - o_x) sin phi_m) phi'`` exactly, so without noise this
is the paper's observer (the same error ``z - zh`` and estimate ``vh``, in exact arithmetic).
``w`` is linear in ``o``: a stage derivative already evaluated at the re-centring instant is
moved to the new origin by ``zh' -= ((o'_y - o_y) cos phi_m - (o'_x - o_x) sin phi_m) phi'``
(:func:`recentre`), so the step that follows is one of the new frame's.

The origin of UAV ``i`` is ``org[i, col], org[i, col + 1]``: the kinematics cache ``c[:, 6:8]``
(:func:`.rhs.work_arrays`) for an observer in the integrator's state, the ride-along work
space otherwise (:mod:`.observer_ride`). It starts at 0, the map's origin, in which ``zh``
starts (``zh(0) = z(0)``), so the first re-centring moves ``zh`` into the local frame.
"""

import numpy as np
from numba import njit

from encircle.engine.layout import NOISE_PERIOD, PHI, X, Y, ZH

__all__ = ["frame_output", "recentre_uav", "recentre"]


@njit(cache=True, error_model="numpy", inline="always")
def frame_output(x, y, phi, ox, oy):
    """The observer's output ``z = (x - o_x) cos phi + (y - o_y) sin phi`` (reading decision
    5, ``eqn:stateTrnsfmEstm`` corrected) of a UAV at ``(x, y)`` heading ``phi``, relative to
    the origin ``(o_x, o_y)``: the one formula every observer's tail and shift uses
    (:func:`.rhs.observer_rhs` measures it with the noise)."""
    return (x - ox) * np.cos(phi) + (y - oy) * np.sin(phi)


@njit(cache=True, error_model="numpy", inline="always")
def recentre_uav(t, i, x, y, phi, par, noise, org, col):
    """Move UAV ``i``'s origin ``org[i, col:col + 2]`` to its measured position at ``t``
    (true ``x, y, phi`` plus the seeded noise of that instant, as :func:`.rhs.observer_rhs`
    measures). Returns ``(s, r)``: ``zh`` moves by ``-s`` and ``zh'`` by ``-r phi'``."""
    kn = 0
    if noise.shape[0] > 1:
        kn = int(t / par[NOISE_PERIOD])
        if kn > noise.shape[0] - 1:
            kn = noise.shape[0] - 1
    xm = x + noise[kn, i, 0]
    ym = y + noise[kn, i, 1]
    phm = phi + noise[kn, i, 2]
    dx = xm - org[i, col]
    dy = ym - org[i, col + 1]
    org[i, col] = xm
    org[i, col + 1] = ym
    cm, sm = np.cos(phm), np.sin(phm)
    return dx * cm + dy * sm, dy * cm - dx * sm


@njit(cache=True, error_model="numpy", _nrt=False)
def recentre(t, y, k, par, noise, c):
    """At a step start ``t``: re-centre every UAV's origin (``c[:, 6:8]``) on its measured
    position, shift ``zh`` (``y[:, ZH]``) and the step's first stage derivative ``k[:, ZH]``
    (``k = f(t, y)``, evaluated in the old frame; ``k[:, PHI]`` is the ``phi'`` the observer
    used) to the new frame."""
    for i in range(y.shape[0]):
        s, r = recentre_uav(t, i, y[i, X], y[i, Y], y[i, PHI], par, noise, c, 6)
        y[i, ZH] -= s
        k[i, ZH] -= r * k[i, PHI]
