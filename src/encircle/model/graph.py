"""The range-limited communication graph over the n UAVs and the target.

Edge weights follow the exponential communication model (``eqn:adj``)::

    a_ij = exp(-sigma * r_ij / R)   if i != j and r_ij <= R, else 0

and the Laplacian is ``L = D - A`` (``eqn:DminusA``, ``eqn:lapc``). Its second-smallest
eigenvalue ``lambda_2`` (algebraic connectivity) and the Fiedler vector measure the health
of the network. Node order everywhere: the n UAVs first, then the target (node ``n``).

Everything here accepts a leading batch axis: ``positions: (..., m, 2)`` gives
``weights: (..., m, m)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from numba import njit

from encircle.numerics.vecmath import vdecay
from encircle.model.limits import DISTANCE_MAX, SIGMA_MAX
from encircle.model.parameters import Component, param

__all__ = [
    "Graph",
    "edge_weight",
    "weights",
    "laplacian",
    "algebraic_connectivity",
    "fiedler_vector",
    "connected_components",
    "reaches_target",
]


@dataclass(frozen=True)
class Graph(Component):
    """Communication model parameters (``eqn:adj``).

    Parameters
    ----------
    R : float
        Communication range in metres, ``> 0`` and ``<= 1e7``.
    sigma : float
        Decay rate of link quality over distance, ``>= 0`` (0: unit weights in range) and
        ``<= 100`` (the weight at the range edge is ``exp(-sigma)``).
    target_link : {"range", "broadcast"}
        ``"range"`` (the paper's, reading decision 4): the target is a neighbour only within
        ``R``, so a UAV beyond it must reach the target through a chain of UAV links:
        Theorem 1's spanning-tree condition is a real condition, and a large formation
        whose outer rings are beyond ``R`` of the target relies on the inner rings.
        ``"broadcast"``: the target's state also reaches every UAV beyond ``R``, with the
        weight ``exp(-sigma)`` (that of a link at ``r = R``): every UAV is rooted, so the
        condition always holds, at the price of a link the range model does not have.
    """

    section = "graph"
    R: float = param(300.0, unit="m", gt=0, le=DISTANCE_MAX, engine="RANGE",
                     doc="communication range")
    sigma: float = param(10.0, ge=0, le=SIGMA_MAX, engine="SIGMA",
                         doc="decay of link quality with distance (0: unit weights in range)")
    target_link: str = param("range", "choice", choices=("range", "broadcast"), engine="TLINK",
                             doc="how UAVs learn about the target: within R only (the "
                                 "paper's), or also beyond R with the weight exp(-sigma)")

    def weights(self, positions: ArrayLike) -> np.ndarray:
        """Adjacency weights ``(..., m, m)`` of agent positions ``(..., m, 2)``."""
        return weights(positions, self.R, self.sigma)

    def laplacian(self, positions: ArrayLike) -> np.ndarray:
        """Laplacian ``(..., m, m)`` of agent positions ``(..., m, 2)``."""
        return laplacian(self.weights(positions))

    def lambda2(self, positions: ArrayLike) -> np.ndarray:
        """Algebraic connectivity ``(...)`` of agent positions ``(..., m, 2)``."""
        return algebraic_connectivity(self.laplacian(positions))


@njit(cache=True, inline="always")
def edge_weight(r: float, R: float, sigma: float) -> float:
    """Scalar edge weight of ``eqn:adj`` for a pair at distance ``r``."""
    if r <= R:
        return np.exp(-sigma * r / R)
    return 0.0


@njit(cache=True, error_model="numpy", inline="always")
def edge_weights(buf, src, dst, count, R, sigma):
    """:func:`edge_weight` of the distances ``buf[src:src+count]`` into
    ``buf[dst:dst+count]`` (disjoint ranges, ``count`` a multiple of the machine's vector,
    :func:`encircle.numerics.vecmath.lanes`), the exponentials as vectors
    (:func:`encircle.numerics.vecmath.vdecay`)."""
    vdecay(buf, src, dst, count, R, sigma)


def weights(positions: ArrayLike, R: float, sigma: float) -> np.ndarray:
    """Weighted adjacency matrix (``eqn:adj``).

    Parameters
    ----------
    positions : array (..., m, 2)
    R, sigma : float

    Returns
    -------
    A : array (..., m, m), symmetric, zero diagonal.
    """
    p = np.asarray(positions, dtype=float)
    diff = p[..., :, None, :] - p[..., None, :, :]
    r = np.sqrt(np.sum(diff * diff, axis=-1))
    A = np.where(r <= R, np.exp(-sigma * r / R), 0.0)
    m = p.shape[-2]
    A[..., np.arange(m), np.arange(m)] = 0.0
    return A


def laplacian(A: ArrayLike) -> np.ndarray:
    """``L = D - A`` (``eqn:DminusA``, ``eqn:lapc``) for ``A: (..., m, m)``."""
    A = np.asarray(A, dtype=float)
    L = -A.copy()
    m = A.shape[-1]
    L[..., np.arange(m), np.arange(m)] = A.sum(axis=-1)
    return L


def algebraic_connectivity(L: ArrayLike) -> np.ndarray:
    """Second-smallest Laplacian eigenvalue ``lambda_2`` for ``L: (..., m, m)``.

    Zero (to rounding) exactly when the graph is disconnected.
    """
    ev = np.linalg.eigvalsh(np.asarray(L, dtype=float))
    return ev[..., 1]


def fiedler_vector(L: ArrayLike) -> np.ndarray:
    """Unit eigenvector ``(..., m)`` of ``lambda_2``, sign fixed so its first entry is >= 0."""
    _, vecs = np.linalg.eigh(np.asarray(L, dtype=float))
    f = vecs[..., :, 1]
    sign = np.where(f[..., :1] < 0, -1.0, 1.0)
    return f * sign


def connected_components(A: ArrayLike) -> np.ndarray:
    """Component label ``(m,)`` of each node for one adjacency matrix ``A: (m, m)``.

    Labels are numbered in order of each component's first node.
    """
    from scipy.sparse.csgraph import connected_components as _cc

    _, labels = _cc(np.asarray(A) > 0, directed=False)
    return labels


def reaches_target(A: ArrayLike) -> np.ndarray:
    """Whether each UAV ``(n,)`` has a path to the target (the last node) in ``A: (n+1, n+1)``.

    Theorem 1's spanning-tree condition, and the condition for ``L_n + B_n`` to be invertible
    (reading decision 3).
    """
    labels = connected_components(A)
    return labels[:-1] == labels[-1]
