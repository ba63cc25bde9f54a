"""Neighbour lists for large swarms: a cell list of side ``R + skin`` over the UAV positions,
fixed capacity per UAV with an overflow flag, and graph search (rooted-ness, components) on
the lists. Work and memory are O(n d) for d neighbours per UAV, instead of the dense
engine's O(n^2) pair loop.

The list is **full** (both directions): row ``i`` holds every UAV ``j != i`` within
``R + skin`` of UAV ``i`` at the last rebuild, so each UAV's row can be processed on its own,
in parallel, without write conflicts (each pair's term is evaluated from both ends; the term
is odd, so both ends agree exactly). The target is not in the lists: it is a single node,
checked against every UAV at every evaluation (O(n)).

Layout (one run)::

    nbr  : (n, cap) int32   neighbour indices, row i valid in [0, min(cnt[i], cap))
    cnt  : (n,) int64       true number of candidates of UAV i (> cap means overflow)
    wgt  : (n, cap) float   edge weights a_ij = exp(-sigma r_ij / R) at the current
                            positions (eqn:adj), 0 for candidates now beyond R
    tw   : (n,) float       target weights a_it (eqn:adj), or a floor beyond R (see below)

Skin and rebuild rule (as in particle codes, e.g. JAX-MD, HOOMD): candidates are collected
within ``R + skin``; weights are always computed from the current positions with the true
range ``R``, so the list is exact as long as no UAV has moved more than ``skin / 2`` since the
rebuild (two UAVs then close by at most ``skin``). :meth:`NeighbourList.update` checks that
and rebuilds when needed; ``skin = 0`` rebuilds at every call.

How UAVs beyond ``R`` learn about the target (``target_link``):

``"range"`` (default, the paper's: reading decision 4)
    ``a_it = exp(-sigma r_it / R)`` within ``R``, else 0. Theorem 1's spanning-tree condition
    then asks every UAV to reach the target through a chain of UAV links; in a large lattice
    only the UAVs near the centre see the target directly, everything else is relayed, and
    ``lambda_min(L_n + B_n)`` falls like 1 / (hops^2), so convergence (and the exact solve's
    conjugate-gradient iterations) slow down with the swarm's diameter.
``"broadcast"``
    UAVs beyond ``R`` receive the target's state from a broadcast (a ground station or a
    flooded message) and weight it ``a_it = floor`` (``target_floor > 0``). Every UAV is then a
    direct child of the target: the spanning-tree condition holds for any UAV graph, even a
    disconnected one, ``B_n`` is positive definite and ``lambda_min(L_n + B_n) >= floor``,
    so the exact solve's condition number is bounded independently of n. It changes the law
    (a UAV is pulled to its slot by the target term even when isolated): it is not the paper's
    system.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from encircle.errors import check_choice, check_int, check_real
from encircle.model.graph import edge_weight

__all__ = ["TARGET_LINKS", "NeighbourList", "cell_list", "build_lists", "edge_weights",
           "target_weights", "rooted_bfs", "components_bfs", "to_csr", "max_displacement"]

#: how UAVs beyond R learn about the target (module docstring)
TARGET_LINKS = ("range", "broadcast")

#: the widest swarm the cell grid takes (m): far beyond any position a scenario may hold
#: (``limits.POSITION_MAX``) and any state a run reaches before it diverges, far below the
#: spans whose cell counts overflow a 64-bit integer (a span is compared, so NaN fails too)
SPAN_MAX = 1e15


@njit(cache=True)
def cell_list(pos, side):
    """Sort UAVs into square cells of side ``>= side`` (a counting sort).

    Parameters
    ----------
    pos : array (n, >=2)
        Positions in columns 0, 1 (metres).
    side : float
        Minimal cell side (``R + skin``), ``> 0``.

    Returns
    -------
    order : (n,) int64
        UAV indices sorted by cell.
    start : (ncell + 1,) int64
        ``order[start[c]:start[c+1]]`` are the UAVs in cell ``c = cx + nx * cy``.
    cell : (n,) int64
        Cell of each UAV.
    nx, ny : int
        Grid shape.
    x0, y0, h : float
        Grid origin and the actual cell side (enlarged when the swarm is so spread out that
        the grid would have more than ``4 n + 64`` cells: memory stays O(n)).
    """
    n = pos.shape[0]
    x0, y0 = pos[0, 0], pos[0, 1]
    x1, y1 = x0, y0
    for i in range(1, n):
        x0 = min(x0, pos[i, 0])
        x1 = max(x1, pos[i, 0])
        y0 = min(y0, pos[i, 1])
        y1 = max(y1, pos[i, 1])
    if not (x1 - x0 < SPAN_MAX and y1 - y0 < SPAN_MAX):
        # a diverged state (a NaN, infinite or astronomically far position): the run stops
        # here and is flagged diverged (run.simulation catches ArithmeticError), never a
        # bogus grid size (an overflowing cell count was a negative array size)
        raise FloatingPointError("non-finite UAV position in the neighbour search")
    h = side
    lim = 4 * n + 64
    # the cell count in floating point: an integer product could overflow for a wide swarm
    while ((x1 - x0) / h + 1.0) * ((y1 - y0) / h + 1.0) > lim:
        h *= 1.5
    nx = int((x1 - x0) / h) + 1
    ny = int((y1 - y0) / h) + 1
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((pos[i, 0] - x0) / h), nx - 1)
        cy = min(int((pos[i, 1] - y0) / h), ny - 1)
        cell[i] = cx + nx * cy
        start[cell[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return order, start, cell, nx, ny, x0, y0, h


@njit(cache=True)
def build_lists(pos, cutoff, nbr, cnt):
    """Fill the full neighbour list of every UAV within ``cutoff`` (``R + skin``).

    Parameters
    ----------
    pos : array (n, >=2)
        Positions (metres) in columns 0, 1.
    cutoff : float
        Candidate radius in metres.
    nbr : (n, cap) int32 (or int64), out
        Neighbour indices; row ``i`` ascending by cell, valid up to ``min(cnt[i], cap)``.
    cnt : (n,) int64, out
        True candidate count of each UAV (counted past ``cap``).

    Returns
    -------
    int
        The largest count; ``> cap`` means overflow (the caller grows ``cap`` and rebuilds).
    """
    n = pos.shape[0]
    cap = nbr.shape[1]
    order, start, cell, nx, ny, x0, y0, h = cell_list(pos, cutoff)
    c2 = cutoff * cutoff
    for i in range(n):
        cx = cell[i] % nx
        cy = cell[i] // nx
        k = 0
        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
            for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = gx + nx * gy
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j != i:
                        dx = pos[i, 0] - pos[j, 0]
                        dy = pos[i, 1] - pos[j, 1]
                        if dx * dx + dy * dy <= c2:
                            if k < cap:
                                nbr[i, k] = j
                            k += 1
        cnt[i] = k
    mx = 0
    for i in range(n):
        mx = max(mx, cnt[i])
    return mx


@njit(cache=True)
def edge_weights(pos, nbr, cnt, R, sigma, wgt):
    """Weights ``wgt (n, cap)`` of the listed pairs at positions ``pos (n, >=2)`` (``eqn:adj``;
    0 for candidates beyond ``R``, and for the unused tail of each row)."""
    n = pos.shape[0]
    cap = nbr.shape[1]
    for i in range(n):
        m = min(cnt[i], cap)
        for k in range(m):
            j = nbr[i, k]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            wgt[i, k] = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
        for k in range(m, cap):
            wgt[i, k] = 0.0


@njit(cache=True)
def target_weights(pos, tx, ty, R, sigma, floor, tw):
    """Target weights ``tw (n,)`` (``eqn:adj``): ``exp(-sigma r / R)`` within ``R``, else
    ``floor`` (0: the paper's ``"range"`` link; ``> 0``: ``"broadcast"``)."""
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - tx
        dy = pos[i, 1] - ty
        w = edge_weight(np.sqrt(dx * dx + dy * dy), R, sigma)
        tw[i] = w if w > 0.0 else floor


@njit(cache=True)
def rooted_bfs(nbr, cnt, wgt, tw, rooted):
    """Which UAVs have a path to the target (Theorem 1's spanning-tree condition), by
    breadth-first search from the target over links of positive weight.

    Writes ``rooted (n+1,)`` int64: 1 where UAV ``i`` is rooted, and ``rooted[n] = 1`` (the
    target). Returns the number of rooted UAVs. O(n d).
    """
    n = tw.shape[0]
    cap = nbr.shape[1]
    queue = np.empty(n, dtype=np.int64)
    head, tail = 0, 0
    for i in range(n):
        if tw[i] > 0.0:
            rooted[i] = 1
            queue[tail] = i
            tail += 1
        else:
            rooted[i] = 0
    rooted[n] = 1
    while head < tail:
        i = queue[head]
        head += 1
        for k in range(min(cnt[i], cap)):
            j = nbr[i, k]
            if rooted[j] == 0 and wgt[i, k] > 0.0:
                rooted[j] = 1
                queue[tail] = j
                tail += 1
    return tail


@njit(cache=True)
def components_bfs(nbr, cnt, wgt, tw, labels):
    """Connected components of the (n+1)-node graph (UAVs, then the target as node ``n``).

    Writes ``labels (n+1,)`` int64, numbered in order of each component's smallest node (as
    :func:`encircle.model.graph.connected_components`). Returns the number of components.
    """
    n = tw.shape[0]
    cap = nbr.shape[1]
    for i in range(n + 1):
        labels[i] = -1
    queue = np.empty(n + 1, dtype=np.int64)
    nc = 0
    for s in range(n + 1):
        if labels[s] >= 0:
            continue
        labels[s] = nc
        queue[0] = s
        head, tail = 0, 1
        while head < tail:
            i = queue[head]
            head += 1
            if i == n:  # the target: its neighbours are the UAVs with tw > 0
                for j in range(n):
                    if tw[j] > 0.0 and labels[j] < 0:
                        labels[j] = nc
                        queue[tail] = j
                        tail += 1
                continue
            if tw[i] > 0.0 and labels[n] < 0:
                labels[n] = nc
                queue[tail] = n
                tail += 1
            for k in range(min(cnt[i], cap)):
                j = nbr[i, k]
                if labels[j] < 0 and wgt[i, k] > 0.0:
                    labels[j] = nc
                    queue[tail] = j
                    tail += 1
        nc += 1
    return nc


@njit(cache=True)
def max_displacement(pos, ref):
    """Largest distance any UAV moved between ``ref (n, 2)`` and ``pos (n, >=2)``."""
    m = 0.0
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - ref[i, 0]
        dy = pos[i, 1] - ref[i, 1]
        m = max(m, dx * dx + dy * dy)
    return np.sqrt(m)


def to_csr(nbr, cnt, wgt, tw):
    """The weighted adjacency of the (n+1)-node graph as a ``scipy.sparse.csr_matrix``
    ``(n+1, n+1)`` (UAVs, then the target; zero weights dropped)."""
    import scipy.sparse as sp

    n, cap = nbr.shape
    m = np.minimum(cnt, cap)
    rows = np.repeat(np.arange(n), m)
    mask = np.arange(cap)[None, :] < m[:, None]
    cols = nbr[mask]
    vals = wgt[mask]
    ti = np.flatnonzero(tw > 0)
    rows = np.concatenate([rows, ti, np.full(ti.size, n)])
    cols = np.concatenate([cols, np.full(ti.size, n), ti])
    vals = np.concatenate([vals, tw[ti], tw[ti]])
    keep = vals > 0
    A = sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n + 1, n + 1))
    return A


class NeighbourList:
    """Cell-list neighbour list of one run, with skin, rebuild rule and capacity growth.

    Parameters
    ----------
    n : int
        Number of UAVs, ``>= 1``.
    R : float
        Communication range in metres, ``> 0`` (``eqn:adj``).
    sigma : float
        Link decay rate, ``>= 0`` (``eqn:adj``).
    skin : float
        Extra candidate radius in metres, ``>= 0``; rebuild when a UAV has moved more than
        ``skin / 2`` since the last rebuild (0: rebuild at every :meth:`update`).
    capacity : int
        Initial slots per UAV, ``>= 1``; grown (x1.5 past the largest count) on overflow.
    target_link : {"range", "broadcast"}
        How UAVs beyond ``R`` learn about the target (module docstring).
    target_floor : float
        Target weight beyond ``R`` under ``"broadcast"``, ``> 0`` (default ``exp(-sigma)``,
        the weight at ``r = R``); ignored under ``"range"``.

    Attributes
    ----------
    nbr : (n, cap) int32
    cnt : (n,) int64
    wgt : (n, cap) float
    tw : (n,) float
    rebuilds : int
        Number of rebuilds so far.
    """

    def __init__(self, n: int, R: float, sigma: float, skin: float = 0.0, capacity: int = 32,
                 target_link: str = "range", target_floor: float | None = None):
        self.n = check_int("n", n, ge=1)
        self.R = check_real("graph.R", R, gt=0)
        self.sigma = check_real("graph.sigma", sigma, ge=0)
        self.skin = check_real("skin", skin, ge=0)
        cap = check_int("capacity", capacity, ge=1)
        self.target_link = check_choice("target_link", target_link, TARGET_LINKS)
        if self.target_link == "broadcast":
            fl = np.exp(-self.sigma) if target_floor is None else target_floor
            self.floor = check_real("target_floor", fl, gt=0)
        else:
            self.floor = 0.0
        self.nbr = np.zeros((self.n, cap), dtype=np.int32)
        self.cnt = np.zeros(self.n, dtype=np.int64)
        self.wgt = np.zeros((self.n, cap))
        self.tw = np.zeros(self.n)
        self.ref = np.full((self.n, 2), np.inf)
        self.rebuilds = 0

    @property
    def capacity(self) -> int:
        """Slots per UAV."""
        return self.nbr.shape[1]

    def rebuild(self, pos) -> None:
        """Rebuild the candidate lists at positions ``pos (n, >=2)``, growing capacity until
        nothing overflows."""
        pos = np.ascontiguousarray(pos[:, :2], dtype=float)
        cut = self.R + self.skin
        while True:
            mx = build_lists(pos, cut, self.nbr, self.cnt)
            if mx <= self.capacity:
                break
            cap = int(1.5 * mx) + 1
            self.nbr = np.zeros((self.n, cap), dtype=np.int32)
            self.wgt = np.zeros((self.n, cap))
        self.ref[:] = pos
        self.rebuilds += 1

    def needs_rebuild(self, pos) -> bool:
        """Whether some UAV moved more than ``skin / 2`` since the last rebuild."""
        if self.skin == 0.0 or not np.all(np.isfinite(self.ref)):
            return True
        return max_displacement(pos, self.ref) > 0.5 * self.skin

    def update(self, pos, target_xy) -> None:
        """Rebuild if needed, then the weights at ``pos (n, >=2)`` and target ``(2,)``."""
        if self.needs_rebuild(pos):
            self.rebuild(pos)
        edge_weights(pos, self.nbr, self.cnt, self.R, self.sigma, self.wgt)
        target_weights(pos, float(target_xy[0]), float(target_xy[1]), self.R, self.sigma,
                       self.floor, self.tw)

    def rooted(self) -> np.ndarray:
        """Rooted flags ``(n+1,)`` int64 at the last :meth:`update` (see :func:`rooted_bfs`)."""
        out = np.zeros(self.n + 1, dtype=np.int64)
        rooted_bfs(self.nbr, self.cnt, self.wgt, self.tw, out)
        return out

    def components(self) -> np.ndarray:
        """Component labels ``(n+1,)`` at the last :meth:`update` (see :func:`components_bfs`)."""
        out = np.zeros(self.n + 1, dtype=np.int64)
        components_bfs(self.nbr, self.cnt, self.wgt, self.tw, out)
        return out

    def adjacency(self):
        """Sparse weighted adjacency ``(n+1, n+1)`` at the last :meth:`update`."""
        return to_csr(self.nbr, self.cnt, self.wgt, self.tw)
