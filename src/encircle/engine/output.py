"""The run's output on its sample grid: the state (speed projected onto its bounds, as after
every step), the inputs applied there and ``lambda_2``. One place for every integrator: a new
output is added here.

``out = (out_y (T, n, NSTATE), out_u (T, n, 2), out_lam (T,), events (MAX_EVENTS, 3),
stats (NSTAT,))`` for one run.
"""

from numba import njit

from .layout import RANGE, SIGMA, TAB_H
from .rhs import closed_loop, lambda2, target_at
from .stepping import project

__all__ = ["emit"]


@njit(cache=True)
def emit(k, ts, y, model, work, pair, dy, L, out):
    """Record sample ``k`` at time ``ts`` from the (interpolated) state ``y``; ``dy (n,
    NSTATE)`` and ``L (n+1, n+1)`` are work space."""
    par = model[0]
    out_y, out_u, out_lam = out[0], out[1], out[2]
    project(y, par)
    out_y[k] = y
    closed_loop(ts, y, model, work, pair, dy)
    out_u[k] = work[0]
    tgt = work[8]
    target_at(ts, model[3], par[TAB_H], tgt)  # also under a hold, where the law did not run
    out_lam[k] = lambda2(y, tgt, par[RANGE], par[SIGMA], L)
