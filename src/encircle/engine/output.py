"""The run's output on its sample grid: the state (speed projected onto its bounds, as after
every step), the inputs applied there and ``lambda_2``. One place for every integrator: a new
output is added here.

``out = (out_y (T, n, NSTATE), out_u (T, n, 2), out_lam (T,), events (MAX_EVENTS, 3),
stats (NSTAT,))`` for one run. ``L`` is the in-loop ``lambda_2``'s work space, empty on the
large-swarm path (:mod:`.swarm`).
"""

import numpy as np
from numba import njit

from encircle.numerics.kernels import copy_into
from encircle.engine.layout import COND, TAB_H, TS
from encircle.engine.conditions import cond_lambda2
from encircle.engine.formation_tail import on_formation_tail
from encircle.engine.rhs import laplacian_lambda2, laplacian_of, target_at
from encircle.engine.swarm import closed_loop
from encircle.engine.stepping import project

__all__ = ["emit"]


@njit(cache=True, error_model="numpy", _nrt=False)
def emit(k, ts, y, model, work, law, dy, L, out):
    """Record sample ``k`` at time ``ts`` from the (interpolated) state ``y``; ``dy (n,
    NSTATE)`` and ``L`` (:func:`.rhs.lambda2_space`) are work space."""
    par = model[0]
    out_y, out_u, out_lam = out[0], out[1], out[2]
    project(y, par)
    copy_into(out_y[k], y)
    closed_loop(ts, y, model, work, law, dy)
    copy_into(out_u[k], work[0])
    if L.shape[0] == 0:  # the large-swarm path: computed afterwards by a sparse eigensolver
        out_lam[k] = np.nan
    elif par[TS] == 0.0 and par[COND] == 0.0 and not on_formation_tail(work[7]):
        # the ideal law has just run at this state: its weights are the graph's (on the
        # formation's tail it reads none: .formation_tail)
        laplacian_of(work[5], L)
        out_lam[k] = laplacian_lambda2(L, y.shape[0])
    else:  # a held input, real conditions (the weights each UAV used) or the formation's
        # tail: the positions, of the UAVs still flying (a dropped UAV left the graph)
        tgt = work[8]
        target_at(ts, model[3], par[TAB_H], tgt)  # under a hold the law did not run
        out_lam[k] = cond_lambda2(ts, y, tgt, par, model, L)
