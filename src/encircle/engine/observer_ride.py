"""The speed observer riding on the plant's dense output (adaptive method).

The observer does not act on the plant, so under the adaptive method it is integrated apart
from the plant's error control, with classical RK4 sub-steps on the dense output of each
plant step: its non-Lipschitz powers (1/5) never shrink the plant's step. In the local frame
(``observer.frame = "local"``, :mod:`.observer_frame`) each UAV's origin is re-centred at
every sub-step start (``wk[8]``).
"""

import numpy as np
from numba import njit

from encircle.numerics.kernels import dense_weights
from encircle.engine.layout import OFRAME, PHI, V, X, Y
from encircle.engine.observer_frame import recentre_uav
from encircle.engine.rhs import observer_rhs

__all__ = ["observer_advance"]


@njit(cache=True, error_model="numpy", _nrt=False)
def _plant_at(P, th, h, y, K, w, dw, out, dout):
    """Plant states ``x, y, v, phi`` and their time derivatives at ``t + th h`` (``P``: the
    pair's dense output, :data:`.kernels.PAIRS`)."""
    dense_weights(P, th, w, dw)
    for i in range(y.shape[0]):
        for q in range(4):
            s = 0.0
            d = 0.0
            for r in range(7):
                s += K[r, i, q] * w[r]
                d += K[r, i, q] * dw[r]
            out[i, q] = y[i, q] + h * s
            dout[i, q] = d


@njit(cache=True, error_model="numpy", _nrt=False)
def _obs_f(P, tau, t, h, y, K, obs, par, noise, wk, dobs):
    pl, dpl = wk[0], wk[1]
    w, dw = wk[7, 0], wk[7, 1]
    _plant_at(P, (tau - t) / h, h, y, K, w, dw, pl, dpl)
    org = wk[8]
    for i in range(y.shape[0]):
        dobs[i, 0], dobs[i, 1] = observer_rhs(tau, i, pl[i, X], pl[i, Y], pl[i, PHI], dpl[i, V],
                                              dpl[i, PHI], obs[i, 0], obs[i, 1], par, noise,
                                              org[i, 0], org[i, 1])


@njit(cache=True, error_model="numpy", _nrt=False)
def _recentre(P, tau, t, h, y, K, obs, par, noise, wk):
    """The local frame's re-centring at ``tau`` (:mod:`.observer_frame`): each UAV's origin
    ``wk[8, i, :2]`` moves to its measured position, its ``zh`` by the same amount."""
    pl, dpl = wk[0], wk[1]
    w, dw = wk[7, 0], wk[7, 1]
    _plant_at(P, (tau - t) / h, h, y, K, w, dw, pl, dpl)
    for i in range(y.shape[0]):
        s, _ = recentre_uav(tau, i, pl[i, X], pl[i, Y], pl[i, PHI], par, noise, wk[8], 0)
        obs[i, 0] -= s


@njit(cache=True, error_model="numpy")
def observer_work(n):
    """Work space of :func:`observer_advance` for n UAVs (``[8, i, :2]``: UAV ``i``'s origin in
    the local frame, 0 at the start: the map's origin, :mod:`.observer_frame`)."""
    return np.zeros((9, max(n, 2), 7))


@njit(cache=True, error_model="numpy", _nrt=False)
def observer_advance(P, a, b, t, h, y, K, obs, par, noise, dt_obs, wk):
    """Advance the observer states ``obs (n, 2)`` from ``a`` to ``b`` inside the plant step
    ``[t, t + h]`` (stages ``K``, dense output ``P``) with RK4 sub-steps of at most
    ``dt_obs``."""
    if b <= a:
        return
    m = int(np.ceil((b - a) / dt_obs - 1e-9))
    if m < 1:
        m = 1
    hs = (b - a) / m
    n = obs.shape[0]
    k1, k2, k3, k4, ot = wk[2, :n, :2], wk[3, :n, :2], wk[4, :n, :2], wk[5, :n, :2], wk[6, :n, :2]
    oa = obs[:n, :2]  # the same array type as ot: _obs_f compiles once, not twice
    local = par[OFRAME] > 0.0
    for s in range(m):
        tau = a + s * hs
        if local:
            _recentre(P, tau, t, h, y, K, obs, par, noise, wk)
        _obs_f(P, tau, t, h, y, K, oa, par, noise, wk, k1)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + 0.5 * hs * k1[i, q]
        _obs_f(P, tau + 0.5 * hs, t, h, y, K, ot, par, noise, wk, k2)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + 0.5 * hs * k2[i, q]
        _obs_f(P, tau + 0.5 * hs, t, h, y, K, ot, par, noise, wk, k3)
        for i in range(n):
            for q in range(2):
                ot[i, q] = obs[i, q] + hs * k3[i, q]
        _obs_f(P, tau + hs, t, h, y, K, ot, par, noise, wk, k4)
        for i in range(n):
            for q in range(2):
                obs[i, q] += hs / 6.0 * (k1[i, q] + 2.0 * k2[i, q] + 2.0 * k3[i, q] + k4[i, q])
