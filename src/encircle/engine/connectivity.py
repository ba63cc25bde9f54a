"""Algebraic connectivity at scale: ``lambda_2`` and the Fiedler vector of the
(n+1)-node Laplacian ``L = D - A`` (``eqn:DminusA``, ``eqn:lapc``, weights ``eqn:adj``) from
neighbour lists, by a sparse eigensolver; never a dense eigendecomposition for large n.

The Laplacian is assembled as a ``scipy.sparse`` CSR matrix from the lists (O(n d)).
``lambda_2`` and its eigenvector come from ARPACK's Lanczos (``scipy.sparse.linalg.eigsh``)
in shift-invert mode about a small negative shift ``-s``: ``L + s I`` is symmetric positive
definite, its sparse LU factorisation is cheap for the planar-like graphs of a swarm, and the
two eigenvalues nearest the shift are ``0`` and ``lambda_2``, found to machine precision in a
few Lanczos steps. A graph with more than one component has ``lambda_2 = 0`` exactly; it is
returned as 0 (from the component count, not from rounding). Node order: the n UAVs, then the
target (node ``n``), as :mod:`encircle.model.graph`.
"""

from __future__ import annotations

import numpy as np

from encircle.errors import ValidationError, check_int, check_real
from encircle.engine.neighbours import NeighbourList

__all__ = ["DENSE_EIG_MAX", "laplacian_csr", "lambda2_fiedler", "lambda2_positions",
           "lambda2_series"]

#: graphs of at most this many nodes use a dense ``eigh`` (faster there)
DENSE_EIG_MAX = 64


def laplacian_csr(adjacency):
    """``L = D - A`` as CSR ``(m, m)`` from a sparse symmetric adjacency ``(m, m)``."""
    import scipy.sparse as sp

    A = sp.csr_matrix(adjacency)
    deg = np.asarray(A.sum(axis=1)).ravel()
    return (sp.diags(deg) - A).tocsr()


def lambda2_fiedler(adjacency, method: str = "auto") -> tuple[float, np.ndarray]:
    """``lambda_2`` and the unit Fiedler vector of the graph with sparse adjacency
    ``(m, m)``.

    Parameters
    ----------
    adjacency : scipy.sparse matrix (m, m)
        Symmetric, non-negative weights, zero diagonal (e.g. :meth:`NeighbourList.adjacency`).
    method : {"auto", "sparse", "dense"}
        ``"auto"``: dense ``eigh`` for ``m <= DENSE_EIG_MAX``, else sparse shift-invert Lanczos.

    Returns
    -------
    lambda2 : float
        Second-smallest eigenvalue of ``L``; exactly 0 when the graph is disconnected.
    fiedler : (m,) float
        Unit eigenvector of ``lambda_2``, sign fixed so that its first entry is ``>= 0`` (as
        :func:`encircle.model.graph.fiedler_vector`). For a disconnected graph, the zero-mean unit
        vector constant on the last node's (the target's) component and on the rest.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    if method not in ("auto", "sparse", "dense"):
        raise ValidationError("method", method, "one of 'auto', 'sparse', 'dense'")
    A = sp.csr_matrix(adjacency)
    m = A.shape[0]
    if m < 2:
        raise ValidationError("adjacency", f"{m} node(s)", "a graph of at least 2 nodes")
    ncomp, labels = connected_components(A > 0, directed=False)
    if ncomp > 1:
        on = labels == labels[-1]
        f = np.where(on, 1.0 / on.sum(), -1.0 / (~on).sum())
        f /= np.linalg.norm(f)
        return 0.0, f if f[0] >= 0 else -f
    L = laplacian_csr(A)
    if method == "dense" or (method == "auto" and m <= DENSE_EIG_MAX) or m < 4:
        vals, vecs = np.linalg.eigh(L.toarray())
        lam, f = float(vals[1]), vecs[:, 1]
    else:
        from scipy.sparse.linalg import eigsh

        dmax = float(L.diagonal().max())
        shift = 1e-8 * dmax  # far below lambda_2 of any connected swarm we can represent
        v0 = np.cos(np.arange(m) * 0.7311 + 0.1)  # deterministic start vector
        vals, vecs = eigsh(L.tocsc(), k=2, sigma=-shift, which="LM", v0=v0, tol=0.0)
        o = np.argsort(vals)
        lam, f = float(vals[o[1]]), vecs[:, o[1]]
    f = f / np.linalg.norm(f)
    return max(lam, 0.0), (f if f[0] >= 0 else -f)


def lambda2_positions(positions, R: float, sigma: float, method: str = "auto",
                      skin: float = 0.0) -> tuple[float, np.ndarray]:
    """``lambda_2`` and the Fiedler vector of agents at ``positions (n+1, 2)`` (the n UAVs,
    then the target), with weights ``eqn:adj`` from a cell-list neighbour list."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] < 2:
        raise ValidationError("positions", pos.shape, "an array (n+1, 2), n >= 1")
    n = pos.shape[0] - 1
    nl = NeighbourList(n, R, sigma, skin=skin)
    nl.update(pos[:n], pos[n])
    return lambda2_fiedler(nl.adjacency(), method)


def lambda2_series(positions, R: float, sigma: float, every: int = 1,
                   method: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """``lambda_2`` at every ``every``-th sample of a run's positions (post-processing).

    Parameters
    ----------
    positions : array (T, n+1, 2)
        Sampled positions, the target last (``Result.positions``).
    R, sigma : float
        Communication model (``eqn:adj``).
    every : int
        Sample stride, ``>= 1``.
    method : {"auto", "sparse", "dense"}
        As :func:`lambda2_fiedler`.

    Returns
    -------
    index : (K,) int
        Sample indices ``0, every, 2 every, ...``.
    lambda2 : (K,) float
    """
    P = np.asarray(positions, dtype=float)
    if P.ndim != 3 or P.shape[2] != 2 or P.shape[1] < 2:
        raise ValidationError("positions", P.shape, "an array (T, n+1, 2), n >= 1")
    every = check_int("every", every, ge=1)
    R = check_real("graph.R", R, gt=0)
    sigma = check_real("graph.sigma", sigma, ge=0)
    idx = np.arange(0, P.shape[0], every)
    out = np.array([lambda2_positions(P[k], R, sigma, method)[0] for k in idx])
    return idx, out
