"""The spectral-radius bound of the ``"chebyshev"`` neighbour-acceleration mode
(:mod:`encircle.model.laws.base`), from the mission plan alone.

Chebyshev semi-iteration on the Jacobi splitting ``D p'' = A p'' + b`` of the
neighbour-acceleration system (reading decision 3) needs a bound ``rho`` of the spectrum of
``J = D^-1 A`` (Golub & Varga 1961). ``1 - rho(J)`` is a global quantity (it shrinks like
the inverse square of the number of links between the target and the farthest UAV), so no
UAV can bound it from its own degree and weights: a Gershgorin bound of ``J`` is
``max_i (1 - a_it / d_i)``, which is 1 at every UAV that does not hear the target. What each
UAV does know before flight is the mission plan: the formation's slots, the range ``R`` and
the decay ``sigma`` (and whether the target broadcasts). :func:`planned_jacobi_radius` is
``rho(J)`` of the planned formation (UAVs on their slots, the target at the centre), the
same number at every UAV, computed once before the run with no message. With ``m`` rounds
per update the mode uses at most :func:`rounds_cap` ``(m) = 1 / cosh(2 / m)``: a polynomial
of degree ``m`` cannot damp an interval reaching closer to 1 than about ``1 / m^2`` anyway,
and tuned to such an interval it would damp everything less. During transients
and after faults the graph differs from the plan; the semi-iteration still converges for any
``0 < rho < 1`` (more slowly when the plan's ``rho`` is far from the flying graph's), and the
residual check of the rounds modes reports updates short of rounds.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["planned_jacobi_radius", "rounds_cap", "scenario_rho", "KAPPA"]

#: up to this many UAVs the radius is found by a dense symmetric eigensolver
_DENSE_UP_TO = 600


def planned_jacobi_radius(offsets, R: float, sigma: float, floor: float = 0.0) -> float:
    """Spectral radius of ``J = D^-1 A`` at the planned formation.

    Parameters
    ----------
    offsets : (n, 2) formation slots ``P_i`` (the target at the origin)
    R, sigma : range and decay of ``eqn:adj``
    floor : the least weight of a UAV's link to the target (``exp(-sigma)`` under
        ``graph.target_link = "broadcast"``, else 0)

    Returns
    -------
    rho : float in ``[0, 1]``: the Perron root of the nonnegative ``J``, computed as the
        largest eigenvalue of the similar symmetric ``D^-1/2 A D^-1/2``; 0 for one UAV.
    """
    P = np.ascontiguousarray(offsets, dtype=float)
    return _radius(P.tobytes(), P.shape[0], float(R), float(sigma), float(floor))


@functools.lru_cache(maxsize=32)
def _radius(key: bytes, n: int, R: float, sigma: float, floor: float) -> float:
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import eigsh
    from scipy.spatial import cKDTree

    P = np.frombuffer(key).reshape(n, 2)
    r_t = np.hypot(P[:, 0], P[:, 1])
    a_t = np.where(r_t <= R, np.exp(-sigma * r_t / R), 0.0)  # eqn:adj, the target's links
    a_t = np.maximum(a_t, floor)
    pairs = cKDTree(P).query_pairs(R, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    w = np.exp(-sigma * np.hypot(*(P[i] - P[j]).T) / R)
    d = a_t + np.bincount(i, w, n) + np.bincount(j, w, n)
    if w.size == 0:
        return 0.0
    ok = d > 0.0
    s = np.zeros(n)
    s[ok] = 1.0 / np.sqrt(d[ok])
    v = w * s[i] * s[j]
    S = coo_matrix((np.r_[v, v], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    if n <= _DENSE_UP_TO:
        return float(np.linalg.eigvalsh(S.toarray())[-1])
    return float(eigsh(S.tocsr(), k=1, which="LA", return_eigenvectors=False, tol=1e-12)[0])


def rounds_cap(m: int) -> float:
    """``1 / cosh(KAPPA / m)``: the largest interval ``[-rho, rho]`` that ``m`` rounds can
    usefully cover. On it the Chebyshev polynomial of degree ``m`` is at most
    ``1 / T_m(1 / rho) = 1 / cosh(KAPPA)`` (0.27); an eigenvalue ``1 - eps`` above it is
    damped by about ``exp(-m^2 eps / KAPPA)``, as ``m^2 / KAPPA`` Jacobi rounds would. A
    larger ``rho`` with few rounds would damp every eigenvalue less (``T_m(1 / rho)`` near 1)."""
    return float(1.0 / np.cosh(KAPPA / max(int(m), 1)))


#: how far the semi-iteration's interval reaches for ``m`` rounds (:func:`rounds_cap`)
KAPPA = 2.0


def scenario_rho(scenario) -> float:
    """The ``rho`` the ``"chebyshev"`` mode of ``scenario`` uses: its ``rho_bound``; when that
    is omitted, the smaller of :func:`planned_jacobi_radius` of its formation and graph and
    :func:`rounds_cap` of its ``rounds`` (clipped to ``[1e-3, 1 - 1e-12]``: the recurrence
    needs ``0 < rho < 1``)."""
    c = scenario.controller
    if c.rho_bound is not None:
        return float(c.rho_bound)
    g = scenario.graph
    floor = float(np.exp(-g.sigma)) if g.target_link == "broadcast" else 0.0
    rho = min(planned_jacobi_radius(scenario.formation.offsets, g.R, g.sigma, floor),
              rounds_cap(c.rounds))
    return float(min(max(rho, 1e-3), 1.0 - 1e-12))
