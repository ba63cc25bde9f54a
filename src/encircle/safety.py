"""Separation between UAVs: the closest pair over a run, the time spent closer than
``uav.safety_radius``, and close approaches as events (never a crash: the simulation models
no collision, it only reports).

Everything is computed from the sampled positions ``Result.positions (T, n+1, 2)`` (UAV
pairs only; the target is not counted), vectorised over pairs and chunked over time so that
large swarms stay within memory. Between samples nothing is known: with the default 0.1 s
output at 25 m/s a pair may pass up to ~2.5 m closer than the sampled minimum; sample more
finely to bound it tighter.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["pair_distances", "closest", "min_separation", "time_below", "close_approaches"]

#: time samples per chunk when pair distances are formed (memory: chunk x n(n-1)/2 floats)
_CHUNK_PAIRS = 4_000_000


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
    step = max(1, _CHUNK_PAIRS // (n * (n - 1) // 2))
    return np.concatenate([pair_distances(p[k:k + step]).min(axis=1) for k in range(0, T, step)])


def min_separation(t, positions, near=None) -> tuple[float, float]:
    """``(distance m, time s)`` of the closest UAV pair over the samples (``(inf, nan)`` with
    fewer than two UAVs); ``near``: :func:`closest` of ``positions`` if already known."""
    d = closest(positions) if near is None else near
    if not np.isfinite(d).any():
        return float("inf"), float("nan")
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
    step = max(1, _CHUNK_PAIRS // (n * (n - 1) // 2))
    ii, jj = _pairs(n)
    close = np.zeros(ii.size, dtype=bool)
    for k in range(0, len(t), step):
        close |= (pair_distances(p[k:k + step]) < radius).any(axis=0)
    events = []
    for q in np.flatnonzero(close):
        i, j = int(ii[q]), int(jj[q])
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
