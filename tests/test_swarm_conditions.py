"""Real conditions on the large-swarm path (issue 28): messages, faults with re-slotting,
output feedback and wind on neighbour lists, against the dense path.

The oracle is the dense path (all pairs, elimination), which an independent reimplementation
confirmed for these conditions: the same 56-UAV scenario, forced onto each path
(``simulate(path=...)``), must fly the same to 1e-8 m under each condition and in
combination. RK4 is the integrator of the comparisons: its steps are the same on both paths,
so what is compared is the law; the adaptive method's step choices turn rounding into
differences of its tolerance's size, compared at that size. The kernels of the path's own
(the reverse slots, the search for a path to the target on the directed graph of what each
UAV hears, the newest delivered message) are checked against plain numpy and Python.
"""

import tracemalloc

import numpy as np
import pytest

import encircle
from encircle.engine.neighbours import build_lists
from encircle.engine.swarm_conditions import heard_rooted, newest_delivered, reverse_slots
from encircle.model.comm import Comm, delivered
from encircle.model.faults import Fault, Faults, reslot_shape
from encircle.model.formation import Formation
from encircle.model.integrator import RK4, Adaptive
from encircle.model.wind import Wind

N = 56  # the dense path's largest swarm (encircle.model.limits.DENSE_MAX_N)
COMM = Comm(period=0.1, latency=0.2, jitter=0.1, loss=0.2, seed=3)
FAULTS = (Fault(uav=5, t=0.6, kind="silent"), Fault(uav=11, t=1.0, kind="drop"),
          Fault(uav=2, t=1.4, kind="stuck"), Fault(uav=40, t=1.9, kind="drop"))


def swarm(n=N, form=None, seed=0, **kw):
    """``n`` UAVs around the slots of a lattice (or ``form``), 120 m apart, R = 300 m: each
    UAV has 10-20 links, the outer ones reach the target only through others."""
    rng = np.random.default_rng(seed)
    form = Formation.lattice(n, 120.0) if form is None else form
    init = np.column_stack([form.offsets + rng.uniform(-30, 30, (n, 2)), rng.uniform(8, 12, n),
                            rng.uniform(-0.3, 0.3, n)])
    s = encircle.Scenario(initial=init, formation=form, graph=encircle.Graph(R=300.0, sigma=10.0),
                          controller=encircle.Controller(tau=-0.1, k1=1.0, k2=1.6,
                                                         solve_tol=1e-14))
    return s.replace(**kw) if kw else s


CASES = {
    "messages held": dict(comm=COMM),
    "messages extrapolated": dict(comm=Comm(**{**COMM.values(), "hold": "extrapolate"})),
    "messages, 70 % lost": dict(comm=Comm(period=0.1, latency=0.1, loss=0.7, seed=5)),
    "every message lost": dict(comm=Comm(period=0.1, loss=1.0)),
    "faults": dict(faults=Faults(faults=FAULTS)),
    "faults, lattice re-slotted": dict(faults=Faults(faults=FAULTS, reslot="redistribute")),
    "observer in the loop": dict(observer="linear", speed_source="observer"),
    "observer, noisy": dict(observer="fractional", speed_source="observer",
                            noise=encircle.MeasurementNoise(position_std=0.5, heading_std=0.01,
                                                            seed=2)),
    "wind and gusts": dict(wind=Wind(velocity=(3.0, -2.0), gust_std=1.0, seed=1)),
    "faults, previous mode": dict(faults=Faults(faults=FAULTS), neighbour_accel="previous"),
    "faults, 3 rounds": dict(faults=Faults(faults=FAULTS), neighbour_accel="rounds", rounds=3),
    "messages, target mode": dict(comm=COMM, neighbour_accel="target"),
    "messages and faults": dict(comm=COMM, faults=Faults(faults=FAULTS, reslot="redistribute")),
    "everything": dict(comm=COMM, faults=Faults(faults=FAULTS, reslot="redistribute"),
                       observer="linear", speed_source="observer",
                       wind=Wind(velocity=(2.0, 1.0), gust_std=0.5)),
    "everything, held inputs": dict(comm=COMM, faults=Faults(faults=FAULTS),
                                    observer="linear", speed_source="observer",
                                    wind=Wind(velocity=(2.0, 1.0)), sample_period=0.05),
}


def both(s, t_end=3.0, method=None, t_sample=0.25):
    method = method or RK4(dt=0.01)
    return [encircle.simulate(s, t_end=t_end, method=method, t_sample=t_sample, path=p)
            for p in ("dense", "sparse")]


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_large_swarm_path_flies_as_the_dense_path(case):
    s = swarm(**CASES[case])
    d, p = both(s)
    assert "path" not in d.integrator and p.integrator["path"] == "sparse"
    assert p.integrator["list_rebuilds"] > 1  # the inboxes moved across rebuilt lists
    np.testing.assert_allclose(p.positions, d.positions, rtol=0, atol=1e-8)
    np.testing.assert_allclose(p.speeds, d.speeds, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p.inputs, d.inputs, rtol=0, atol=1e-7)
    if d.speed_estimates is not None:
        np.testing.assert_allclose(p.speed_estimates, d.speed_estimates, rtol=0, atol=1e-9)
    # lambda_2 of the UAVs still flying: the sparse eigensolver against the dense one
    np.testing.assert_allclose(p.lambda2, d.lambda2, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(p.formation_error), np.isnan(d.formation_error))
    assert p.events == d.events  # faults, and each UAV's lost and regained path
    if s.comm.active:
        assert p.integrator["inbox_misses"] == 0


def test_adaptive_method_agrees_to_its_tolerance():
    s = swarm(**CASES["everything"])
    m = Adaptive(rtol=1e-11, atol=1e-11)
    d, p = both(s, method=m)
    np.testing.assert_allclose(p.positions, d.positions, rtol=0, atol=1e-5)
    assert p.events == d.events
    # the steps end at every fault, broadcast and inbox read on both paths
    assert abs(p.integrator["steps"] - d.integrator["steps"]) < 0.05 * d.integrator["steps"]


def test_rings_re_slot_ring_by_ring_on_both_paths():
    form = Formation.rings(N, 120.0)
    assert reslot_shape(form.offsets) == "rings"
    faults = Faults(faults=(Fault(uav=3, t=0.5), Fault(uav=20, t=1.0)), reslot="redistribute")
    s = swarm(form=form, faults=faults, comm=COMM)
    d, p = both(s)
    np.testing.assert_allclose(p.positions, d.positions, rtol=0, atol=1e-8)
    # the dropped UAVs' rings close up evenly; every other slot stays
    off = faults.offsets_over_time(form.offsets)[-1][1]
    r0 = np.hypot(*form.offsets.T)
    moved = np.flatnonzero(np.any(off != form.offsets, axis=1))
    assert set(np.round(r0[moved], 6)) <= {np.round(r0[2], 6), np.round(r0[19], 6)}
    for i in (2, 19):
        ring = np.flatnonzero(np.isclose(r0, r0[i]))
        ring = ring[~np.isin(ring, [2, 19])]
        a = np.sort(np.mod(np.arctan2(off[ring, 1], off[ring, 0]), 2 * np.pi))
        np.testing.assert_allclose(np.diff(np.r_[a, a[0] + 2 * np.pi]), 2 * np.pi / len(ring),
                                   atol=1e-9)
        np.testing.assert_allclose(np.hypot(*off[ring].T), r0[i], rtol=1e-12)


@pytest.mark.parametrize("n", [7, 30, 200])
def test_lattice_re_slot_keeps_the_lattice_of_the_survivors(n):
    form = Formation.lattice(n, 50.0)
    assert reslot_shape(form.offsets) == "lattice"
    rng = np.random.default_rng(n)
    drop = rng.choice(n, size=max(1, n // 5), replace=False)
    faults = Faults(faults=tuple(Fault(uav=int(i) + 1, t=float(k)) for k, i in enumerate(drop)),
                    reslot="redistribute")
    alive = np.ones(n, dtype=bool)
    cur = form.offsets.copy()
    for (k, t, idx, new), i in zip(faults.reslot_steps(form.offsets), drop):
        alive[i] = False
        assert np.all(alive[idx]) and len(set(idx.tolist())) == idx.size
        # a chain: the first mover takes the hole, each next one the slot the one before
        # left, every move one spacing
        if idx.size:
            np.testing.assert_array_equal(new[0], cur[i])
            np.testing.assert_array_equal(new[1:], cur[idx[:-1]])
            np.testing.assert_allclose(np.hypot(*(new - cur[idx]).T), 50.0, rtol=1e-12)
        cur[idx] = new
        # the survivors hold the slots of the lattice of one UAV fewer, each once
        want = Formation.lattice(int(alive.sum()), 50.0).offsets
        got = cur[alive]
        key = lambda a: np.lexsort(np.round(a, 6).T)  # noqa: E731
        np.testing.assert_allclose(got[key(got)], want[key(want)], atol=1e-9)


def test_polygon_re_slot_is_unchanged():
    # the paper's polygon: the survivors take the regular (n-1)-gon (tests/test_faults.py)
    form = Formation.regular(8)
    assert reslot_shape(form.offsets) == "polygon"
    assert reslot_shape(Formation.lattice(6, 80.0).offsets) == "polygon"  # one circle
    faults = Faults(faults=(Fault(uav=3, t=1.0),), reslot="redistribute")
    from encircle.model.faults import redistribute

    ((k, t, idx, new),) = faults.reslot_steps(form.offsets)
    np.testing.assert_array_equal(idx, [0, 1, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(new, redistribute(form.offsets[idx]))


# ----------------------------------------------------------------------- the path's kernels
def _lists(rng, n, spread, R):
    pos = rng.uniform(0, spread, (n, 2))
    nbr = np.zeros((n, n), dtype=np.int32)
    cnt = np.zeros(n, dtype=np.int64)
    build_lists(pos, R, nbr, cnt)
    return pos, nbr, cnt


@pytest.mark.parametrize("seed", range(4))
def test_reverse_slots_and_the_directed_search_match_numpy(seed):
    rng = np.random.default_rng(seed)
    n = 80
    pos, nbr, cnt = _lists(rng, n, 1500.0, 300.0)
    rev = np.zeros_like(nbr)
    reverse_slots(nbr, cnt, rev)
    for i in range(n):
        for k in range(cnt[i]):
            j = nbr[i, k]
            assert nbr[j, rev[i, k]] == i
    # a random directed graph on the lists: i hears its k-th neighbour with probability 0.6
    wgt = np.where(rng.random(nbr.shape) < 0.6, rng.random(nbr.shape), 0.0)
    wgt[np.arange(n)[None, :] >= cnt[:, None]] = 0.0
    tw = np.where(rng.random(n) < 0.08, 1.0, 0.0)
    rooted = np.zeros(n + 1, dtype=np.int64)
    heard_rooted(nbr, cnt, wgt, tw, rev, rooted, np.zeros(n + 1, dtype=np.int64))
    # oracle: reachability of the target along "i hears j" by repeated boolean products
    H = np.zeros((n + 1, n + 1), dtype=bool)
    for i in range(n):
        H[i, nbr[i, :cnt[i]][wgt[i, :cnt[i]] > 0]] = True
    H[:n, n] = tw > 0
    reach = np.zeros(n + 1, dtype=bool)
    reach[n] = True
    for _ in range(n + 1):
        reach = reach | (H & reach[None, :]).any(axis=1)
    np.testing.assert_array_equal(rooted.astype(bool), reach)


@pytest.mark.parametrize("loss,jitter", [(0.0, 0.0), (0.3, 0.25), (0.9, 0.0), (1.0, 0.0)])
def test_newest_delivered_is_the_dense_reads_result(loss, jitter):
    # the dense path's view after reads 0 ... m: the newest message delivered at any of them
    P, n, M, m_last = 0.1, 5, 12, 30
    ring = np.zeros((M, n, 10))
    ring[..., 7] = -1
    for k in range(m_last + 3):  # broadcasts 0 ... m_last + 2, the last M kept
        ring[k % M, :, 7] = k
        ring[k % M, :, 0] = 100.0 * k + np.arange(n)
    cint = np.array([m_last + 3, m_last + 1, 4, 0])
    out = np.zeros(10)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            held = -1
            for m in range(m_last + 1):
                for k in range(m, held, -1):
                    if delivered(7, k, i, j, m, loss, jitter, P):
                        held = k
                        break
            newest_delivered(ring, cint, i, j, 7, loss, jitter, P, out)
            if held >= m_last + 3 - M:
                assert out[7] == held and out[0] == 100.0 * held + j
            else:  # older than the ring (or none): none, a miss counted if one exists
                assert out[6] == -np.inf
    if loss == 1.0:
        assert cint[3] == 0


# ------------------------------------------------------------------------------ at scale
def test_conditions_are_accepted_above_the_dense_size():
    s = swarm(60, comm=COMM, faults=Faults(faults=(Fault(uav=1, t=0.1),)),
              observer="linear", speed_source="observer")
    r = encircle.simulate(s, t_end=0.3, method=RK4(dt=0.01), t_sample=0.1)
    assert r.integrator["path"] == "sparse" and np.all(np.isfinite(r.positions))
    with pytest.raises(encircle.ValidationError, match="path"):
        encircle.simulate(s, t_end=0.3, path="neighbours")


def test_a_large_swarm_under_messages_keeps_memory_linear():
    # 4096 UAVs: one (n, n) array of messages alone would be 4096^2 x 80 bytes = 1.3 GB
    n = 4096
    s = swarm(n, comm=COMM, faults=Faults(faults=tuple(Fault(uav=k, t=0.05) for k in
                                                       range(1, n, 20)), reslot="redistribute"))
    tracemalloc.start()
    try:
        r = encircle.simulate(s, t_end=0.3, method=RK4(dt=0.05), t_sample=0.1)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.all(np.isfinite(r.positions)) and r.integrator["inbox_misses"] == 0
    assert peak < 200 * 2**20, peak


def test_a_broadcast_takes_the_last_evaluation_only_at_the_same_point():
    """The record of the law's last evaluation (time, state, parameters) matches exactly the
    same numbers, bit for bit as numpy's uint64 views compare them (signed zeros apart, NaN
    as NaN), and nothing else."""
    from encircle.engine.swarm_conditions import memo_space, remember, same_point

    n = 7
    rng = np.random.default_rng(5)
    y = rng.normal(size=(n, 6))
    y[2, 3] = 0.0
    y[4, 1] = np.nan
    par = np.concatenate([rng.normal(size=40), np.full(2 * n, np.inf)])
    memo = memo_space(n)
    assert not same_point(1.5, y, par, memo)  # nothing recorded yet
    remember(1.5, y, par, memo)
    assert same_point(1.5, y.copy(), par.copy(), memo)
    for change in ("t", "ulp", "zero", "par", "length"):
        t, y2, p2 = 1.5, y.copy(), par.copy()
        if change == "t":
            t = np.nextafter(1.5, 2.0)
        elif change == "ulp":
            y2[6, 5] = np.nextafter(y2[6, 5], np.inf)
        elif change == "zero":
            y2[2, 3] = -0.0
        elif change == "par":
            p2[45] = -np.inf
        else:
            p2 = par[:-2]
        same = (t == 1.5 and p2.shape == par.shape
                and np.array_equal(y2.view(np.uint64), y.view(np.uint64))
                and np.array_equal(p2.view(np.uint64), par.view(np.uint64)))
        assert not same
        assert same_point(t, y2, p2, memo) == same, change
    big = np.zeros(3 + n * 6 + memo.shape[0])  # parameters beyond the record's room
    remember(1.5, y, big, memo)
    assert not same_point(1.5, y, big, memo)
