"""The compiled engine: right-hand side, integrators, batching. Internal; the public entry
points are :func:`encircle.simulate` and :func:`encircle.simulate_many`."""

from __future__ import annotations

import numpy as np

__all__ = ["evaluate_rhs"]


def evaluate_rhs(scenario, t: float, states, tab_h: float = 0.01):
    """Evaluate the compiled closed-loop right-hand side once, for checking it.

    Parameters
    ----------
    scenario : Scenario
    t : float
        Time in seconds (the target's state is taken at ``t``).
    states : array (n, 4) or (n, 6)
        ``[x, y, v, phi]`` (and observer states ``zh, vh``) of each UAV.

    Returns
    -------
    derivatives : array (n, 6)
    inputs : array (n, 2)
        Applied ``[v', phi']``.
    """
    from ..simulation import _pack_params
    from ..targets import tabulate
    from . import layout as L
    from .integrators import _f

    n = scenario.n
    y = np.zeros((n, L.NSTATE))
    st = np.asarray(states, dtype=float)
    y[:, : st.shape[1]] = st
    par = _pack_params(scenario, tab_h)
    ttab = tabulate(scenario.target, t + 2 * tab_h, tab_h)
    noise = np.zeros((1, n, 3))
    u = np.zeros((n, 2))
    dy = np.zeros_like(y)
    _f(t, y, par, np.ascontiguousarray(scenario.formation.offsets), ttab, noise, np.zeros((n, 2)),
       np.zeros((n, 2)), u, np.zeros((n, 2)), np.zeros(n + 1, dtype=np.int64),
       np.zeros((n + 1, n + 1)), np.zeros((n, n)), np.zeros((n, 6)), np.zeros(6), dy)
    return dy, u
