"""Who can hear the target: per sample, the UAVs with a path to the target, the number of
groups the swarm is split into, and ``lambda_2`` of the target's own group.

``lambda_2`` of the whole graph (``Result.lambda2``, ``eqn:lapc``) is 0 as soon as one UAV
is cut off, whether one UAV or half the swarm lost the target: at scale it says too little.
These series say how much of the swarm still follows the target (Theorem 1's spanning-tree
condition holds for the UAVs of the target's group, and only for them).

Definitions, at each output sample, over the UAVs still flying (a dropped UAV left the
graph, ``t >= t_drop``, as :func:`encircle.engine.conditions.lambda2_flying`) and the target,
with the links of ``eqn:adj`` (two agents are linked when closer than ``graph.R``; with
``graph.target_link = "broadcast"`` every UAV also hears the target):

``reachable``
    UAVs with a path to the target (the target's connected component, less the target).
``groups``
    Connected components of that graph: 1 when it is connected; the target's group counts
    as one, each group of UAVs cut off from it as one more.
``lambda2_target``
    ``lambda_2`` of the target's group alone (0 when no UAV is in it); equal to the global
    ``lambda_2`` while the graph is connected.

Cost: nothing while the run stays connected (its ``lambda_2`` is positive at every sample:
then ``reachable`` is the flying count, ``groups`` 1 and ``lambda2_target`` the global value);
at a disconnected sample, a neighbour-list build and a breadth-first search, O(n d), and for
``lambda2_target`` one eigen-solve of the target's group (:mod:`encircle.engine.connectivity`),
at the samples where ``lambda_2`` itself was computed.
"""

from __future__ import annotations

import numpy as np

from encircle.engine.connectivity import lambda2_fiedler
from encircle.engine.neighbours import NeighbourList

__all__ = ["flying", "reachability", "reachability_metrics", "cut_off_at_start",
           "REACHABILITY_METRICS"]

#: the scalar metrics of :func:`reachability_metrics`: (unit, description)
REACHABILITY_METRICS = {
    "cut_off_start": ("1", "UAVs with no path to the target at t = 0 (the run starts with "
                           "them cut off)"),
    "cut_off_max": ("1", "most UAVs still flying with no path to the target at one sample"),
    "groups_max": ("1", "most groups the swarm and the target were split into at one sample "
                        "(1: always connected)"),
}


def flying(t: np.ndarray, n: int, faults: list[dict] | None) -> np.ndarray:
    """``(T, n)`` bool: the UAVs still flying at each sample (a ``"drop"`` of the fault
    record ``faults``, ``params["faults"]``, removes its UAV from ``t >= t_drop`` on)."""
    alive = np.ones((np.asarray(t).shape[0], n), dtype=bool)
    for f in faults or ():
        if f.get("kind") == "drop":
            alive[np.asarray(t) >= f["t"], int(f["uav"]) - 1] = False
    return alive


def cut_off_at_start(positions: np.ndarray, R: float, sigma: float, target_link: str = "range",
                     faults: list[dict] | None = None, t0: float = 0.0) -> np.ndarray:
    """The UAVs (0-based) with no path to the target at the first sample, ``positions
    (n+1, 2)`` (the target last), among those flying at ``t0``: the geometry's answer, not
    the engine's, whose view under messages is what the UAVs have heard (nothing, before the
    first broadcast arrives). Each is a ``"lost"`` event at t = 0 in a Result's events and
    counts in ``disconnections``."""
    P = np.asarray(positions, float)
    n = P.shape[0] - 1
    alive = flying(np.array([t0]), n, faults)[0]
    idx = np.flatnonzero(alive)
    if idx.size == 0 or not np.isfinite(P).all():  # nothing flies, or a failed run's NaN
        return idx[:0]
    nl = NeighbourList(idx.size, R, sigma, target_link=target_link)
    nl.update(P[idx], P[n])
    labels = nl.components()
    return idx[labels[:idx.size] != labels[-1]]


def _snapshot(pos: np.ndarray, target: np.ndarray, R: float, sigma: float, target_link: str,
              want_lambda: bool) -> tuple[int, int, float]:
    """``(reachable, groups, lambda2_target)`` of UAVs at ``pos (m, 2)`` and the target."""
    m = pos.shape[0]
    if m == 0:
        return 0, 1, 0.0
    if not (np.isfinite(pos).all() and np.isfinite(target).all()):  # a failed run: unknown
        return m, 1, float("nan")
    nl = NeighbourList(m, R, sigma, target_link=target_link)
    nl.update(pos, target)
    labels = nl.components()
    groups = int(np.unique(labels).size)
    on = labels == labels[-1]  # the target is node m
    reach = int(on[:m].sum())
    lam = float("nan")
    if want_lambda:
        if reach == 0:
            lam = 0.0
        else:
            A = nl.adjacency().tocsr()[on][:, on]
            lam = float(lambda2_fiedler(A)[0])
    return reach, groups, lam


def reachability(t: np.ndarray, positions: np.ndarray, lambda2: np.ndarray, R: float,
                 sigma: float, target_link: str = "range", faults: list[dict] | None = None,
                 lambda2_at: np.ndarray | None = None, with_lambda: bool = True,
                 connected: np.ndarray | None = None) -> dict:
    """The series of the module docstring for one run.

    Parameters
    ----------
    t : (T,) s
    positions : (T, n+1, 2) m, the target last (``Result.positions``)
    lambda2 : (T,) the run's global ``lambda_2`` (``Result.lambda2``): where it is positive
        the graph is connected and nothing is computed
    R, sigma, target_link
        The communication model (``graph.*``).
    faults : list of dict, optional
        The fault record (``params["faults"]``): dropped UAVs leave the graph.
    lambda2_at : (T,) bool, optional
        Samples at which ``lambda2_target`` is computed (default every sample); in between
        it is held, as the large-swarm path holds ``lambda_2`` (``lambda2_every``).
    with_lambda : bool
        False: skip ``lambda2_target`` (NaN), for the scalar metrics alone.
    connected : (T,) bool, optional
        The samples known connected (default ``lambda2 > 0``; the metrics pass ``lambda_2``
        with its rounding removed, :func:`encircle.measure.metrics.clamp_connectivity`).

    Returns
    -------
    dict
        ``reachable`` (T,) int, ``groups`` (T,) int, ``lambda2_target`` (T,) float, and
        ``flying`` (T,) int, the UAVs still flying.
    """
    t = np.asarray(t, float)
    P = np.asarray(positions, float)
    lam = np.asarray(lambda2, float)
    T, n = P.shape[0], P.shape[1] - 1
    alive = flying(t, n, faults)
    reach = alive.sum(axis=1).astype(np.int64)  # connected samples: every flying UAV
    groups = np.ones(T, dtype=np.int64)
    lam_t = lam.copy() if with_lambda else np.full(T, np.nan)
    cut = ~(lam > 0.0 if connected is None else np.asarray(connected, bool))
    at = np.ones(T, dtype=bool) if lambda2_at is None else np.asarray(lambda2_at, bool)
    last, prev = None, -2
    for k in np.flatnonzero(cut):  # the connected samples need nothing computed
        if k != prev + 1:  # a new split stretch: nothing held from before it
            last = None
        prev = k
        want = with_lambda and (at[k] or last is None)
        r, g, lt = _snapshot(P[k, :n][alive[k]], P[k, n], R, sigma, target_link, want)
        reach[k], groups[k] = r, g
        if with_lambda:
            lam_t[k] = lt if want else last
            last = lam_t[k]
    return {"reachable": reach, "groups": groups, "lambda2_target": lam_t,
            "flying": alive.sum(axis=1)}


def reachability_metrics(t: np.ndarray, positions: np.ndarray, lambda2: np.ndarray, R: float,
                         sigma: float, target_link: str = "range",
                         faults: list[dict] | None = None,
                         connected: np.ndarray | None = None) -> dict:
    """The scalars of :data:`REACHABILITY_METRICS` for one run (arguments as
    :func:`reachability`): the same numbers from a Result and from the batch path."""
    s = reachability(t, positions, lambda2, R, sigma, target_link, faults, with_lambda=False,
                     connected=connected)
    cut = s["flying"] - s["reachable"]
    return {"cut_off_start": float(cut[0]), "cut_off_max": float(cut.max()),
            "groups_max": float(s["groups"].max())}
