"""The compiled engine: right-hand side, integrators, batching. Internal; the public entry
points are :func:`encircle.simulate` and :func:`encircle.simulate_many`."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["evaluate_rhs", "fingerprint"]

# the modules whose code decides a run's numbers
_NUMERIC_MODULES = ("engine/layout.py", "engine/rhs.py", "engine/integrators.py",
                    "engine/methods.py", "simulation.py", "analysis.py", "dynamics.py",
                    "graph.py", "observers.py", "control.py", "targets.py", "sensing.py",
                    "result.py", "metrics.py")


@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """A hash of the code that computes results, so stored results can be matched to it
    (a resumed sweep refuses a store written by other code)."""
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for name in _NUMERIC_MODULES:
        h.update(name.encode())
        h.update((root / name).read_bytes())
    return h.hexdigest()[:16]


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
