"""Who can hear the target (issue 28 item 7): the reachable-UAV count, the group count and
``lambda_2`` of the target's group against networkx and a dense eigensolver, on snapshots of
runs that start disconnected, on both engine paths; UAVs cut off from the start are counted
in the events, ``disconnections`` and a warning; the batch path gives the same metrics."""

import warnings

import networkx as nx
import numpy as np
import pytest

from encircle import Fault, Faults, Formation, paper_scenario, simulate
from encircle.errors import ConnectivityWarning
from encircle.measure.reachability import flying, reachability
from encircle.model.graph import weights


def oracle(pos, target, R, sigma, broadcast=False):
    """networkx's components of the UAVs at ``pos (m, 2)`` and the target (node m), and
    numpy's lambda_2 of the target's component (the paper's weights, eqn:adj)."""
    P = np.vstack([pos, target[None]])
    m = P.shape[0] - 1
    W = weights(P, R, sigma)
    if broadcast:  # every UAV hears the target, with the range-edge weight
        far = W[:m, m] == 0
        W[:m, m][far] = W[m, :m][far] = np.exp(-sigma)
    G = nx.Graph()
    G.add_nodes_from(range(m + 1))
    G.add_edges_from((i, j) for i in range(m + 1) for j in range(i + 1, m + 1) if W[i, j] > 0)
    comps = list(nx.connected_components(G))
    mine = sorted(next(c for c in comps if m in c))
    sub = W[np.ix_(mine, mine)]
    lam = np.linalg.eigvalsh(np.diag(sub.sum(1)) - sub)[1] if len(mine) > 1 else 0.0
    return len(mine) - 1, len(comps), max(lam, 0.0)


def spread_start(n, seed, scale):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-scale, scale, (n, 2))
    return np.column_stack([xy, rng.uniform(8, 10, n), rng.uniform(-np.pi, np.pi, n)])


@pytest.mark.parametrize("n,path,t_end", [(12, "dense", 30.0), (12, "sparse", 30.0),
                                          (80, "sparse", 30.0)])
def test_counts_against_networkx_on_a_run_that_starts_disconnected(n, path, t_end):
    s = paper_scenario("A", tau=-0.1).replace(initial=spread_start(n, 3, 900.0),
                                              formation=Formation(n=n))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = simulate(s, t_end=t_end, path=path)
    r = res.reachability()
    assert r["groups"][0] > 1  # the start is split: the case under test
    for k in np.linspace(0, res.t.size - 1, 12).astype(int):
        P = res.positions[k]
        reach, groups, lam = oracle(P[:-1], P[-1], s.graph.R, s.graph.sigma)
        assert (r["reachable"][k], r["groups"][k]) == (reach, groups), k
        assert r["lambda2_target"][k] == pytest.approx(lam, rel=1e-7, abs=1e-10), k
    # cut off from the start: a "lost" event at t = 0 each, counted, and a warning
    cut0 = n - r["reachable"][0]
    lost0 = [e for e in res.events if e["event"] == "lost" and e["time"] == 0.0]
    assert len(lost0) == cut0 > 0
    m = res.metrics()
    assert m["cut_off_start"] == cut0
    assert m["cut_off_max"] == max(n - r["reachable"])
    assert m["groups_max"] == r["groups"].max()
    assert m["disconnections"] >= cut0
    msgs = [str(w.message) for w in caught if issubclass(w.category, ConnectivityWarning)]
    assert msgs and msgs[0].startswith(f"{cut0} of {n} UAVs start with no path")


def test_connected_runs_cost_nothing_and_say_so():
    res = simulate(paper_scenario("A", tau=-0.1), t_end=20.0)
    r = res.reachability()
    assert (r["reachable"] == 4).all() and (r["groups"] == 1).all()
    assert np.array_equal(r["lambda2_target"], res.lambda2)
    m = res.metrics()
    assert (m["cut_off_start"], m["cut_off_max"], m["groups_max"]) == (0, 0, 1)


def test_drops_leave_the_count():
    s = paper_scenario("A", tau=-0.1).replace(faults=Faults(faults=(Fault(uav=2, t=5.0),)))
    res = simulate(s, t_end=10.0)
    r = res.reachability()
    after = res.t >= 5.0
    assert (r["reachable"][~after] == 4).all() and (r["reachable"][after] == 3).all()
    assert np.array_equal(flying(res.t, 4, res.params["faults"]).sum(1), r["reachable"])


def test_broadcast_target_link_reaches_everyone():
    t = np.array([0.0])
    pos = np.vstack([spread_start(9, 1, 2000.0)[:, :2], [[0.0, 0.0]]])[None]
    for link, broadcast in (("range", False), ("broadcast", True)):
        r = reachability(t, pos, np.zeros(1), 300.0, 10.0, link)
        reach, groups, lam = oracle(pos[0, :-1], pos[0, -1], 300.0, 10.0, broadcast)
        assert (r["reachable"][0], r["groups"][0]) == (reach, groups)
        assert r["lambda2_target"][0] == pytest.approx(lam, rel=1e-7, abs=1e-12)
    assert reach == 9


def test_batch_metrics_agree_with_the_result():
    from encircle.run.batch_metrics import simulate_metrics

    runs = [paper_scenario("A", tau=tau).replace(initial=spread_start(10, seed, 800.0),
                                                 formation=Formation(n=10))
            for tau, seed in ((-0.1, 1), (0.1, 2), (0.0, 4))]
    vals, _ = simulate_metrics(runs, t_end=20.0)
    for k, s in enumerate(runs):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConnectivityWarning)
            m = simulate(s, t_end=20.0).metrics()
        for key in ("cut_off_start", "cut_off_max", "groups_max", "disconnections"):
            assert vals[key][k] == m[key], key
