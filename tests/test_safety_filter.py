"""The safety filter (issue 31): the kernel's programme against scipy's general solver, its
constraints on random states (hypothesis), the slack when limits make safety infeasible,
the no-collision certificate on seeded starts, and validation."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import minimize

import encircle
from encircle.engine import layout as L
from encircle.engine.safety_filter import dense_filter, state_slack
from encircle.errors import ValidationError
from encircle.model.dynamics import UAVModel
from encircle.model.formation import Formation
from encircle.model.registry import pack_engine_params
from encircle.model.safety import Safety, SafetyWarning, auto_gamma
from encircle.measure.separation import pair_distances
from encircle.run.simulation import evaluate_rhs


def _setup(rng, n=4, spread=40.0, uav=None, safety=None):
    """A random state ``y (n, 6)``, its kinematics cache ``c``, a nominal input ``u`` and
    the packed parameters."""
    uav = uav or UAVModel()
    y = np.zeros((n, 6))
    y[:, :2] = rng.uniform(-spread, spread, (n, 2))
    y[:, 2] = rng.uniform(uav.v_min + 0.5, uav.v_max - 0.5, n)
    y[:, 3] = rng.uniform(-math.pi, math.pi, n)
    u = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-0.5, 0.5, n)])
    init = y[:, :4].copy()
    scen = encircle.Scenario(initial=init, uav=uav, formation=Formation(n=n, delta=200.0),
                             safety=safety or Safety(filter="cbf"))
    par = pack_engine_params(scen, L.SLOTS, 0.1)
    c = np.zeros((n, 6))
    c[:, 2], c[:, 3] = np.cos(y[:, 3]), np.sin(y[:, 3])
    c[:, 4], c[:, 5] = y[:, 2] * c[:, 2], y[:, 2] * c[:, 3]
    return y, c, u, par, scen


def _rows(y, i, par):
    """UAV i's half-planes G w >= b in w = [v', v phi'], transcribed from the model's
    docstring (S2, S3) in numpy, independently of the kernel."""
    d, g1, g2 = par[L.SF_DIST], par[L.SF_G1], par[L.SF_G2]
    v, ph = y[i, 2], y[i, 3]
    Rm = np.array([[np.cos(ph), -np.sin(ph)], [np.sin(ph), np.cos(ph)]])
    G, b = [], []
    for j in range(y.shape[0]):
        if j == i:
            continue
        p = y[i, :2] - y[j, :2]
        if p @ p > par[L.SF_RANGE] ** 2:
            continue
        vel = lambda k: y[k, 2] * np.array([np.cos(y[k, 3]), np.sin(y[k, 3])])  # noqa: E731
        vr = vel(i) - vel(j)
        h, hd = p @ p - d * d, 2 * p @ vr
        rhs = -2 * vr @ vr - (g1 + g2) * hd - g1 * g2 * h   # (S2): 2 p.(a_i - a_j) >= rhs
        G.append(2 * Rm.T @ p)                              # p.a_i = (R^T p).w
        b.append(rhs / 2)                                   # i's half
    return np.array(G).reshape(-1, 2), np.array(b)


def _box(y, i, par, u0):
    v = y[i, 2]
    k = par[L.SF_G1]
    lo = max(-par[L.MAXACC], -k * (v - par[L.VMIN]))
    hi = min(par[L.MAXACC], k * (par[L.VMAX] - v))
    wt = v * min(par[L.MAXTURN], max(abs(u0[1]), par[L.SF_TURN]))
    return (lo, hi), (-wt, wt)


def test_filter_matches_scipy_qp():
    """Each UAV's filtered input is the optimum of (S3), as SLSQP finds it, to 1e-8."""
    rng = np.random.default_rng(1)
    checked = 0
    for trial in range(120):
        uav = UAVModel(max_accel=float(rng.choice([math.inf, 20.0])),
                       max_turn_rate=float(rng.choice([math.inf, 3.0])))
        y, c, u, par, _ = _setup(rng, n=int(rng.integers(2, 6)), uav=uav)
        u0 = u.copy()
        out, acc = u.copy(), np.zeros_like(u)
        dense_filter(y, par, c, out, acc)
        slack = np.zeros(y.shape[0])
        state_slack(y, par, slack)
        for i in range(y.shape[0]):
            G, b = _rows(y, i, par)
            v = y[i, 2]
            w0 = np.array([u0[i, 0], v * u0[i, 1]])
            bx, by = _box(y, i, par, u0[i])
            cons = [{"type": "ineq", "fun": lambda w, G=G, b=b: G @ w - b,
                     "jac": lambda w, G=G: G}] if len(b) else []
            # start from a feasible point when there is one (SLSQP from w0 may stall)
            res = minimize(lambda w: np.sum((w - w0) ** 2), np.clip(w0, [bx[0], by[0]],
                           [bx[1], by[1]]), jac=lambda w: 2 * (w - w0), method="SLSQP",
                           bounds=[bx if np.isfinite(bx).all() else (None if bx[0] == -np.inf else bx[0], None if bx[1] == np.inf else bx[1]),
                                   by if np.isfinite(by).all() else (None, None)],
                           constraints=cons, options={"ftol": 1e-15, "maxiter": 500})
            feasible = res.success and (len(b) == 0 or (G @ res.x - b).min() > -1e-9)
            if not feasible:
                continue
            w = np.array([out[i, 0], v * out[i, 1]])
            assert np.allclose(w, res.x, rtol=0, atol=1e-8 * (1 + np.abs(res.x).max())), \
                (trial, i, w, res.x)
            checked += 1
    assert checked > 200


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 7),
       accel=st.sampled_from([math.inf, 30.0, 5.0]))
def test_filtered_inputs_meet_the_constraints(seed, n, accel):
    """At any state, the filtered input meets every pair row (S2, i's half) within the
    slack the filter reports, and the input limits."""
    rng = np.random.default_rng(seed)
    y, c, u, par, _ = _setup(rng, n=n, spread=30.0, uav=UAVModel(max_accel=accel))
    u0 = u.copy()
    acc = np.zeros_like(u)
    dense_filter(y, par, c, u, acc)
    slack = np.zeros(n)
    state_slack(y, par, slack)
    for i in range(n):
        G, b = _rows(y, i, par)
        w = np.array([u[i, 0], y[i, 2] * u[i, 1]])
        if len(b):
            norm = np.linalg.norm(G, axis=1)
            viol = ((b - G @ w) / norm).max()
            assert viol <= 1e-7 * (1 + np.abs(b / norm).max()) + (1 + 1e-5) * slack[i] + 1e-9 \
                or viol <= 2e-6 * (1 + slack[i]) + slack[i], (i, viol, slack[i])
        assert abs(u[i, 0]) <= accel + 1e-12
        (lo, hi), _ = _box(y, i, par, u0[i])
        assert lo - 1e-9 <= u[i, 0] <= hi + 1e-9


def test_slack_reported_when_limits_make_safety_infeasible():
    """A head-on pair closing fast with a small acceleration and turn limit cannot keep
    (S2): the slack is positive and the result says when."""
    uav = UAVModel(max_accel=0.5, max_turn_rate=0.05)
    init = np.array([[0.0, 0.0, 20.0, 0.0], [15.0, 3.0, 20.0, math.pi]])
    y = np.zeros((2, 6))
    y[:, :4] = init
    s = encircle.Scenario(initial=init, uav=uav, formation=Formation(n=2, delta=200.0),
                          safety=Safety(filter="cbf"))
    par = pack_engine_params(s, L.SLOTS, 0.1)
    out = np.zeros(2)
    state_slack(y, par, out)
    assert out.min() > 0.1
    # with no limits and a fast turn allowed the same state needs none
    s2 = encircle.Scenario(initial=init, formation=Formation(n=2, delta=200.0),
                           safety=Safety(filter="cbf", turn_budget=100.0))
    state_slack(y, pack_engine_params(s2, L.SLOTS, 0.1), out)
    assert out.max() == 0.0


def _w2_starts(count, seed, d):
    """Starts of examples/monte-carlo-1000.toml's distribution (positions uniform in a 300
    m square about the target at t = 0, speeds 5-10 m/s, headings uniform) whose pairs are
    at least 2 d apart."""
    rng = np.random.default_rng(seed)
    tgt = encircle.Scenario(initial=np.zeros((4, 4)) + [0, 0, 6, 0]).target.sample(
        np.zeros(1))[0][0]
    out = []
    while len(out) < count:
        xy = tgt + rng.uniform(-150, 150, (4, 2))
        i, j = np.triu_indices(4, 1)
        if np.hypot(*(xy[i] - xy[j]).T).min() < 2 * d:
            continue
        out.append(np.column_stack([xy, rng.uniform(5, 10, 4),
                                    rng.uniform(-math.pi, math.pi, 4)]))
    return out


def refined_min_distance(r, n):
    """The closest UAV pair over a run, between the samples too: on every sample interval
    where a pair's sampled distance is below 2 d, the positions' cubic Hermite interpolant
    (from the sampled positions and velocities ``v (cos phi, sin phi)``) on 64 points, an
    error O(h^4) against the true motion."""
    t, p = r.t, r.positions[:, :n]
    vel = r.speeds[:, :n, None] * np.stack([np.cos(r.headings[:, :n]),
                                            np.sin(r.headings[:, :n])], -1)
    d = pair_distances(p)
    best = d.min()
    i, j = np.triu_indices(n, 1)
    s = np.linspace(0, 1, 64)[:, None]
    h00, h10, h01, h11 = (2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2,
                          s**3 - s**2)
    for k, q in zip(*np.nonzero(d[:-1] < 20.0)):
        h = t[k + 1] - t[k]
        dp = p[:, i[q]] - p[:, j[q]]
        dv = vel[:, i[q]] - vel[:, j[q]]
        x = h00 * dp[k] + h10 * h * dv[k] + h01 * dp[k + 1] + h11 * h * dv[k + 1]
        best = min(best, np.hypot(x[:, 0], x[:, 1]).min())
    return best


def test_no_collision_certificate_on_seeded_w2_starts():
    """300 seeded starts of W2's distribution whose pairs start at least 2 d apart never
    come closer than d with the filter (to the integrator's tolerance) (tau = -0.1, the paper's gains, W2's tolerances,
    50 s, sampled every 0.02 s and refined between the samples); without it, many do
    (which keeps the test able to fail)."""
    d = 10.0
    starts = _w2_starts(300, 0, d)
    law = encircle.FractionalPower(tau=-0.1)
    plain = encircle.simulate_many([encircle.Scenario(initial=x, controller=law)
                                    for x in starts], t_end=50.0, rtol=1e-6, atol=1e-6,
                                   t_sample=0.1)
    near = sum(pair_distances(r.positions[:, :4]).min() < d for r in plain)
    assert near >= 30
    safe = encircle.simulate_many([encircle.Scenario(initial=x, controller=law,
                                                     safety=Safety(filter="cbf"))
                                   for x in starts], t_end=50.0, rtol=1e-6, atol=1e-6,
                                  t_sample=0.02)
    worst = min(refined_min_distance(r, 4) for r in safe)
    assert worst >= d * (1 - 1e-5), worst
    # the slack episodes (the turn budget binding in a crossing) are few and reported
    slack = {k for k, r in enumerate(safe) for e in r.events if e["event"] == "safety_slack"}
    assert len(slack) <= 0.05 * len(starts)


def test_validation_names_the_keys():
    init = np.array([[0.0, 0.0, 8.0, 0.0], [100.0, 0.0, 8.0, 0.0]])
    with pytest.raises(ValidationError, match="safety.filter"):
        Safety(filter="qp")
    with pytest.raises(ValidationError, match="safety.distance"):
        encircle.Scenario(initial=init, uav=UAVModel(safety_radius=0.0),
                          safety=Safety(filter="cbf"))
    with pytest.raises(ValidationError, match="safety.range"):
        encircle.Scenario(initial=init, safety=Safety(filter="cbf", range=1e4))
    with pytest.raises(ValidationError, match="safety.filter.*sample_period"):
        encircle.Scenario(initial=init, controller=encircle.FractionalPower(sample_period=0.1),
                          safety=Safety(filter="cbf"))
    with pytest.warns(SafetyWarning, match="safety.distance"):
        encircle.Scenario(initial=init, formation=Formation(n=2, delta=4.0),
                          safety=Safety(filter="cbf"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        encircle.Scenario(initial=init, formation=Formation(n=2, delta=4.0))  # no filter
    assert auto_gamma(25.0, 10.0) == pytest.approx(8 * 25 / 30)


def test_the_closest_slots_at_any_size():
    # every pair up to 64 slots, a k-d tree beyond: the same pair and distance as a plain
    # all-pairs search (the oracle), and a 16,384-slot lattice without its 2 GB of pairs
    from encircle.model.formation import closest_slots

    rng = np.random.default_rng(3)
    for n in (2, 5, 64, 65, 300):
        off = rng.uniform(-500.0, 500.0, (n, 2))
        d = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))
        d[np.diag_indices(n)] = np.inf
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        (a, b), gap = closest_slots(off)
        assert (a, b) == (min(i, j), max(i, j)) and gap == pytest.approx(d[i, j], rel=1e-12)
    assert closest_slots(np.zeros((1, 2))) is None
    big = Formation.lattice(16384, 120.0).offsets
    (a, b), gap = closest_slots(big)
    assert a < b and gap == pytest.approx(120.0, rel=1e-9)
    with pytest.warns(SafetyWarning, match="130 m"):
        Safety(filter="cbf", distance=130.0).check_with(
            UAVModel(), encircle.Graph(R=300.0), encircle.FractionalPower(), big)


def test_slack_events_in_the_result():
    """A run whose limits make the constraints infeasible says when, in its events."""
    init = np.array([[0.0, 0.0, 20.0, 0.0], [60.0, 3.0, 20.0, math.pi]])
    s = encircle.Scenario(initial=init, uav=UAVModel(max_accel=0.5, max_turn_rate=0.05),
                          formation=Formation(n=2, delta=200.0), safety=Safety(filter="cbf"))
    r = encircle.simulate(s, t_end=3.0, rtol=1e-6, atol=1e-6, t_sample=0.01)
    ev = [e for e in r.events if e["event"] == "safety_slack"]
    assert ev and ev[0]["slack"] > 0 and 0 < ev[0]["time"] <= ev[0]["until"]
    free = encircle.simulate(s.replace(**{"uav.max_accel": math.inf,
                                          "uav.max_turn_rate": math.inf}), t_end=3.0,
                             rtol=1e-6, atol=1e-6, t_sample=0.01)
    assert pair_distances(free.positions[:, :2]).min() >= 10.0 * (1 - 1e-6)


def test_both_paths_agree_on_56_uavs(tight_lattice):
    """The large-swarm path's filter (over its neighbour lists) gives the dense path's
    run on 56 UAVs started tight (12 m) on a lattice with scattered headings, where the
    filter acts."""
    init, form = tight_lattice
    n = len(init)
    rng = np.random.default_rng(4)
    s = encircle.Scenario(initial=init, formation=form,
                          controller=encircle.FractionalPower(tau=-0.1),
                          safety=Safety(filter="cbf", range=100.0))
    off = s.replace(**{"safety.filter": "none"})
    # the right-hand side: the same inputs on both paths (to the sparse solve's tolerance)
    acted = 0
    for k in range(4):
        y = init.copy()
        y[:, 3] = rng.uniform(-math.pi, math.pi, n)
        _, ud = evaluate_rhs(s, 0.0, y, path="dense")
        _, us = evaluate_rhs(s, 0.0, y, path="sparse")
        _, u0 = evaluate_rhs(off, 0.0, y, path="dense")
        acted += int(np.abs(ud - u0).max() > 1e-3)
        assert np.abs(ud - us).max() <= 1e-7 * (1 + np.abs(ud).max())
    assert acted >= 3
    # the runs: apart by the integration's tolerance only (their step sequences differ)
    kw = dict(t_end=6.0, rtol=1e-8, atol=1e-8, t_sample=0.05)
    dense = encircle.simulate(s, path="dense", **kw)
    sparse = encircle.simulate(s, path="sparse", **kw)
    plain = encircle.simulate(off, path="dense", **kw)
    assert np.abs(plain.positions - dense.positions).max() > 1.0  # the filter acted
    assert np.abs(dense.positions - sparse.positions).max() < 1e-2
    # started 12 m apart (< 2 d: no certificate), the filter still keeps them apart here
    assert refined_min_distance(dense, n) > refined_min_distance(plain, n)


def _bench_safety():
    """``benchmarks/bench_safety.py`` as a module (its crossing start and refined check)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_safety.py"
    spec = importlib.util.spec_from_file_location("bench_safety", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_certificate_on_a_crossing_lattice_on_the_large_swarm_path():
    """The lattice of examples/lattice-1024.toml with 64 UAVs, each started on another slot
    of its 240 m block (``bench_safety.py --lattice-crossing``'s start): every pair starts
    120 m apart, at least 2 d; without the filter the crossing paths bring pairs closer than
    d, with it (the large-swarm path forced at this n) none, between the samples too."""
    bench = _bench_safety()
    n, d = 64, 10.0
    _, s = bench.crossing_start(n)
    # the start: a permutation of the slots, each UAV elsewhere than its own slot
    p0 = s.target.sample(np.zeros(1))[0][0]
    rel = s.initial[:, :2] - p0
    on = np.abs(rel[:, None, :] - s.formation.offsets[None, :, :]).max(-1) < 1e-9
    assert (on.sum(axis=1) == 1).all() and (on.sum(axis=0) == 1).all()
    assert np.diag(on).sum() <= n // 10  # only a UAV alone in its block keeps its slot
    assert pair_distances(s.initial[None, :, :2]).min() >= 2 * d
    kw = dict(t_end=12.0, rtol=1e-6, atol=1e-6, t_sample=0.02, path="sparse")
    plain = encircle.simulate(s, **kw)
    safe = encircle.simulate(s.replace(**{"safety.filter": "cbf"}), **kw)
    assert plain.integrator["path"] == safe.integrator["path"] == "sparse"
    below = (pair_distances(plain.positions[:, :n]) < d).any(axis=0)
    assert below.sum() >= 3, below.sum()
    worst = refined_min_distance(safe, n)
    assert worst >= d * (1 - 1e-5), worst
    # the benchmark's k-d tree refinement gives the all-pairs one's answer on both runs
    for r in (plain, safe):
        assert bench.refined_closest(r, n, d)[0] == pytest.approx(refined_min_distance(r, n),
                                                                  rel=1e-12)


def _dense_slack(y, par, turn):
    """:func:`state_slack`'s programme over every other UAV (the dense loop it ran before
    its cell list): each UAV's least slack, through the kernel's own solver."""
    from encircle.engine.fleet import accel_of, bank_of, turn_of, v_max_of, v_min_of
    from encircle.engine.safety_filter import _least_slack, input_box, solve_qp
    from encircle.model.dynamics import turn_limit

    n = y.shape[0]
    c = np.column_stack([y[:, 2] * np.cos(y[:, 3]), y[:, 2] * np.sin(y[:, 3])])
    d, g1, g2, rng2 = par[L.SF_DIST], par[L.SF_G1], par[L.SF_G2], par[L.SF_RANGE] ** 2
    out = np.zeros(n)
    for i in range(n):
        v = y[i, 2]
        lo, hi, wt = input_box(v, v_min_of(par, i), v_max_of(par, i), accel_of(par, i),
                               turn_limit(v, turn_of(par, i), bank_of(par, i)), g1, turn[i],
                               par[L.SF_TURN])
        w0x = min(max(0.0, lo), hi)
        args = (w0x, 0.0, n - 1, i, y, c, 0, np.zeros((1, 1), np.int64), True,
                math.cos(y[i, 3]), math.sin(y[i, 3]), d * d, g1, g2, rng2, lo, hi, wt)
        if not solve_qp(*args, 0.0)[2]:
            out[i] = _least_slack(*args, None, None)
    return out


def test_state_slack_on_its_cell_list_is_the_dense_programme():
    """The slack on the cell list of the pairs within ``safety.range`` is the one over all
    pairs, bit for bit: pairs on either side of the range (1e-9 of it), close fast pairs
    that need a slack, and UAVs far from any other."""
    rng = np.random.default_rng(7)
    uav = UAVModel(max_accel=0.5, max_turn_rate=0.05)
    for trial in range(12):
        n = 80
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SafetyWarning)
            y, _, u, par, _ = _setup(rng, n=n, spread=300.0, uav=uav,
                                     safety=Safety(filter="cbf", range=60.0, gamma1=1.0,
                                                   gamma2=1.0))
        # head-on pairs at the range (just within, on it, just beyond), which the slow
        # gains make bind there, and close pairs
        for a in range(0, 20, 2):
            r = 60.0 * (1.0 + float(rng.choice([-1e-9, 0.0, 1e-9, -0.5])))
            ang = rng.uniform(-math.pi, math.pi)
            y[a + 1, :2] = y[a, :2] + r * np.array([math.cos(ang), math.sin(ang)])
            y[a, 3], y[a + 1, 3] = ang, ang + math.pi
        for a in range(20, 30, 2):  # head-on, 13 m apart: beyond the limits' reach
            ang = y[a, 3]
            y[a + 1, :2] = y[a, :2] + 13.0 * np.array([math.cos(ang), math.sin(ang)])
            y[a + 1, 3] = ang + math.pi
        y[30:, :2] *= 10.0  # most UAVs far from any other
        turn = u[:, 1].copy()
        out = np.zeros(n)
        state_slack(y, par, out, turn)
        ref = _dense_slack(y, par, turn)
        assert np.array_equal(out, ref), (trial, np.flatnonzero(out != ref))
        assert (out > 0).any()


def test_feasibility_passes_far_rows_as_the_full_test():
    """The kernel's feasibility test, which passes a pair row on the numerator of its
    right-hand side, answers as the full test over every row (:func:`_row`) at points
    ``w`` from 1e-3 to 1e3 m/s^2 and on states whose rows bind near ``-2 |w|``."""
    from encircle.engine.safety_filter import _feasible, _row

    rng = np.random.default_rng(11)
    nb = np.zeros((1, 1), np.int64)
    agree = {True: 0, False: 0}
    for trial in range(400):
        n = int(rng.integers(2, 5))
        y, c, _, par, _ = _setup(rng, n=n, spread=float(rng.choice([8.0, 15.0, 30.0])))
        d, g1, g2, rng2 = par[L.SF_DIST], par[L.SF_G1], par[L.SF_G2], par[L.SF_RANGE] ** 2
        for _ in range(10):
            s = 10.0 ** rng.uniform(-3, 3)
            wx, wy = rng.normal(0, s, 2)
            for i in range(n):
                ci, si = math.cos(y[i, 3]), math.sin(y[i, 3])
                args = (n - 1, i, y, c, 4, nb, True, ci, si, d * d, g1, g2, rng2, -50.0,
                        50.0, 30.0, 0.0, None, None)
                full = True
                for k in range(n + 3):
                    gx, gy, b, used = _row(k, *args)
                    if used and gx * wx + gy * wy < b - 1e-10 * (1.0 + abs(b)):
                        full = False
                got = _feasible(wx, wy, *args)
                assert got == full, (trial, i, wx, wy)
                agree[full] += 1
    assert min(agree.values()) > 500, agree
