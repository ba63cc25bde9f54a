"""Large-swarm kernels against the dense engine and independent oracles: neighbour lists,
the sparse control law (all neighbour-acceleration modes), CG residuals, sparse lambda_2,
ring and lattice formations, the m-round mode."""

import networkx as nx
import numpy as np
import pytest
from numba import njit

import encircle
from encircle.model.laws import FractionalPower
from encircle.engine import layout as L
from encircle.engine.neighbours import NeighbourList
from encircle.numerics.preconditioner import build_two_level
from encircle.engine.rhs import control_law, kinematics, target_at, work_arrays
from encircle.engine.sparse_law import (
    MODE_EXACT,
    MODE_PREVIOUS,
    MODE_ROUNDS,
    MODE_TARGET,
    cg_solve,
    edge_list,
    edge_matvec,
    new_work,
    sparse_control_law,
)
from encircle.model.graph import laplacian, weights
from encircle.run.simulation import _pack_params
from encircle.model.targets import tabulate

NOPRE = np.zeros((0, 0))  # Jacobi alone
NOAGG = np.zeros(0, dtype=np.int64)
MODES = {"exact": MODE_EXACT, "previous": MODE_PREVIOUS, "target": MODE_TARGET}


def random_scenario(rng, n, spread, tau, mode="exact"):
    """n UAVs scattered over a square of side ``spread`` around the target's start: wide
    spreads give disconnected and partly rooted graphs."""
    xy = rng.uniform(-spread / 2, spread / 2, (n, 2))
    init = np.column_stack([xy, rng.uniform(6, 24, n), rng.uniform(-np.pi, np.pi, n)])
    return encircle.Scenario(initial=init, formation=encircle.Formation(n=n, delta=80.0),
                             controller=encircle.Controller(tau=tau, neighbour_accel=mode))


def dense(s, t, y, acc_mem):
    """The engine's dense control law at state ``y (n, NSTATE)``."""
    n = s.n
    par = _pack_params(s, 0.01)
    model = (par, s.controller.pack(), np.ascontiguousarray(s.formation.offsets),
             tabulate(s.target, t + 0.1, 0.01), np.zeros((1, n, 3)))
    work = work_arrays(n)
    work[2][:] = acc_mem
    kinematics(y, work[7])
    control_law(t, y, model, work, s.controller.code())
    return work[0], work[1], work[4], work[8], par


def sparse(s, y, tgt, par, acc_mem, mode, skin=0.0, cap=4, m=1, tol=1e-13, guess=None,
           parallel=False):
    n = s.n
    nl = NeighbourList(n, s.graph.R, s.graph.sigma, skin=skin, capacity=cap)
    nl.rebuild(y)
    lp = s.controller.pack()
    u, acc = np.zeros((n, 2)), np.zeros((n, 2))
    rooted = np.zeros(n + 1, dtype=np.int64)
    g = np.zeros((n, 2)) if guess is None else guess.copy()
    its, rel = sparse_control_law(y, par, np.ascontiguousarray(s.formation.offsets), tgt,
                                  s.controller.code(), lp, nl.nbr, nl.cnt, s.graph.R,
                                  s.graph.sigma, 0.0,
                                  mode, acc_mem, g, tol, 10 * n + 100, m, u, acc, rooted, nl.wgt,
                                  nl.tw, np.zeros(n), new_work(n), NOAGG, NOPRE, 0, parallel)
    return u, acc, rooted, its, rel, nl


CASES = [(n, spread, tau, mode) for n, spread in [(1, 200), (4, 300), (9, 900), (16, 1500),
                                                   (33, 2500), (64, 1800), (64, 5000)]
         for tau, mode in [(-0.1, "exact"), (0.0, "previous"), (0.2, "target"), (-0.2, "exact")]]


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("n,spread,tau,mode", CASES)
def test_sparse_law_equals_dense(n, spread, tau, mode, parallel):
    rng = np.random.default_rng(1000 * n + spread + int(10 * tau))
    s = random_scenario(rng, n, spread, tau, mode)
    y = np.zeros((n, L.NSTATE))
    y[:, :4] = s.initial
    acc_mem = rng.normal(0, 2, (n, 2))
    t = float(rng.uniform(0, 20))
    u0, a0, r0, tgt, par = dense(s, t, y, acc_mem)
    u1, a1, r1, its, rel, nl = sparse(s, y, tgt, par, acc_mem, MODES[mode], skin=25.0,
                                      parallel=parallel)
    np.testing.assert_array_equal(r1, r0)
    # 1e-10 of the inputs' scale (random states ask for |p''| up to ~1e3 m/s^2, where the dense
    # elimination's own rounding is ~1e-13 relative)
    scale = max(1.0, np.abs(a0).max())
    np.testing.assert_allclose(u1, u0, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(a1, a0, rtol=0, atol=1e-10 * scale)
    if mode == "exact":
        assert rel <= 1e-13


def test_random_cases_cover_disconnected_and_partly_rooted_graphs():
    kinds = set()
    for n, spread, tau, mode in CASES:
        rng = np.random.default_rng(1000 * n + spread + int(10 * tau))
        s = random_scenario(rng, n, spread, tau, mode)
        _, _, r, _, _, nl = sparse(s, np.column_stack([s.initial, np.zeros((n, 2))]),
                                   np.zeros(6), _pack_params(s, 0.01), np.zeros((n, 2)),
                                   MODE_TARGET)
        kinds.add("partly rooted" if 0 < r[:-1].sum() < n else
                  "all rooted" if r[:-1].all() else "none rooted")
        kinds.add(f"components>{2 if nl.components().max() >= 2 else 1}")
    assert {"partly rooted", "all rooted", "none rooted", "components>2"} <= kinds


def test_neighbour_lists_match_brute_force_and_grow_capacity():
    rng = np.random.default_rng(3)
    pos = np.vstack([rng.uniform(-800, 800, (300, 2)), rng.normal(0, 20, (40, 2))])  # a dense clump
    nl = NeighbourList(pos.shape[0], R=150.0, sigma=5.0, skin=0.0, capacity=2)
    nl.update(pos, (0.0, 0.0))
    assert nl.capacity >= nl.cnt.max()  # grew past the clump's ~40 neighbours
    A_dense = weights(np.vstack([pos, [[0.0, 0.0]]]), 150.0, 5.0)
    A = nl.adjacency().toarray()
    np.testing.assert_allclose(A, A_dense, rtol=0, atol=1e-15)
    labels = nl.components()
    Gx = nx.from_numpy_array(A_dense)
    comps = list(nx.connected_components(Gx))
    assert labels.max() + 1 == len(comps)
    for comp in comps:
        assert len({labels[k] for k in comp}) == 1
    root = nx.node_connected_component(Gx, pos.shape[0])
    np.testing.assert_array_equal(nl.rooted()[:-1], [int(k in root) for k in range(pos.shape[0])])


def test_skin_rebuild_rule_keeps_lists_exact():
    rng = np.random.default_rng(4)
    pos = rng.uniform(-1000, 1000, (200, 2))
    nl = NeighbourList(200, R=200.0, sigma=10.0, skin=40.0, capacity=8)
    nl.update(pos, (0.0, 0.0))
    builds = nl.rebuilds
    for k in range(30):
        pos = pos + rng.uniform(-3, 3, pos.shape)  # < skin / 2 per few steps
        nl.update(pos, (0.0, 0.0))
        A_dense = weights(np.vstack([pos, [[0.0, 0.0]]]), 200.0, 10.0)
        np.testing.assert_allclose(nl.adjacency().toarray(), A_dense, rtol=0, atol=1e-15)
    assert builds < nl.rebuilds < 31  # rebuilt sometimes, not every step


def _random_lists(rng, n, spread):
    """A random swarm's state, its neighbour lists (no skin), rooted flags and dense
    adjacency ``(n+1, n+1)``."""
    s = random_scenario(rng, n, spread, -0.1)
    y = np.column_stack([s.initial, np.zeros((n, 2))])
    nl = NeighbourList(n, s.graph.R, s.graph.sigma)
    nl.update(y, (0.0, 0.0))
    return y, nl, nl.rooted(), nl.adjacency().toarray()


@njit(cache=False)
def _lists_product(nbr, cnt, wgt, wsum, rooted, p, q):
    """``q = [(L_n + B_n) kron I2] p`` row by row from the full lists (the engine's product
    before the edge list), ``q_i = p_i`` on unrooted rows; returns ``(p . q)`` per column."""
    n = p.shape[0]
    cap = nbr.shape[1]
    sx, sy = 0.0, 0.0
    for i in range(n):
        if rooted[i] == 1:
            ax, ay = wsum[i] * p[i, 0], wsum[i] * p[i, 1]
            for k in range(min(cnt[i], cap)):
                w = wgt[i, k]
                if w > 0.0:
                    j = nbr[i, k]
                    ax -= w * p[j, 0]
                    ay -= w * p[j, 1]
            q[i, 0] = ax
            q[i, 1] = ay
        else:
            q[i, 0] = p[i, 0]
            q[i, 1] = p[i, 1]
        sx += p[i, 0] * q[i, 0]
        sy += p[i, 1] * q[i, 1]
    return sx, sy


@pytest.mark.parametrize("two_level", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_cg_meets_its_tolerance_and_matches_a_direct_solve(seed, two_level):
    rng = np.random.default_rng(seed)
    n = 150
    y, nl, rooted, A = _random_lists(rng, n, 1600)
    G = np.diag(A[:n].sum(axis=1)) - A[:n, :n]
    b = rng.normal(0, 1, (n, 2)) * rooted[:n, None]
    agg, Lc, bw = NOAGG, NOPRE, 0
    if two_level:
        agg = np.zeros(n, dtype=np.int64)
        buf = np.zeros(16 * n)
        m, bw = build_two_level(y, rooted, nl.nbr, nl.cnt, nl.wgt, A[:n].sum(axis=1), 300.0, agg,
                                buf)
        assert m > 1 and bw >= 1
        Lc = buf[: m * (bw + 1)].reshape(m, bw + 1)
        # the band holds the Cholesky factor of the aggregated matrix P^T G P
        F = np.zeros((m, m))
        for r in range(m):
            for c in range(max(0, r - bw), r + 1):
                F[r, c] = Lc[r, c - r + bw]
        P = np.zeros((n, m))
        P[agg >= 0, agg[agg >= 0]] = 1.0
        np.testing.assert_allclose(F @ F.T, P.T @ G @ P, atol=1e-12)
        np.testing.assert_allclose(F, np.linalg.cholesky(P.T @ G @ P), atol=1e-12)
        # no room for the band: the caller falls back to Jacobi
        assert build_two_level(y, rooted, nl.nbr, nl.cnt, nl.wgt, A[:n].sum(axis=1), 300.0,
                               agg.copy(), np.zeros(m * (bw + 1) - 1))[0] == -1
    for tol in (1e-4, 1e-8, 1e-12):
        x = rng.normal(0, 1, (n, 2))  # any start, unrooted rows are reset to 0
        its, rel = cg_solve(nl.nbr, nl.cnt, nl.wgt, A[:n].sum(axis=1), rooted, b, x, tol, 1000,
                            new_work(n), agg, Lc, bw)
        Gr = np.where(rooted[:n, None] == 1, G, np.eye(n))
        true = np.linalg.norm(b - Gr @ x, axis=0) / np.linalg.norm(b, axis=0)
        assert true.max() <= tol and rel == pytest.approx(true.max(), rel=0.05)
        assert 0 < its < 1000
    np.testing.assert_allclose(x, np.linalg.solve(Gr, b), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(x[rooted[:n] == 0], 0.0)
    # a warm start from the solution needs no iteration
    its2, _ = cg_solve(nl.nbr, nl.cnt, nl.wgt, A[:n].sum(axis=1), rooted, b, x.copy(), 1e-8,
                       1000, new_work(n), agg, Lc, bw)
    assert its2 == 0


@pytest.mark.parametrize("seed", range(3))
def test_edge_list_product_equals_the_lists_product_and_the_dense_matrix(seed):
    # the solve's product from each edge once (edge_list/edge_matvec) against the product
    # from the full lists (the engine's before) and against the dense matrix, on partly
    # rooted graphs
    rng = np.random.default_rng(seed)
    n = 120
    _, nl, rooted, A = _random_lists(rng, n, 2500)
    assert 0 < rooted[:n].sum() < n  # some UAVs have no path to the target
    wsum = A[:n].sum(axis=1)
    G = np.where(rooted[:n, None] == 1, np.diag(wsum) - A[:n, :n], np.eye(n))
    p = rng.normal(0, 1, (n, 2))
    q1, q2 = np.zeros((n, 2)), np.zeros((n, 2))
    s1 = _lists_product(nl.nbr, nl.cnt, nl.wgt, wsum, rooted, p, q1)
    start, ej, ew = edge_list(nl.nbr, nl.cnt, nl.wgt, rooted)
    assert ej.shape[0] == np.count_nonzero(np.triu(A[:n, :n] * rooted[:n, None], 1))
    s2 = edge_matvec(start, ej, ew, wsum, rooted, p, q2)
    np.testing.assert_allclose(q2, G @ p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s1, s2, rtol=1e-12)


def _rotate(p, a):
    c, s = np.cos(a), np.sin(a)
    return p @ np.array([[c, s], [-s, c]])


def _same_set(a, b, tol=1e-9):
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return np.all(d.min(axis=1) < tol) and np.all(d.min(axis=0) < tol)


@pytest.mark.parametrize("n", [6, 12, 18, 30, 36, 60])
def test_lattice_full_shells_are_six_fold_symmetric(n):
    off = encircle.Formation.lattice(n, 120.0).offsets
    assert off.shape == (n, 2)
    assert _same_set(_rotate(off, np.pi / 3), off)
    assert _same_set(off * [1, -1], off)  # mirror in the x axis
    np.testing.assert_allclose(off.sum(axis=0), 0.0, atol=1e-9)


@pytest.mark.parametrize("n", [1, 7, 50, 500])
def test_lattice_geometry(n):
    off = encircle.Formation.lattice(n, 120.0).offsets
    assert off.shape == (n, 2) and len(np.unique(np.round(off, 6), axis=0)) == n
    r = np.hypot(off[:, 0], off[:, 1])
    assert r.min() == pytest.approx(120.0)  # the centre slot stays free for the target
    if n > 1:
        d = np.linalg.norm(off[:, None] - off[None], axis=-1) + 1e9 * np.eye(n)
        np.testing.assert_allclose(d.min(axis=1), 120.0, rtol=1e-12)  # nearest = spacing
    # the n slots closest to the centre: no lattice point skipped inside the disc
    i, j = np.meshgrid(np.arange(-40, 41), np.arange(-40, 41))
    allr = 120.0 * np.sqrt(i * i + i * j + j * j).ravel()
    assert np.sum((allr > 0) & (allr < r.max() - 1e-6)) < n <= np.sum((allr > 0) & (allr <= r.max() + 1e-6))


@pytest.mark.parametrize("n,spacing", [(6, 100.0), (40, 100.0), (200, 50.0)])
def test_rings_geometry(n, spacing):
    f = encircle.Formation.rings(n, spacing)
    off = f.offsets
    assert off.shape == (n, 2)
    r = np.hypot(off[:, 0], off[:, 1])
    k = np.rint(r / spacing)
    np.testing.assert_allclose(r, k * spacing, rtol=1e-12)  # radii spacing, 2 spacing, ...
    for ring in np.unique(k)[:-1]:  # full rings: floor(2 pi r / s) evenly spaced slots
        on = off[k == ring]
        assert len(on) == int(np.floor(2 * np.pi * ring + 1e-9))
        assert _same_set(_rotate(on, 2 * np.pi / len(on)), on)
    d = np.linalg.norm(off[:, None] - off[None], axis=-1) + 1e9 * np.eye(n)
    assert d.min() >= 0.95 * spacing
    assert np.diff(k).min() >= 0  # filled from the inside out


def _lattice_positions(n, jitter, seed, spacing=120.0):
    rng = np.random.default_rng(seed)
    off = encircle.Formation.lattice(n, spacing).offsets + rng.uniform(-jitter, jitter, (n, 2))
    return np.vstack([off, [[0.0, 0.0]]])


@pytest.mark.parametrize("n,jitter,R", [(3, 30, 300.0), (30, 30, 300.0), (200, 40, 300.0),
                                        (120, 50, 150.0)])
def test_sparse_lambda2_equals_dense_and_networkx(n, jitter, R):
    from encircle.engine.connectivity import lambda2_fiedler, lambda2_positions

    pos = _lattice_positions(n, jitter, n)
    A = weights(pos, R, 10.0)
    ev, vec = np.linalg.eigh(laplacian(A))
    lam, f = lambda2_positions(pos, R, 10.0, method="sparse")
    assert lam == pytest.approx(ev[1], rel=1e-9, abs=1e-14)
    if ev[1] > 1e-12:  # connected: networkx agrees, and the Fiedler vector is dense's
        Gx = nx.from_numpy_array(A)
        lam_nx = nx.algebraic_connectivity(Gx, weight="weight", method="tracemin_lu", tol=1e-12)
        assert lam == pytest.approx(lam_nx, rel=1e-6)
        if ev[2] - ev[1] > 1e-6 * ev[1]:
            np.testing.assert_allclose(abs(f @ vec[:, 1]), 1.0, atol=1e-8)
    else:
        assert lam == 0.0
    lam_d, _ = lambda2_fiedler(weights(pos, R, 10.0), method="dense")
    assert lam_d == pytest.approx(ev[1], rel=1e-9, abs=1e-14)


def test_lambda2_series_matches_the_engines_dense_lambda2():
    from encircle.engine.connectivity import lambda2_series

    r = encircle.simulate(encircle.paper_scenario("B", -0.1), t_end=20.0, t_sample=0.5)
    idx, lam = lambda2_series(r.positions, 300.0, 10.0, every=4, method="sparse")
    np.testing.assert_array_equal(idx, np.arange(0, r.t.size, 4))
    np.testing.assert_allclose(lam, r.lambda2[idx], rtol=1e-9, atol=1e-13)


def test_m_rounds_approach_the_exact_solve_monotonically():
    rng = np.random.default_rng(11)
    n = 40
    s = random_scenario(rng, n, 500, -0.1)
    y = np.column_stack([s.initial, np.zeros((n, 2))])
    par = _pack_params(s, 0.01)
    tgt = np.array([0.0, 0.0, 10.0, 0.0, 0.3, -0.2])
    mem = rng.normal(0, 3, (n, 2))
    _, exact, r_ex, _, _, _ = sparse(s, y, tgt, par, mem, MODE_EXACT, tol=1e-14)
    assert r_ex[:-1].all()  # a compact swarm: all rooted, so the fixed point is the exact one
    errs = []
    for m in (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 4096):
        _, a, _, _, _, _ = sparse(s, y, tgt, par, mem, MODE_ROUNDS, m=m)
        errs.append(np.abs(a - exact).max())
    assert all(e1 < e0 for e0, e1 in zip(errs, errs[1:]))  # strictly decreasing
    assert errs[-1] < 1e-9 * errs[0]  # converged to the exact solve (rho(J) < 1)
    # one round from the memory is the "previous" mode
    _, prev, _, _, _, _ = sparse(s, y, tgt, par, mem, MODE_PREVIOUS)
    _, one, _, _, _, _ = sparse(s, y, tgt, par, mem, MODE_ROUNDS, m=1)
    np.testing.assert_array_equal(one, prev)


def _numpy_exact_law(y, offsets, tgt, R, sigma, floor, tau, k1, k2):
    """Plain numpy transcription of eqn:controllerCJ with the exact solve (NOTES.md decision
    3), a target weight ``floor`` beyond R, no limits: the test oracle for "broadcast"."""
    n = y.shape[0]
    a1, a2 = 2 * tau + 1, (2 * tau + 1) / (tau + 1)
    sig = lambda x, a: np.sign(x) * np.abs(x) ** a  # noqa: E731
    p = y[:, :2]
    v = y[:, 2:3] * np.column_stack([np.cos(y[:, 3]), np.sin(y[:, 3])])
    ph = p - offsets
    A = weights(p, R, sigma)
    rt = np.hypot(*(p - tgt[:2]).T)
    b = np.where(rt <= R, np.exp(-sigma * rt / R), floor)
    c = -(A[:, :, None] * (k1 * sig(ph[:, None] - ph[None], a1)
                           + k2 * sig(v[:, None] - v[None], a2))).sum(axis=1)
    c -= b[:, None] * (k1 * sig(ph - tgt[:2], a1) + k2 * sig(v - tgt[2:4], a2))
    G = np.diag(A.sum(axis=1) + b) - A
    acc = np.linalg.solve(G, b[:, None] * tgt[4:6] + c)
    cs, sn = np.cos(y[:, 3]), np.sin(y[:, 3])
    return np.column_stack([cs * acc[:, 0] + sn * acc[:, 1],
                            (-sn * acc[:, 0] + cs * acc[:, 1]) / y[:, 2]])


def test_broadcast_target_link_roots_everyone_and_matches_a_numpy_oracle():
    rng = np.random.default_rng(5)
    n = 50
    s = random_scenario(rng, n, 4000, -0.1)  # scattered: many UAVs far from the target
    y = np.column_stack([s.initial, np.zeros((n, 2))])
    par = _pack_params(s, 0.01)
    par[L.VMIN], par[L.VMAX] = 0.0, np.inf  # no speed bound: the oracle has none
    tgt = np.array([30.0, -20.0, 10.0, 1.0, 0.2, -0.4])
    nl = NeighbourList(n, s.graph.R, s.graph.sigma, target_link="broadcast")
    nl.rebuild(y)
    assert nl.floor == pytest.approx(np.exp(-10.0))
    off = np.ascontiguousarray(s.formation.offsets)
    u, acc = np.zeros((n, 2)), np.zeros((n, 2))
    rooted = np.zeros(n + 1, dtype=np.int64)
    lp = FractionalPower(tau=-0.1, k1=1.0, k2=1.6).pack()
    its, rel = sparse_control_law(y, par, off, tgt, FractionalPower.code(), lp, nl.nbr, nl.cnt,
                                  300.0, 10.0,
                                  nl.floor, MODE_EXACT, np.zeros((n, 2)), np.zeros((n, 2)), 1e-13,
                                  1000, 1, u, acc, rooted, nl.wgt, nl.tw, np.zeros(n),
                                  new_work(n), NOAGG, NOPRE, 0)
    assert rooted.all() and rel <= 1e-13
    paper = sparse(s, y, tgt, _pack_params(s, 0.01), np.zeros((n, 2)), MODE_EXACT)[2]
    assert not paper[:-1].all()  # under the paper's link, some are not rooted
    want = _numpy_exact_law(y, off, tgt, 300.0, 10.0, nl.floor, -0.1, 1.0, 1.6)
    np.testing.assert_allclose(u, want, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- in the engine
@pytest.mark.parametrize("seed", range(6))
def test_engine_sparse_path_equals_dense_path(seed):
    """The engine's two paths (:mod:`encircle.engine.swarm`) give the same right-hand side,
    with disconnected and partly rooted graphs among the cases."""
    from encircle.run.simulation import evaluate_rhs

    rng = np.random.default_rng(500 + seed)
    n = int(rng.integers(8, 65))
    s = random_scenario(rng, n, float(rng.uniform(300, 1500)), float(rng.uniform(-0.3, 0.3)))
    s = s.replace(solve_tol=1e-14)
    d1, u1 = evaluate_rhs(s, 1.0, s.initial, path="dense")
    d2, u2 = evaluate_rhs(s, 1.0, s.initial, path="sparse")
    np.testing.assert_allclose(u2, u1, rtol=0, atol=1e-10 * max(1.0, np.abs(u1).max()))
    np.testing.assert_array_equal(d1[:, :2], d2[:, :2])


def test_engine_runs_a_large_lattice_and_records_the_solve():
    n = 100
    rng = np.random.default_rng(3)
    form = encircle.Formation.lattice(n, 120.0)
    init = np.column_stack([form.offsets + rng.uniform(-30, 30, (n, 2)), rng.uniform(8, 12, n),
                            rng.uniform(-0.3, 0.3, n)])
    s = encircle.Scenario(initial=init, formation=form,
                          controller=encircle.Controller(tau=-0.1, solve_tol=1e-12))
    r = encircle.simulate(s, t_end=1.0, method="rk4", dt=0.01, t_sample=0.5)
    info = r.integrator
    assert info["path"] == "sparse" and info["cg_products"] > 0 and info["solve_tol"] == 1e-12
    assert np.all(np.isfinite(r.lambda2))
    # lambda_2 from the sparse eigensolver equals a dense eigendecomposition of the samples
    for k in range(len(r.t)):
        L_ = laplacian(weights(r.positions[k], s.graph.R, s.graph.sigma))
        assert r.lambda2[k] == pytest.approx(np.linalg.eigvalsh(L_)[1], rel=1e-8, abs=1e-12)
    # the same run on the dense path
    from encircle.engine import swarm

    orig = swarm.use_sparse
    try:
        swarm.use_sparse = lambda n: False
        dense_r = encircle.simulate(s, t_end=1.0, method="rk4", dt=0.01, t_sample=0.5)
    finally:
        swarm.use_sparse = orig
    assert "path" not in dense_r.integrator
    np.testing.assert_allclose(dense_r.positions, r.positions, atol=1e-8)


def test_rounds_mode_approaches_exact_in_the_dense_engine():
    s = encircle.paper_scenario("A", 0.0)
    errs = []
    for m in (1, 2, 8, 64):
        sm = s.replace(neighbour_accel="rounds", rounds=m)
        rs = encircle.simulate(sm, t_end=0.0 + 5.0, method="rk4", dt=0.01, t_sample=5.0)
        ex = encircle.simulate(s, t_end=5.0, method="rk4", dt=0.01, t_sample=5.0)
        errs.append(np.abs(rs.positions[-1] - ex.positions[-1]).max())
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.01 * errs[0], errs


def test_cell_grid_of_a_very_wide_swarm_is_bounded_not_overflowed():
    """A swarm spread over 1e12 m (a state just before divergence): the grid's cell count
    is computed in floating point, so it stays within 4 n + 64 cells; an integer product of
    the cell counts overflowed here and was a negative array size."""
    from encircle.engine.neighbours import cell_list

    pos = np.array([[0.0, 0.0], [1e12, 1e12], [5.0, 5.0], [-1e12, 3e11]])
    order, start, cell, nx_, ny_, x0, y0, h = cell_list(pos, 330.0)
    assert 0 < nx_ * ny_ <= 4 * pos.shape[0] + 64
    assert sorted(order) == [0, 1, 2, 3] and start[-1] == pos.shape[0]
    with pytest.raises(FloatingPointError):  # past any scenario's span: diverged
        cell_list(np.array([[0.0, 0.0], [1e300, 0.0]]), 330.0)


def test_a_list_that_overflows_mid_run_reruns_to_the_run_with_room_from_the_start(monkeypatch):
    """80 UAVs gathering from 1.8 km onto one polygon: their lists, sized for the spread
    start, overflow mid-run. The run stops there and is rerun with room (before, it went on
    with truncated one-sided lists, diverged and failed inside the compiled loop); the rerun
    equals a run given that room from the start, bit for bit."""
    from encircle.run import simulation

    rng = np.random.default_rng(3)
    n = 80
    xy = rng.uniform(-900, 900, (n, 2))
    init = np.column_stack([xy, rng.uniform(8, 10, n), rng.uniform(-np.pi, np.pi, n)])
    s = encircle.paper_scenario("A", tau=-0.1).replace(initial=init,
                                                        formation=encircle.Formation(n=n))
    orig = simulation._list_capacity
    sized = []
    monkeypatch.setattr(simulation, "_list_capacity",
                        lambda y0, par: sized.append(orig(y0, par)) or sized[-1])
    with pytest.warns(encircle.errors.ConnectivityWarning):
        res = encircle.simulate(s, t_end=16.0, path="sparse")
    cap = res.integrator["neighbour_capacity"]
    assert not res.integrator["diverged"] and np.isfinite(res.positions).all()
    assert cap > sized[0]  # the lists grew: the case under test
    monkeypatch.setattr(simulation, "_list_capacity", lambda y0, par: cap)
    with pytest.warns(encircle.errors.ConnectivityWarning):
        ref = encircle.simulate(s, t_end=16.0, path="sparse")
    assert ref.integrator["neighbour_capacity"] == cap
    np.testing.assert_array_equal(res.positions, ref.positions)
