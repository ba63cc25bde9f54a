"""Separation between UAVs: the closest pair over a run, the time spent closer than
``uav.safety_radius``, and close approaches as events (never a crash: the simulation models
no collision, it only reports).

Everything is computed from the sampled positions ``Result.positions (T, n+1, 2)`` (UAV
pairs only; the target is not counted): up to :data:`KDTREE_MIN_N` UAVs over all pairs,
vectorised and chunked over time; beyond, with a k-d tree per sample
(:class:`scipy.spatial.cKDTree`: nearest neighbours and the pairs within the radius), so
that a sample costs O(n log n) instead of O(n^2). Between samples nothing is known: with the default 0.1 s
output at 25 m/s a pair may pass up to ~2.5 m closer than the sampled minimum; sample more
finely to bound it tighter.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["pair_distances", "closest", "min_separation", "time_below", "separation",
           "close_approaches", "KDTREE_MIN_N"]

#: time samples per chunk when pair distances are formed (memory: chunk x n(n-1)/2 floats)
_CHUNK_PAIRS = 4_000_000
#: from this many UAVs on, pairs are found with a k-d tree
KDTREE_MIN_N = 128


@functools.lru_cache(maxsize=8)
def _pairs(n: int):
    i, j = np.triu_indices(n, k=1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def pair_distances(positions) -> np.ndarray:
    """Distances of every UAV pair ``(T, n(n-1)/2)`` from UAV positions ``(T, n, 2)``, pairs
    in ``numpy.triu_indices(n, 1)`` order."""
    p = np.asarray(positions, float)
    i, j = _pairs(p.shape[1])
    return np.hypot(p[:, i, 0] - p[:, j, 0], p[:, i, 1] - p[:, j, 1])


def closest(positions) -> np.ndarray:
    """Closest-pair distance at each sample ``(T,)`` (inf with fewer than two UAVs)."""
    p = np.asarray(positions, float)
    T, n = p.shape[:2]
    if n < 2:
        return np.full(T, np.inf)
    if n >= KDTREE_MIN_N:
        from scipy.spatial import cKDTree

        return np.array([cKDTree(p[k]).query(p[k], k=2)[0][:, 1].min() for k in range(T)])
    step = max(1, _CHUNK_PAIRS // (n * (n - 1) // 2))
    return np.concatenate([pair_distances(p[k:k + step]).min(axis=1) for k in range(0, T, step)])


def min_separation(t, positions, near=None) -> tuple[float, float]:
    """``(distance m, time s)`` of the closest UAV pair over the samples (``(nan, nan)``,
    undefined, with fewer than two UAVs); ``near``: :func:`closest` of ``positions`` if
    already known."""
    d = closest(positions) if near is None else near
    if not np.isfinite(d).any():
        return float("nan"), float("nan")
    k = int(np.argmin(d))
    return float(d[k]), float(np.asarray(t)[k])


def time_below(t, positions, radius: float, near=None) -> float:
    """Time (s) during which some UAV pair is closer than ``radius``: the trapezoidal
    integral of the indicator over the output grid (0 when ``radius`` is 0); ``near``:
    :func:`closest` of ``positions`` if already known."""
    if radius <= 0:
        return 0.0
    below = ((closest(positions) if near is None else near) < radius).astype(float)
    if below.size < 2:
        return 0.0
    return float(np.sum(0.5 * (below[1:] + below[:-1]) * np.diff(np.asarray(t, float))))


def separation(t, positions, radius: float) -> dict:
    """The run's ``min_separation``, ``min_separation_time`` and ``time_below_safety``
    (:data:`encircle.measure.metrics.METRICS`), the closest-pair series computed once."""
    near = closest(positions)
    d, when = min_separation(t, positions, near)
    return {"min_separation": d, "min_separation_time": when,
            "time_below_safety": time_below(t, positions, radius, near)}


def close_approaches(t, positions, radius: float) -> list[dict]:
    """One event per episode of a UAV pair closer than ``radius``: ``{"time": start,
    "until": end (last sample below), "uav": i, "other": j (1-based), "event":
    "close_approach", "distance": the episode's smallest distance}``, ordered by time."""
    p = np.asarray(positions, float)
    t = np.asarray(t, float)
    n = p.shape[1]
    if radius <= 0 or n < 2:
        return []
    # only the pairs that ever come close (usually none) are followed in time
    events = []
    for i, j in _close_pairs(p, radius):
        d = np.hypot(p[:, i, 0] - p[:, j, 0], p[:, i, 1] - p[:, j, 1])
        b = np.concatenate([[False], d < radius, [False]])
        starts = np.flatnonzero(b[1:] & ~b[:-1])
        ends = np.flatnonzero(~b[1:] & b[:-1])  # exclusive
        for s, e in zip(starts, ends):
            events.append({"time": float(t[s]), "until": float(t[e - 1]), "uav": i + 1,
                           "other": j + 1, "event": "close_approach",
                           "distance": float(d[s:e].min())})
    events.sort(key=lambda ev: (ev["time"], ev["uav"], ev["other"]))
    return events


def _close_pairs(p, radius: float) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j``, closer than ``radius`` at some sample of ``p (T, n,
    2)``, in ``numpy.triu_indices`` order."""
    n = p.shape[1]
    if n >= KDTREE_MIN_N:
        from scipy.spatial import cKDTree

        found = set()
        for k in range(p.shape[0]):
            for i, j in cKDTree(p[k]).query_pairs(radius, output_type="ndarray"):
                found.add((int(min(i, j)), int(max(i, j))))
        return sorted(found)  # (the exact test d < radius is made on each pair's series)
    step = max(1, _CHUNK_PAIRS // (n * (n - 1) // 2))
    ii, jj = _pairs(n)
    close = np.zeros(ii.size, dtype=bool)
    for k in range(0, p.shape[0], step):
        close |= (pair_distances(p[k:k + step]) < radius).any(axis=0)
    return [(int(ii[q]), int(jj[q])) for q in np.flatnonzero(close)]
