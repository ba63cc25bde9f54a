"""The fixed-step classical Runge-Kutta integrator (RK4) of the worked examples, compiled.

The 1-D system of Fig. 3 (``eqn:SysDyn1D``, Eq. (49)) and the observer example of Fig. 4
(``eqn:exmpDynm``, Eq. (60)) have right-hand sides that are not Lipschitz at their
equilibrium for fractional powers: adaptive solvers stall there, a fixed step does not.
Both use :func:`rk4`. (The formation runs use the engine's own integrators.)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["rk4"]


@njit(cache=True)
def rk4(rhs, x0, times, dt_max, p):
    """Integrate ``x' = f(x)`` by classical RK4 and return the states at ``times``.

    Parameters
    ----------
    rhs : compiled function ``rhs(x, p, out)``
        Writes ``f(x)`` (shape ``(m,)``) into ``out``; ``p`` is passed through.
    x0 : numpy.ndarray, shape (m,)
        State at ``times[0]``.
    times : numpy.ndarray, shape (T,)
        Output times, non-decreasing. Each interval is split into equal steps of at most
        ``dt_max`` (at least one step).
    dt_max : float
        Largest step, ``> 0`` (not checked here).
    p : numpy.ndarray, shape (k,)
        Parameters of ``rhs``.

    Returns
    -------
    numpy.ndarray, shape (T, m)
        The states at ``times``; row 0 is ``x0``.
    """
    n_out = times.shape[0]
    m = x0.shape[0]
    out = np.empty((n_out, m))
    x = x0.copy()
    for i in range(m):  # element loops: a row assignment compiles numba's shape-error path
        out[0, i] = x[i]
    d1 = np.empty(m)
    d2 = np.empty(m)
    d3 = np.empty(m)
    d4 = np.empty(m)
    tmp = np.empty(m)
    for k in range(n_out - 1):
        span = times[k + 1] - times[k]
        steps = int(math.ceil(span / dt_max - 1e-9))
        if steps < 1:
            steps = 1
        h = span / steps
        for _ in range(steps):
            rhs(x, p, d1)
            for i in range(m):
                tmp[i] = x[i] + 0.5 * h * d1[i]
            rhs(tmp, p, d2)
            for i in range(m):
                tmp[i] = x[i] + 0.5 * h * d2[i]
            rhs(tmp, p, d3)
            for i in range(m):
                tmp[i] = x[i] + h * d3[i]
            rhs(tmp, p, d4)
            for i in range(m):
                x[i] = x[i] + h / 6.0 * (d1[i] + 2.0 * d2[i] + 2.0 * d3[i] + d4[i])
        for i in range(m):
            out[k + 1, i] = x[i]
    return out
