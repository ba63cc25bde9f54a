"""The decentralised rounds modes (issue 28 item 6): m Jacobi rounds ("rounds") and m rounds
of Chebyshev semi-iteration ("chebyshev") of neighbour messages, on the dense and the
large-swarm paths.

Oracles nobody here wrote: ``np.linalg.solve`` of the neighbour-acceleration system (the
fixed point both modes must reach as the rounds grow), the closed form of the semi-iteration's
error ``T_m(J / rho) / T_m(1 / rho) e_0`` (Golub & Varga 1961; numpy's Chebyshev polynomials),
and ``np.linalg.eigvals`` for the planned formation's spectral radius. The two paths are
compared with each other at 56 UAVs (the dense path's largest), ideal and under messages
and faults.
"""

import numpy as np
import pytest
from numpy.polynomial import chebyshev as C

import encircle
from encircle.engine.neighbours import NeighbourList
from encircle.engine.rhs import sweep_accelerations
from encircle.engine.sparse_law import (
    MODE_CHEBYSHEV,
    MODE_ROUNDS,
    chebyshev_rounds,
    jacobi_rounds,
    rounds_residual,
)
from encircle.model.comm import Comm
from encircle.model.faults import Fault, Faults
from encircle.model.formation import Formation
from encircle.model.graph import weights
from encircle.model.integrator import RK4
from encircle.model.rounds_bound import planned_jacobi_radius, scenario_rho

R, SIGMA = 300.0, 10.0


def system(n, seed, spacing=120.0, jitter=30.0):
    """A lattice swarm near its slots (every UAV rooted): positions, the weights as the
    dense law holds them ``W (n+1, n+1)`` (target last), random consensus terms ``c (n, 6)``,
    a target state, and the system ``G x = b`` in numpy."""
    rng = np.random.default_rng(seed)
    p = Formation.lattice(n, spacing).offsets + rng.uniform(-jitter, jitter, (n, 2))
    W = weights(np.vstack([p, [[0.0, 0.0]]]), R, SIGMA)
    c = np.zeros((n, 6))
    c[:, :2] = rng.normal(0.0, 1.0, (n, 2))
    tgt = np.array([0.0, 0.0, 10.0, 0.0, 0.3, -0.2])
    A, bt = W[:n, :n], W[:n, n]
    G = np.diag(A.sum(axis=1) + bt) - A
    b = bt[:, None] * tgt[4:6] + c[:, :2]
    return p, W, c, tgt, G, b


def dense_rounds(W, c, tgt, x0, mode, m, rho):
    n = x0.shape[0]
    acc, G = np.zeros((n, 2)), np.zeros((n, n))
    sweep_accelerations(n, W, c, tgt, x0.copy(), G, acc, mode, m, rho)
    return acc


def lists(p):
    """Neighbour lists of positions ``p (n, 2)`` with their weights (``eqn:adj``, numpy) and
    the degrees ``d_i``."""
    n = p.shape[0]
    nl = NeighbourList(n, R, SIGMA, capacity=64)
    nl.rebuild(np.column_stack([p, np.zeros((n, 2))]))
    assert nl.cnt.max() <= nl.nbr.shape[1]
    for i in range(n):
        js = nl.nbr[i, :nl.cnt[i]]
        r = np.hypot(*(p[js] - p[i]).T)
        nl.wgt[i, :nl.cnt[i]] = np.where(r <= R, np.exp(-SIGMA * r / R), 0.0)
    rt = np.hypot(p[:, 0], p[:, 1])
    nl.tw[:] = np.where(rt <= R, np.exp(-SIGMA * rt / R), 0.0)
    return nl, nl.wgt.sum(axis=1) + nl.tw


def sparse_rounds(p, b, x0, mode, m, rho):
    n = p.shape[0]
    nl, wsum = lists(p)
    x, tmp = np.zeros((n, 2)), np.zeros((n, 2))
    if mode == MODE_ROUNDS:
        jacobi_rounds(nl.nbr, nl.cnt, nl.wgt, wsum, b, x0, m, x, tmp)
    else:
        chebyshev_rounds(nl.nbr, nl.cnt, nl.wgt, wsum, b, x0, m, rho, x, tmp)
    return x, nl, wsum


def jacobi_radius(G):
    D = np.diag(G)
    J = (np.diag(D) - G) / D[:, None]
    return float(np.max(np.abs(np.linalg.eigvals(J)))), J


@pytest.mark.parametrize("path", ["dense", "sparse"])
@pytest.mark.parametrize("mode", [MODE_ROUNDS, MODE_CHEBYSHEV])
def test_each_rounds_mode_converges_to_the_numpy_solve(path, mode):
    n = 48
    p, W, c, tgt, G, b = system(n, 1)
    exact = np.linalg.solve(G, b)
    rho, _ = jacobi_radius(G)
    x0 = np.random.default_rng(2).normal(0.0, 3.0, (n, 2))
    errs = []
    ms = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 4096)
    for m in ms:
        if path == "dense":
            x = dense_rounds(W, c, tgt, x0, mode, m, rho)
        else:
            x = sparse_rounds(p, b, x0, mode, m, rho)[0]
        errs.append(np.abs(x - exact).max())
    e0 = np.abs(x0 - exact).max()
    assert errs[0] < e0
    assert errs[-1] < 1e-9 * e0  # the rounds reach the fixed point: the exact solve
    if mode == MODE_ROUNDS:  # Jacobi's error never grows in the max-norm (||J||_inf <= 1)
        assert all(e1 <= e0_ for e0_, e1 in zip(errs, errs[1:]))
    else:  # Chebyshev: every doubling of the rounds gains, down to rounding
        assert all(e1 < e0_ for e0_, e1 in zip(errs, errs[1:]) if e0_ > 1e-12 * e0)


def test_chebyshev_beats_jacobi_by_the_square_root():
    """The rounds to shrink the error a thousandfold: Jacobi needs about ln(1e3) / (1 - rho),
    Chebyshev about ln(2e3) / sqrt(2 (1 - rho)) (Golub & Varga's rate)."""
    n = 200
    p, W, c, tgt, G, b = system(n, 3)
    exact = np.linalg.solve(G, b)
    rho, _ = jacobi_radius(G)
    x0 = np.zeros((n, 2))
    e0 = np.abs(x0 - exact).max()

    m_cheb = next(m for m in range(1, 20000)
                  if np.abs(sparse_rounds(p, b, x0, MODE_CHEBYSHEV, m, rho)[0]
                            - exact).max() < 1e-3 * e0)
    # Jacobi's, by bisection on m (its error decreases monotonically)
    lo, hi = 1, 20000
    while lo < hi:
        mid = (lo + hi) // 2
        x = sparse_rounds(p, b, x0, MODE_ROUNDS, mid, rho)[0]
        lo, hi = (mid + 1, hi) if np.abs(x - exact).max() >= 1e-3 * e0 else (lo, mid)
    m_jac = lo
    gap = 1.0 - rho
    assert m_cheb <= 1.5 * np.log(2e3) / np.sqrt(2.0 * gap)
    assert m_jac >= 0.3 * np.log(1e3) / gap
    assert m_jac > 5 * m_cheb


@pytest.mark.parametrize("path", ["dense", "sparse"])
@pytest.mark.parametrize("rho_scale", [1.0, 0.9, 1.0005])
def test_chebyshev_error_is_the_chebyshev_polynomial_of_J(path, rho_scale):
    """After m rounds the error is ``T_m(J / rho) / T_m(1 / rho) e_0`` exactly (the
    semi-iteration's closed form), with the true radius, an underestimate and an
    overestimate alike."""
    n = 30
    p, W, c, tgt, G, b = system(n, 4)
    exact = np.linalg.solve(G, b)
    rho_true, J = jacobi_radius(G)
    rho = min(rho_true * rho_scale, 0.999999)
    x0 = np.random.default_rng(5).normal(0.0, 1.0, (n, 2))
    for m in (1, 2, 3, 7, 20):
        coef = np.zeros(m + 1)
        coef[m] = 1.0
        # T_m(J / rho) by the three-term recurrence on matrices (numpy's chebval)
        Tm = _cheb_matrix(J / rho, m)
        want = exact + Tm @ (x0 - exact) / C.chebval(1.0 / rho, coef)
        if path == "dense":
            x = dense_rounds(W, c, tgt, x0, MODE_CHEBYSHEV, m, rho)
        else:
            x = sparse_rounds(p, b, x0, MODE_CHEBYSHEV, m, rho)[0]
        np.testing.assert_allclose(x, want, rtol=0, atol=1e-10)


def _cheb_matrix(X, m):
    """``T_m(X)`` of a square matrix by ``T_(k+1) = 2 X T_k - T_(k-1)``."""
    I = np.eye(X.shape[0])
    if m == 0:
        return I
    a, b = I, X
    for _ in range(m - 1):
        a, b = b, 2.0 * X @ b - a
    return b


def test_rounds_residual_is_the_numpy_residual():
    n = 40
    p, W, c, tgt, G, b = system(n, 6)
    x = np.random.default_rng(7).normal(0.0, 1.0, (n, 2))
    nl, wsum = lists(p)
    rooted = np.ones(n + 1, dtype=np.int64)
    r = b - G @ x
    want = max(np.linalg.norm(r[:, 0]) / np.linalg.norm(b[:, 0]),
               np.linalg.norm(r[:, 1]) / np.linalg.norm(b[:, 1]))
    assert rounds_residual(nl.nbr, nl.cnt, nl.wgt, wsum, b, rooted, x) == pytest.approx(
        want, rel=1e-12)
    from encircle.engine.rhs import rounds_residual as dense_residual

    assert dense_residual(n, W, c, tgt, rooted, x) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("scale", [1e-6, 1.0])
def test_the_residual_is_measured_against_at_least_the_floors_demand(scale):
    # near formation b tends to 0 and so does the residual of warm-started rounds, not their
    # ratio: rounds_floor (m/s^2) is the least demand the residual is taken against,
    # ||r|| / max(||b||, floor ||d||) per column, d the rows' weight sums
    n, floor = 40, 0.1
    p, W, c, tgt, G, b = system(n, 6)
    x = np.random.default_rng(7).normal(0.0, 1.0, (n, 2))
    b, c, tgt = scale * b, scale * c, scale * tgt
    x = scale * x
    nl, wsum = lists(p)
    rooted = np.ones(n + 1, dtype=np.int64)
    r = b - G @ x
    d = np.linalg.norm(np.diag(G))  # G = D - A: its diagonal is the row sums d_i
    want = max(np.linalg.norm(r[:, k]) / max(np.linalg.norm(b[:, k]), floor * d)
               for k in range(2))
    assert rounds_residual(nl.nbr, nl.cnt, nl.wgt, wsum, b, rooted, x, floor) == pytest.approx(
        want, rel=1e-12)
    from encircle.engine.rhs import rounds_residual as dense_residual

    assert dense_residual(n, W, c, tgt, rooted, x, floor) == pytest.approx(want, rel=1e-12)
    plain = rounds_residual(nl.nbr, nl.cnt, nl.wgt, wsum, b, rooted, x)
    if scale < 1e-3:  # a tiny demand: the floor governs, the ratio itself is scale-free
        assert want < 1e-3 * plain
    else:  # a demand above the floor's: the relative residual unchanged
        assert want == pytest.approx(plain, rel=1e-12)


@pytest.mark.parametrize("n", [7, 64, 700])
def test_planned_radius_is_numpys(n):
    off = Formation.lattice(n, 120.0).offsets
    W = weights(np.vstack([off, [[0.0, 0.0]]]), R, SIGMA)
    d = W[:n].sum(axis=1)
    want = np.max(np.abs(np.linalg.eigvals(W[:n, :n] / d[:, None])))
    assert planned_jacobi_radius(off, R, SIGMA) == pytest.approx(want, rel=1e-9)
    # under a broadcast target every UAV hears it at least at exp(-sigma)
    fl = np.exp(-SIGMA)
    bt = np.maximum(W[:n, n], fl)
    d = W[:n, :n].sum(axis=1) + bt
    want = np.max(np.abs(np.linalg.eigvals(W[:n, :n] / d[:, None])))
    assert planned_jacobi_radius(off, R, SIGMA, fl) == pytest.approx(want, rel=1e-9)


# --------------------------------------------------------------------------- in the engine
def swarm(n=56, seed=0, **kw):
    rng = np.random.default_rng(seed)
    form = Formation.lattice(n, 120.0)
    init = np.column_stack([form.offsets + rng.uniform(-30, 30, (n, 2)), rng.uniform(8, 12, n),
                            rng.uniform(-0.3, 0.3, n)])
    s = encircle.Scenario(initial=init, formation=form, graph=encircle.Graph(R=R, sigma=SIGMA),
                          controller=encircle.Controller(tau=-0.1, k1=1.0, k2=1.6,
                                                         solve_tol=1e-14))
    return s.replace(**kw) if kw else s


def test_the_bound_of_a_scenario():
    s = swarm(neighbour_accel="chebyshev", rounds=64)
    rho = planned_jacobi_radius(s.formation.offsets, R, SIGMA)
    assert 1 / np.cosh(2 / 64) > rho  # 64 rounds reach the planned radius
    assert scenario_rho(s) == pytest.approx(rho, rel=1e-12)
    # 4 rounds cannot: the interval is what they can damp, T_4(1 / rho) = cosh(2)
    rho4 = scenario_rho(s.replace(rounds=4))
    assert rho4 < rho
    assert C.chebval(1 / rho4, [0, 0, 0, 0, 1]) == pytest.approx(np.cosh(2.0), rel=1e-12)
    assert scenario_rho(s.replace(rho_bound=0.9)) == 0.9
    with pytest.raises(ValueError, match="rho_bound"):
        s.replace(rho_bound=1.0)
    with pytest.raises(ValueError, match="rounds_tol"):
        s.replace(rounds_tol=0.0)


FAULTS = Faults(faults=(Fault(uav=5, t=0.6, kind="silent"), Fault(uav=11, t=1.0, kind="drop"),
                        Fault(uav=2, t=1.4, kind="stuck")))
CASES = {
    "chebyshev": dict(neighbour_accel="chebyshev", rounds=6),
    "chebyshev, own bound": dict(neighbour_accel="chebyshev", rounds=5, rho_bound=0.9),
    "rounds": dict(neighbour_accel="rounds", rounds=6),
    "chebyshev, faults": dict(neighbour_accel="chebyshev", rounds=6, faults=FAULTS),
    "chebyshev, messages": dict(neighbour_accel="chebyshev", rounds=6,
                                comm=Comm(period=0.1, latency=0.2, loss=0.2, seed=3)),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_both_paths_fly_the_rounds_modes_alike_at_56_uavs(case):
    s = swarm(**CASES[case])
    d, p = [encircle.simulate(s, t_end=2.0, method=RK4(dt=0.01), t_sample=0.25, path=q)
            for q in ("dense", "sparse")]
    assert p.integrator["path"] == "sparse"
    np.testing.assert_allclose(p.positions, d.positions, rtol=0, atol=1e-8)
    np.testing.assert_allclose(p.inputs, d.inputs, rtol=0, atol=1e-7)
    assert p.integrator["rounds_short"] == d.integrator["rounds_short"]
    assert p.events == d.events


def test_too_few_rounds_are_detected_and_counted_on_both_paths():
    s = swarm(neighbour_accel="chebyshev")
    out = {}
    for m in (1, 64):
        for q in ("dense", "sparse"):
            r = encircle.simulate(s.replace(rounds=m), t_end=1.0, method=RK4(dt=0.01),
                                  t_sample=0.5, path=q)
            out[m, q] = r.integrator
    for q in ("dense", "sparse"):
        assert out[1, q]["rounds_short"] > 0.5 * out[1, q]["rhs_evaluations"]
        assert out[1, q]["rounds_short"] == out[1, "dense"]["rounds_short"]
        assert out[64, q]["rounds_short"] == 0
        assert out[1, q]["rounds_tol"] == 1e-2
        assert out[1, q]["rounds_floor"] == 0.5
    exact = encircle.simulate(s.replace(neighbour_accel="exact"), t_end=1.0,
                              method=RK4(dt=0.01), t_sample=0.5)
    assert "rounds_short" not in exact.integrator


@pytest.mark.parametrize("mode", ["rounds", "chebyshev"])
def test_each_rounds_mode_flies_as_the_exact_mode_as_rounds_grow(mode):
    s = swarm(n=80)  # the large-swarm path
    ex = encircle.simulate(s, t_end=3.0, method=RK4(dt=0.01), t_sample=3.0)
    errs = []
    for m in (1, 4, 16, 64, 256, 1024):
        r = encircle.simulate(s.replace(neighbour_accel=mode, rounds=m), t_end=3.0,
                              method=RK4(dt=0.01), t_sample=3.0)
        assert r.integrator["path"] == "sparse"
        errs.append(np.abs(r.positions[-1] - ex.positions[-1]).max())
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-3 * errs[0], errs  # 1e-3 m of 4 m
